"""The robot runner against the robot emulator: two processes over loopback DDS (see conftest).

Every wait is on an event (a process's own status line, or a DDS sample), never a fixed sleep:
the suite has to hold on a loaded machine. Faults are played from the emulator's side
(`plateflow emulate-robot --fault NAME`) and the runner's behaviour is read from its log and
its report.
"""

import csv
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from conftest import Q_HOME, ROOT

ROBOT = str(ROOT / "graphs" / "robot_ros2.yaml")

# one robot session at a time, on one pytest -n worker (--dist loadgroup): two sessions at once
# (two emulators at SCHED_FIFO, two runners) beside the other worker's tests failed in CI on
# this 2-core host, where one at a time passes
pytestmark = [pytest.mark.xdist_group("robot"), pytest.mark.usefixtures("robot_kernels")]
BOUND = 0.05  # rad per tick at 30 Hz: min(max_step 0.05, max_speed 1.5 / 30)
RUNNING = "gate: running"


class Proc:
    """A plateflow process whose output lines are collected as they come, to wait on."""

    def __init__(self, *args):
        self.p = subprocess.Popen([sys.executable, "-m", "plateflow", *map(str, args)], cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._new = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.p.stdout:
            with self._new:
                self.lines.append(line.rstrip("\n"))
                self._new.notify_all()
        with self._new:
            self._new.notify_all()

    @property
    def out(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, text: str, timeout: float = 90.0, count: int = 1) -> str:
        """The `count`-th line containing `text`; fails if the process ends or `timeout` passes first."""
        end = time.monotonic() + timeout
        with self._new:
            while True:
                hits = [line for line in self.lines if text in line]
                if len(hits) >= count:
                    return hits[count - 1]
                assert self.p.poll() is None or self._reader.is_alive(), f"ended before {text!r}:\n{self.out}"
                left = end - time.monotonic()
                assert left > 0, f"no {text!r} within {timeout} s:\n{self.out}"
                self._new.wait(min(left, 0.5))

    def end(self, sig=signal.SIGTERM, timeout: float = 60.0) -> int:
        if self.p.poll() is None and sig is not None:
            self.p.send_signal(sig)
        rc = self.p.wait(timeout=timeout)
        self._reader.join(timeout=10)
        return rc


def emulator(tmp_path, *args):
    """The emulated driver at SCHED_FIFO priority 10 (where the OS allows; else normal, with a
    warning): it plays the arm's controller, which the tests' own load (two workers on two
    cores) must not slow, as a loaded lab PC does not slow the arm; the runner under test keeps
    normal priority."""
    emu = Proc("emulate-robot", "--log", tmp_path / "emu.csv", "--log-rate", "100", "--priority", "10", *args)
    emu.wait_for("running robot_emulator")
    return emu


def runner(tmp_path, *args):
    return Proc("run", ROBOT, "--realtime", "--log", tmp_path / "run.csv", "--signals",
                "q=joints.q,q_cmd=gate.q_cmd,send=gate.send,mode=gate.mode,joint_age=joints.age,t_send=gate.t_send", *args)


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def column(log, name, n=None):
    if n is None:
        return np.array([float(r[name]) for r in log])
    return np.array([[float(r[f"{name}[{i}]"]) for i in range(n)] for r in log])


def traffic(out, block, key):
    return int(re.search(rf"{block} (?:\w+ \d+, )*{key} (\d+)", out).group(1))


def assert_bounded(log):
    """Every command sent is finite and within the per-tick bound of the previous one sent."""
    sent = column(log, "q_cmd", 6)[column(log, "send") == 1.0]
    assert np.all(np.isfinite(sent))
    assert np.abs(np.diff(sent, axis=0)).max() <= BOUND + 1e-9
    return sent


def test_runner_balances_the_emulated_ball_then_levels_the_plate(tmp_path, procs):
    procs.append(emu := emulator(tmp_path))
    procs.append(run := runner(tmp_path, "--duration", "6"))
    assert run.end(sig=None) == 0, run.out
    emu.end()
    log = rows(tmp_path / "run.csv")
    ticks = int(re.search(r"robot_ros2: (\d+) ticks", run.out).group(1))
    assert len(log) == ticks >= 180  # every tick is in the log, the levelling ones too
    mode = column(log, "mode")
    assert list(mode[:3]).count(0.0) <= 3 and 1.0 in mode and mode[-1] == 4.0
    sent = assert_bounded(log)
    assert traffic(run.out, "command", "out") == len(sent)  # a command on every tick once the pose was known
    np.testing.assert_allclose(sent[-1], Q_HOME, atol=1e-9)  # the run's end levelled the plate at home
    assert "scheduling: normal priority (no --priority)" in run.out and "CPU affinity: any CPU" in run.out
    # the ball, as the emulator saw it, near the centre after the 1 s ramp: under 5 mm on a quiet
    # machine; 11 mm with the other test worker's processes on both cores (the runner at normal
    # priority holds on data gone stale now and then): balanced, not a figure of merit
    emu_log = rows(tmp_path / "emu.csv")
    t, X = column(emu_log, "t"), column(emu_log, "X_true", 4)[:, :2]
    window = slice(len(t) - 300, len(t) - 50)  # the last 3 s of the emulator's run, the runner's last seconds
    assert np.abs(X[window]).max() < 0.02


def test_sigterm_ends_the_run_cleanly_and_levels_the_plate(tmp_path, procs):
    procs.append(emu := emulator(tmp_path))
    procs.append(run := runner(tmp_path))  # no --duration: until stopped
    run.wait_for(RUNNING)
    run.wait_for("on the wall clock until Ctrl-C or SIGTERM")
    assert run.end(signal.SIGTERM) == 0, run.out
    emu.end()
    assert "(interrupted)" in run.out and "timing at 30 Hz" in run.out
    log = rows(tmp_path / "run.csv")
    assert len(log) == int(re.search(r"(\d+) ticks", run.out).group(1))
    sent = assert_bounded(log)
    # the gate's own account of the exit, should it end before home (on a loaded CI run once, 1.3
    # mrad short: stale joint states end a levelling, by design)
    np.testing.assert_allclose(sent[-1], Q_HOME, atol=1e-9, err_msg=run.out[-3000:])
    assert "gate: plate level at home" in run.out


def test_emulator_killed_the_runner_holds_one_pose(tmp_path, procs):
    procs.append(emu := emulator(tmp_path))
    procs.append(run := runner(tmp_path))
    run.wait_for(RUNNING)
    emu.end(signal.SIGKILL)
    run.wait_for("gate: hold (joint states")
    assert run.end() == 0
    log = rows(tmp_path / "run.csv")
    mode, age = column(log, "mode"), column(log, "joint_age")
    first_hold = int(np.argmax((mode == 2.0) & (np.arange(len(mode)) > np.argmax(mode == 1.0))))
    # the timeout less the hold margin (0.1 - 0.015 s), from the arrival, to the tick
    assert age[first_hold] > 0.085 and age[first_hold - 1] <= 0.085
    held = column(log, "q_cmd", 6)[first_hold:]
    assert np.all(held == held[0])  # no new corrections; the run's end cannot level without joint states
    assert_bounded(log)


def test_a_glitching_joint_is_rejected_and_never_reaches_a_command(tmp_path, procs):
    procs.append(emu := emulator(tmp_path, "--fault", "joint-jump"))
    procs.append(run := runner(tmp_path))
    run.wait_for(RUNNING)
    line = run.wait_for("wrist_1_joint moved ")  # one line for the episode (the arm moves as it glitches) ...
    assert abs(float(re.search(r"moved ([0-9.]+) rad", line).group(1)) - 1.0) < 0.02, line
    run.wait_for("good samples again")  # ... and one when it is over
    assert run.end() == 0
    emu.end()
    log = rows(tmp_path / "run.csv")
    q = column(log, "q", 6)
    assert np.abs(q[:, 3] - Q_HOME[3]).max() < 0.2  # no glitch got into the measured joints
    assert_bounded(log)
    assert traffic(run.out, "joints", "rejected") >= 1


def test_a_driver_that_reports_a_joint_off_is_a_fault(tmp_path, procs):
    procs.append(emu := emulator(tmp_path, "--fault", "joint-offset"))
    procs.append(run := runner(tmp_path))
    run.wait_for(RUNNING)
    assert run.end(sig=None) == 3, run.out  # the gate stopped the run
    emu.end()
    assert "fault: wrist_1 measured +" in run.out and "commands stopped" in run.out
    log = rows(tmp_path / "run.csv")
    mode, send = column(log, "mode"), column(log, "send")
    assert mode[-1] == 5.0 and send[-1] == 0.0
    assert traffic(run.out, "command", "out") == int(send.sum())  # nothing went out after the fault
    assert_bounded(log)


def test_duplicated_joint_names_are_rejected_and_the_arm_holds(tmp_path, procs):
    procs.append(emu := emulator(tmp_path, "--fault", "duplicate-names"))
    procs.append(run := runner(tmp_path))
    run.wait_for(RUNNING)
    run.wait_for("joint wrist_1_joint named twice")
    run.wait_for("gate: hold (joint states")
    assert run.end() == 0
    emu.end()
    log = rows(tmp_path / "run.csv")
    mode = column(log, "mode")
    last_run = len(mode) - 1 - int(np.argmax(mode[::-1] == 1.0))
    held = column(log, "q_cmd", 6)[last_run + 1:]
    assert len(held) and set(mode[last_run + 1:]) <= {2.0, 4.0} and np.all(held == held[0])  # hold, then the end
    assert_bounded(log)


def test_a_ball_in_the_wrong_frame_is_never_taken_for_plate_coordinates(tmp_path, procs):
    procs.append(emu := emulator(tmp_path, "--fault", "wrong-ball-frame"))
    procs.append(run := runner(tmp_path, "--duration", "2"))
    assert run.end(sig=None) == 0
    emu.end()
    assert "frame_id 'base', expected 'plate' (sample rejected)" in run.out
    assert traffic(run.out, "ball", "in") == 0 and traffic(run.out, "ball", "rejected") > 0
    log = rows(tmp_path / "run.csv")
    assert 1.0 not in column(log, "mode")  # never balanced on it
    np.testing.assert_allclose(column(log, "q_cmd", 6)[-1], column(log, "q", 6)[-1], atol=1e-6)


def test_upside_down_start_is_refused_naming_the_joints(tmp_path, procs):
    procs.append(emu := emulator(tmp_path, "--fault", "upside-down"))
    procs.append(run := runner(tmp_path))
    assert run.end(sig=None) == 3, run.out
    emu.end()
    assert "refusing to start: the arm is not at the graph's home pose: wrist_2 is -3.14 rad from home" in run.out
    assert "the plate is tilted 180.0 deg from level" in run.out and "--approach" in run.out
    assert traffic(run.out, "command", "out") == 0


def test_upside_down_with_approach_moves_home_slowly_then_balances(tmp_path, procs):
    """At 0.75 rad/s (3x the default, to keep the test short): at 1.5 rad/s, on a loaded machine
    whose runner writes some commands 20-30 ms late, the emulated servo (a_max 40 rad/s^2)
    catching up overshot its last command by 0.03-0.055 rad, past path_tolerance, and the gate
    faulted, rightly: the arm was where no command put it."""
    procs.append(emu := emulator(tmp_path, "--fault", "upside-down"))
    procs.append(run := runner(tmp_path, "--approach", "--set", "gate.approach_speed=0.75"))
    run.wait_for("gate: approaching home first (wrist_2 is -3.14 rad from home")
    run.wait_for("gate: at home")
    run.wait_for(RUNNING)
    assert run.end() == 0
    emu.end()
    log = rows(tmp_path / "run.csv")
    sent = assert_bounded(log)
    assert abs(sent[0][4] - (-np.pi / 2)) < 0.01  # the first command was the measured pose


def test_silence_is_reported_every_second_and_nothing_is_sent(tmp_path, procs):
    procs.append(emu := emulator(tmp_path, "--fault", "silence"))
    procs.append(run := runner(tmp_path))
    first = run.wait_for("joints: waiting for joint states on /joint_states (DDS topic rt/joint_states, ROS_DOMAIN_ID")
    assert "1 publishers matched" in first or "0 publishers matched" in first
    second = run.wait_for("waiting for joint states", count=2)  # one a second
    t1, t2 = (float(line[17:23].replace(",", ".")) for line in (first, second))  # the log lines' seconds
    assert 0.9 <= (t2 - t1) % 60 <= 1.2
    assert run.end() == 0
    emu.end()
    assert traffic(run.out, "command", "out") == 0 and traffic(run.out, "joints", "in") == 0


def test_a_session_logged_as_mcap_reads_back_and_replays_through_the_controller(tmp_path, procs):
    """Both sides of an emulated session log CSV and MCAP from one run; the MCAPs hold the CSVs'
    values through two readers; the runner's recording replayed through the controller graph on its
    own stamps (the wall clock's tick grid; each tick takes the latest sample at or before it)
    gives the same tick count and the joint targets the controller computed live, bit for bit.
    The session is recorded with both cores busy (two `yes` processes beside it): late ticks
    move the stamps, not what the replay reproduces."""
    from test_recordings import assert_mcap_equals_csv

    from plateflow.runners.recordings.readback import read_log

    procs.append(emu := Proc("emulate-robot", "--log", tmp_path / "emu.csv", "--log", tmp_path / "emu.mcap", "--log-rate", "100"))
    emu.wait_for("running robot_emulator")
    load = [subprocess.Popen(["yes"], stdout=subprocess.DEVNULL) for _ in range(2)]
    try:
        procs.append(run := Proc("run", ROBOT, "--realtime", "--duration", "4", "--log", tmp_path / "run.csv", "--log",
                                 tmp_path / "run.mcap", "--signals", "q=joints.q,X=estimator.X,r=reference.r,q_target=ctl.q_target"))
        assert run.end(sig=None) == 0, run.out
    finally:
        for p in load:
            p.kill()
            p.wait()
    emu.end()
    assert_mcap_equals_csv(tmp_path / "run.mcap", tmp_path / "run.csv", wall_clock=True)
    assert_mcap_equals_csv(tmp_path / "emu.mcap", tmp_path / "emu.csv", wall_clock=True)
    replay = Proc("run", ROOT / "graphs" / "ball_on_plate_pose.yaml", "--inputs", tmp_path / "run.mcap",
                  "--map", "/joint_states=q,/X=X,/r=r", "--log", tmp_path / "replay.csv")
    assert replay.end(sig=None) == 0, replay.out
    live, again = read_log(tmp_path / "run.csv"), read_log(tmp_path / "replay.csv")
    assert again.t.size == live.t.size >= 100
    np.testing.assert_array_equal(again.signals["q_target"], live.signals["q_target"])
    assert np.ptp(live.signals["q_target"][:, 3]) > 1e-3  # the controller was at work


def test_an_emulator_session_identifies_the_rig_it_was_recorded_on(tmp_path, procs):
    """The excitation graph run against the emulated driver, whose simulator has the issue's true
    values (camera 2 frames late, a shell ball, damping 0.05 1/s, servos at 40 rad/s, the plate
    0.08 m off the flange and carried by the arm); the emulator's own log (what the driver got and
    measured, on its clock) identified with graphs/examples/identify_emulator.yaml over the
    controlled part of the session: the latency exactly in frames, the servo bandwidth within 5 %,
    c within 5 %, the damping within 0.01 1/s, and the damping and the plate's offset inside their
    99.9 % intervals (the offset's 95 % interval is about +-5 mm from this short session of a gentler
    chirp, the simulator example's +-0.6 mm from 20 s: its 2 mm is not asked here)."""
    from plateflow.runners.identify.fit import fit
    from plateflow.runners.identify.session import Session
    from plateflow.runners.identify.spec import load_ident
    from plateflow.runners.recordings.readback import read_log

    truth = ["--set", "camera.latency=0.0666666666667", "--set", "ball.inertia=shell", "--set", "ball.damping=0.05",
             "--set", "firmware.bandwidth=40", "--set", "plate_offset=[0,0,0.08]", "--set", "motion.centre=carried"]
    procs.append(emu := Proc("emulate-robot", "--log", tmp_path / "emu.mcap", "--priority", "10", *truth))
    emu.wait_for("running robot_emulator")
    # the chirp's whole sweep (0.1 to 0.8 Hz) in 12 s: the faster tilts tell the lever (the offset) from the ball's c
    procs.append(run := Proc("run", ROOT / "graphs" / "identify_excitation.yaml", "--realtime", "--duration", "14",
                             "--set", "robot.reference.chirp_s=12"))
    assert run.end(sig=None) == 0, run.out
    emu.end()
    log = read_log(tmp_path / "emu.mcap")
    moved = np.nonzero(np.any(np.diff(log.signals["q_target"], axis=0) != 0, axis=1))[0]
    # the file's windows are from the first target the driver received (windows_from: inputs)
    origin = Session(load_ident("graphs/examples/identify_emulator.yaml", recording=str(tmp_path / "emu.mcap"),
                                windows=[(0.0, 1.0)])).origin
    assert origin > 0.5  # the run's first command came after the emulator had started logging
    end = log.t[moved[-1]] - log.t[0] - origin - 1.5  # before the gate takes the plate home and the ball goes free
    f = fit(Session(load_ident("graphs/examples/identify_emulator.yaml", recording=str(tmp_path / "emu.mcap"),
                               windows=[(0.0, float(end))])))
    got = {e.parameter.name: e for e in f.estimates}
    said = "; ".join(f"{e.parameter.name} {e.value:.6g} +- {e.half_width:.3g}" for e in f.estimates) + f"; rms {f.rms}"
    assert abs(got["camera.latency"].value - 2 / 30) < 1e-9, said
    assert abs(got["firmware.bandwidth"].value / 40 - 1) < 0.05, said
    # each truth inside its 99.9 % interval (3.29 sigma); not c's: on one loaded CI session c came
    # out 0.6711 +- 4.6e-5 against 2/3 (0.66 % off, inside the 5 % asked, but its interval far too
    # narrow: open in issue 41)
    truths = {"ball.damping": 0.05, "motion.plate_offset[2]": 0.08}
    for name, truth in truths.items():
        e = got[name]
        assert e.identified and abs(e.value - truth) <= e.half_width * 3.29 / 1.96, said
    assert abs(got["ball.c"].value / (2 / 3) - 1) < 0.05 and abs(got["ball.damping"].value - 0.05) < 0.01, said
    assert 0.0009 < f.rms["meas"] < 0.0011 and f.rms["q"] < 1e-9, said  # the model is the emulator's: the camera's noise is left
