"""The robot runner against the emulator under the faults that look plausible, asserted from what
the driver side receives: every command on the trajectory topic and every joint state, with the
time it arrived, read by a DDS reader of this test's own (loopback, see conftest).

What the driver receives must be exactly what the gate sent (every command, in order); the
bounds are checked on it at the gate's own send times, which the runner logs (t_send): the
arrival times carry the loopback's and the test process's own scheduling, which says nothing
about the commands. Step <= 0.05 rad, speed <= 1.5 rad/s, a speed change <= 16 rad/s^2 x the
interval, the plate's tilt (pinocchio's R_WP, not the gate's DH) <= 0.20 rad, and its centre
(pinocchio's p) within 0.05 m of home; and what the driver is asked to do, each point's step over
its time_from_start, within 0.95 x 1.5 rad/s and 0.95 x 16 rad/s^2. The runner is graphs/robot_ros2.yaml: the plate-pose IK,
which moves every joint.
"""

import math
import re
import signal
import threading
import time

import numpy as np
import pytest
from conftest import Q_HOME
from test_robot_e2e import emulator, runner, traffic

from plateflow.blocks.control.kinematics import UR_JOINTS

KIN = None

# one robot session at a time, on one pytest -n worker (--dist loadgroup): two sessions at once
# (two emulators at SCHED_FIFO, two runners) beside the other worker's tests failed in CI on
# this 2-core host, where one at a time passes
pytestmark = [pytest.mark.xdist_group("robot"), pytest.mark.usefixtures("robot_kernels")]


def plate_tilt(q) -> float:
    global KIN
    if KIN is None:
        from conftest import make_block

        KIN = make_block("kinematics", "kin", 0.01)
    return math.acos(min(1.0, KIN.output(np.asarray(q, float))[0][2, 2]))


def centre_shift(q) -> float:
    """|p(q) - p(q_home)| by pinocchio (the gate computes it from its own DH table)."""
    plate_tilt(Q_HOME)  # makes KIN
    _, _, _, p, _, p_home = KIN.output(np.asarray(q, float))
    return float(np.linalg.norm(p - p_home))


class DriverSide:
    """Every JointTrajectory on the UR command topic and every JointState on /joint_states, with
    its arrival (time.monotonic() in the reader's listener)."""

    def __init__(self):
        from cyclonedds.core import Listener
        from cyclonedds.sub import DataReader, InvalidSample

        from plateflow.blocks.ros2 import dds

        self.commands: list[tuple[float, np.ndarray, float]] = []  # arrival, positions, time_from_start
        self.states: list[float] = []
        self._lock = threading.Lock()

        def on_command(reader):
            t = time.monotonic()
            for m in reader.take(4096):
                if not isinstance(m, InvalidSample) and m.points:
                    index = {n: i for i, n in enumerate(m.joint_names)}
                    q = np.array([m.points[-1].positions[index[n]] for n in UR_JOINTS])
                    tfs = m.points[-1].time_from_start
                    with self._lock:
                        self.commands.append((t, q, tfs.sec + 1e-9 * tfs.nanosec))

        def on_state(reader):
            t = time.monotonic()
            n = sum(1 for m in reader.take(4096) if not isinstance(m, InvalidSample))
            if n:
                with self._lock:
                    self.states.append(t)

        # a deep history: the samples wait in the reader's cache (cyclone's own thread keeps it)
        # while this test process, loaded, is slow to run its listener (64 deep lost 700 of 3500
        # commands at 500 Hz beside two busy loops)
        qos = dds.Qos(dds.RELIABLE, dds.Policy.Durability.Volatile, dds.Policy.History.KeepLast(100_000), dds.XCDR1)
        self._readers = [
            DataReader(dds.participant(), dds.topic("/scaled_joint_trajectory_controller/joint_trajectory",
                                                    "trajectory_msgs/msg/JointTrajectory"), qos=qos,
                       listener=Listener(on_data_available=on_command)),
            DataReader(dds.participant(), dds.topic("/joint_states", "sensor_msgs/msg/JointState"), qos=qos,
                       listener=Listener(on_data_available=on_state)),
        ]

    def close(self):
        from plateflow.blocks.ros2 import dds

        for r in self._readers:
            r.set_listener(None)
            dds.Entity.__del__(r)

    def received(self) -> tuple[np.ndarray, np.ndarray]:
        with self._lock:
            return np.array([t for t, _, _ in self.commands]), np.array([q for _, q, _ in self.commands])

    def asked(self, index=None) -> tuple[np.ndarray, np.ndarray]:
        """What the driver is asked to do: each command's joint speeds (its step from the one
        before over its time_from_start, rad/s), and the changes of those speeds over it
        (rad/s^2) between two moving steps (a hold stops at once: the one place stopping beats
        the acceleration bound). With `index` (each received command's place in the sent
        sequence) only the steps between commands sent one after the other, and the changes
        between such steps: a command this second reader missed would make two steps look like one."""
        with self._lock:
            q = np.array([q for _, q, _ in self.commands])
            tfs = np.array([d for _, _, d in self.commands])
        v = np.diff(q, axis=0) / tfs[1:, None]
        a = np.diff(v, axis=0) / tfs[2:, None]
        moving = np.abs(v).max(axis=1) > 0
        pairs = moving[1:] & moving[:-1]
        if index is None:
            return v, a[pairs]
        next_ = np.diff(index) == 1
        return v[next_], a[pairs & next_[1:] & next_[:-1]]

    @staticmethod
    def in_order(got, q) -> np.ndarray:
        """Where each received command is in the sent sequence q, bit for bit and in order (-1: not there)."""
        index, j = np.full(len(got), -1), 0
        for i, g in enumerate(got):
            while j < len(q) and not np.array_equal(q[j], g):
                j += 1
            if j == len(q):
                break
            index[i], j = j, j + 1
        return index

    def assert_bounded(self, run_csv, max_tilt=0.20, max_missed=5, accel=True):
        """What arrived is what the gate sent (each command to the bit, in order; at most
        max_missed of the sent not seen by this second reader), and the bounds hold on what was
        sent, on the gate's own send times (logged as t_send): step <= 0.05 rad,
        speed <= 1.5 rad/s, a moving command's speed change <= 16 rad/s^2 x the interval (a hold
        stops it at once: the one place stopping beats the bound), the plate's tilt <= 0.20 rad."""
        from test_robot_e2e import column, rows

        log = rows(run_csv)
        sent = column(log, "send") == 1.0
        q = column(log, "q_cmd", 6)[sent]
        t = column(log, "t_send")[sent]
        _, got = self.received()
        # this reader is a second subscriber, which discovery may match a few commands after the
        # driver's own (the gate waits for the driver's), and which, in a loaded test process at
        # 500 Hz, can miss one the writer's one-deep history has replaced (11 of 3688 once in CI):
        # what it got is the sent sequence's in order, to the bit; the commands before its first
        # are discovery's (under a first run's compile, 38 at 30 Hz once), those it missed after
        # that at most max_missed
        index = self.index = self.in_order(got, q)
        assert len(got) >= 2 and (index >= 0).all(), (index < 0).sum()
        missed = len(q) - index[0] - len(got)
        assert 0 <= missed <= max_missed, (missed, index[0], len(q), index[-1], np.flatnonzero(np.diff(index) > 1)[:20],
                                           np.diff(index)[np.diff(index) > 1][:20])
        dt = np.diff(t)
        assert np.all(dt > 0)
        step = np.abs(np.diff(q, axis=0)).max(axis=1)
        assert step.max() <= 0.05 + 1e-12
        v = np.diff(q, axis=0) / dt[:, None]
        assert np.abs(v).max() <= 1.5 * (1 + 1e-9)
        dv = np.abs(np.diff(v, axis=0)).max(axis=1)
        moving = (step[1:] > 0) & (step[:-1] > 0)
        over = np.flatnonzero(moving & (dv > 16.0 * dt[1:] * (1 + 1e-9) + 1e-12))
        modes = column(log, "mode")[sent]
        assert not accel or not over.size, [(int(k), modes[k:k + 3].tolist(), float(dv[k] / dt[k + 1]), dt[k:k + 2].tolist(),
                                             v[k].tolist(), v[k + 1].tolist()) for k in over[:3]]
        tilts = [plate_tilt(x) for x in q]
        assert max(tilts) <= max_tilt + 1e-9
        assert max(centre_shift(x) for x in q) <= 0.05 + 1e-9
        # what the driver is asked to do, on each point's time_from_start (the gate's interval):
        # within max_speed and max_accel less the gate's 5 % margin, holds excepted (a hold stops at once)
        v_asked, a_asked = self.asked(index)
        assert np.abs(v_asked).max() <= 0.95 * 1.5 * (1 + 1e-6)
        # time_from_start travels in whole ns: on a 2 ms point a speed is off by up to 2.5e-7 of
        # itself, and a change of speeds over 2 ms by up to 2 x 2.5e-7 x 1.5 rad/s / 2 ms = 4e-4 rad/s^2
        assert not accel or np.abs(a_asked).max(initial=0.0) <= 0.95 * 16.0 + 4e-4
        return t, q, tilts


@pytest.fixture
def driver():
    d = DriverSide()
    yield d
    d.close()


def test_the_first_command_the_driver_gets_is_the_pose_it_reported(tmp_path, procs, driver):
    procs.append(emu := emulator(tmp_path))
    procs.append(run := runner(tmp_path, "--duration", "3"))
    assert run.end(sig=None) == 0, run.out
    emu.end()
    t, q, _ = driver.assert_bounded(tmp_path / "run.csv")
    from test_robot_e2e import column, rows

    log = rows(tmp_path / "run.csv")
    first = int(np.argmax(column(log, "send") == 1.0))
    np.testing.assert_array_equal(column(log, "q_cmd", 6)[first], column(log, "q", 6)[first])  # the pose, exactly
    np.testing.assert_allclose(q[0], Q_HOME, atol=1e-12)  # the emulator's arm at rest at home, as reported
    assert len(q) <= int(run.out.split("command out ")[1].split(";")[0].split()[0])


@pytest.mark.parametrize("joint, bias", [(1, 0.05), (2, 0.1), (3, 0.05), (4, 0.2)])
def test_a_joint_bias_is_a_fault_before_the_plate_tilts(tmp_path, procs, driver, joint, bias):
    """A bias on shoulder_lift, the elbow (which the plate-pose IK moves too) or a wrist joint."""
    procs.append(emu := emulator(tmp_path, "--fault", "joint-bias", "--set", f"states.fault_joint={joint}",
                                 "--set", f"states.fault_value={bias}"))
    procs.append(run := runner(tmp_path))
    assert run.end(sig=None, timeout=60) == 3, run.out
    emu.end()
    assert "outside the commands of the 0.15 s before the sample" in run.out and "commands stopped" in run.out
    t, q, tilts = driver.assert_bounded(tmp_path / "run.csv")
    assert max(tilts) < 0.05  # the fault came before any runaway


def test_a_drift_is_a_fault_and_no_command_tilts_past_max_tilt(tmp_path, procs, driver):
    procs.append(emu := emulator(tmp_path, "--fault", "joint-drift"))
    procs.append(run := runner(tmp_path))
    assert run.end(sig=None, timeout=60) == 3, run.out
    emu.end()
    assert "a joint bias or a drift" in run.out, run.out[-2000:]
    driver.assert_bounded(tmp_path / "run.csv")


def test_with_the_path_check_opened_a_bias_runs_the_command_into_max_tilt_and_faults(tmp_path, procs, driver):
    """The runaway the path check prevents, let happen: the tilt and centre bounds hold it. The
    plate-pose IK's runaway moves the upper arm too, so the measured plate centre (the biased
    reading's) may pass max_centre_shift + centre_fault before the commands have sat at the
    bound for tilt_fault_s: either fault ends it."""
    procs.append(emu := emulator(tmp_path, "--fault", "joint-bias"))
    procs.append(run := runner(tmp_path, "--set", "gate.path_tolerance=10", "--set", "gate.max_deviation=10",
                               "--set", "gate.stall_motion=10"))
    assert run.end(sig=None, timeout=60) == 3, run.out
    emu.end()
    assert "held at max_tilt 11.5 deg" in run.out or "fault: the plate centre measured" in run.out, run.out
    t, q, tilts = driver.assert_bounded(tmp_path / "run.csv")
    assert max(tilts) > 0.15  # it did run into the bound


def test_a_frozen_arm_is_a_stall_fault_within_stall_s(tmp_path, procs, driver):
    procs.append(emu := emulator(tmp_path, "--fault", "freeze"))
    procs.append(run := runner(tmp_path))
    assert run.end(sig=None, timeout=60) == 3, run.out
    emu.end()
    assert "the arm is not following" in run.out or "outside the commands" in run.out
    driver.assert_bounded(tmp_path / "run.csv")


def test_a_protective_stop_holds_with_the_state_named_and_resumes(tmp_path, procs, driver):
    procs.append(emu := emulator(tmp_path, "--fault", "protective-stop"))
    procs.append(run := runner(tmp_path))
    run.wait_for("hold: the arm reports safety mode PROTECTIVE_STOP")
    t_stop = time.monotonic()
    run.wait_for("the arm reports normal and running again")
    t_resume = time.monotonic()
    run.wait_for("gate: resume")
    end = time.monotonic() + 30
    while (driver.received()[0] > t_resume).sum() <= 10 and time.monotonic() < end:  # commands flow again
        time.sleep(0.05)
    assert run.end() == 0, run.out
    emu.end()
    driver.assert_bounded(tmp_path / "run.csv")
    t, _ = driver.received()  # arrival times at the driver side
    # the lines reach this process after the events, and the commands this reader after they were
    # sent: on a loaded CI host either by up to 0.3 s (0.1 s was not enough once)
    during = (t > t_stop + 0.3) & (t < t_resume - 0.3)
    assert not during.any()  # nothing went to a stopped arm
    assert (t > t_resume).sum() > 10


def test_a_driver_without_status_topics_is_reported(tmp_path, procs, driver):
    procs.append(emu := emulator(tmp_path, "--fault", "no-status"))
    procs.append(run := runner(tmp_path, "--duration", "2"))
    assert run.end(sig=None) == 0, run.out
    emu.end()
    assert "the driver publishes no robot mode, safety mode or program state (an older driver?)" in run.out


@pytest.mark.parametrize("fault, line", [("future-stamp", "s ahead of this machine's clock"),
                                         ("ball-outlier", "is off the plate")])
def test_future_stamps_and_ball_outliers_are_rejected(tmp_path, procs, driver, fault, line):
    procs.append(emu := emulator(tmp_path, "--fault", fault))
    procs.append(run := runner(tmp_path))
    run.wait_for(RUNNING_LINE)
    run.wait_for(line)
    run.wait_for("good samples again")
    assert run.end() == 0, run.out
    emu.end()
    t, q, _ = driver.assert_bounded(tmp_path / "run.csv")
    # nothing followed the 0.2 rad or the 5 m: the 5 m followed (the off-plate check lifted,
    # --set ball.plate_size=100 ball.max_ball_speed=1000) steps 0.034 rad a tick for six ticks; the
    # controller's own steps at rest stay under 0.012 rad, on a loaded machine too
    assert np.abs(np.diff(q, axis=0)).max() < 0.025


RUNNING_LINE = "gate: running"


def test_the_hold_reaches_the_driver_within_joint_timeout_and_a_tick(tmp_path, procs, driver):
    """Joint states stop (the emulator killed); at the driver side, the first command that
    repeats the one before (the hold) arrives within joint_timeout + one tick (0.1 + 1/30 s)
    of the last joint state's arrival."""
    procs.append(emu := emulator(tmp_path))
    procs.append(run := runner(tmp_path))
    run.wait_for(RUNNING_LINE)
    time.sleep(1.5)
    emu.end(signal.SIGKILL)
    run.wait_for("gate: hold (joint states")
    assert run.end() == 0
    t, q = driver.received()
    last_state = max(driver.states)
    after = np.nonzero(t > last_state)[0]
    held = next(i for i in after if np.array_equal(q[i], q[i - 1]))
    assert t[held] - last_state <= 0.1 + 1 / 30, (t[held] - last_state)


def test_realtime_priority_and_pinning_together_exit_cleanly(tmp_path, procs):
    import os

    procs.append(emu := emulator(tmp_path))
    procs.append(run := runner(tmp_path, "--duration", "2", "--cpu", str(min(os.sched_getaffinity(0))),
                               "--priority", "50"))
    rc = run.end(sig=None)
    emu.end()
    assert rc == 0, run.out


def test_a_first_run_whose_kernels_are_not_compiled_sends_within_5_s_and_compiles_them_behind(tmp_path, procs, driver,
                                                                                              monkeypatch):
    """A fresh install (numba's cache empty: NUMBA_CACHE_DIR a new folder): the runner says its
    kernels are not compiled, runs its blocks in Python, and its first command reaches the driver
    side (the emulator already up, as a driver is) while the compiling, in a background process it
    names, still runs: it is not waited for. That first command is the
    measured pose, and the settle's copies of it follow."""
    import os

    procs.append(emu := emulator(tmp_path))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-cache"))
    t_start = time.monotonic()
    procs.append(run := runner(tmp_path, "--duration", "3"))
    line = run.wait_for("kernels are not compiled yet")
    pid = int(re.search(r"pid (\d+)", line).group(1))
    try:
        end = time.monotonic() + 120
        while not len(driver.received()[0]) and time.monotonic() < end:
            time.sleep(0.01)
        os.kill(pid, 0)  # the first command is in while numba still compiles: the run did not wait for it
        assert run.end(sig=None) == 0, run.out
    finally:
        try:
            os.killpg(pid, signal.SIGKILL)  # the compile is for the next run: not this test's to wait for
        except ProcessLookupError:
            pass
    emu.end()
    t, _ = driver.received()
    # 4.2 s on a quiet machine (the imports, the graph in Python, DDS discovery, the link), 6.5 s
    # beside a second test worker, 22.6 s once in CI with the host loaded: how soon is the host's;
    # that it comes before the compile ends (above) is the run's
    assert len(t) > 30 and t[0] - t_start < 60.0, t[0] - t_start
    _, q_sent, _ = driver.assert_bounded(tmp_path / "run.csv")
    assert np.array_equal(q_sent[0], q_sent[1])  # the measured pose, then the settle's copy of it


def test_at_500_hz_the_driver_is_asked_for_nothing_past_the_bounds(tmp_path, procs, driver):
    """The loop at 500 Hz, from a pose 0.3 rad off home on wrist_1 (beyond start_tolerance):
    the approach, balancing and the exit levelling, as the driver side receives them. Each
    point's speed over its time_from_start stays within the gate's bound less its margin
    (approach_speed while approaching, max_speed after), each change of speed within max_accel
    less the margin (DriverSide.assert_bounded), the approach's no faster than approach_speed,
    the levelling's no faster than exit_speed."""
    off = list(Q_HOME)
    off[3] += 0.27
    q0 = "[" + ",".join(repr(float(x)) for x in off) + "]"
    procs.append(emu := emulator(tmp_path, "--set", f"firmware.q0={q0}", "--set", f"command.q0={q0}"))
    procs.append(run := runner(tmp_path, "--rate", "500", "--approach", "--duration", "7"))
    assert run.end(sig=None, timeout=120) == 0, run.out
    emu.end()
    assert "approaching home first" in run.out and "gate: at home" in run.out and "running" in run.out
    # from a 0.27 rad tilt. This test's own reader, at normal priority in a loaded test process,
    # loses commands in runs of 0.1-0.3 s (636 of 3562 beside two busy loops; the writer keeps
    # one, as the driver's reader does): what it did get is checked to the bit, up to a third lost
    sent = traffic(run.out, "command", "out")
    _, q_sent, _ = driver.assert_bounded(tmp_path / "run.csv", max_tilt=0.28, max_missed=sent // 3)
    from test_robot_e2e import column, rows

    log = rows(tmp_path / "run.csv")
    mode = column(log, "mode")[column(log, "send") == 1.0]
    index = driver.index  # where each command the driver side received is in the sent sequence
    v, _ = driver.asked(index)  # the moves between commands sent one after the other
    seen = mode[index]  # the modes of the commands the driver side received
    assert (seen == 3.0).sum() > 100 and (seen == 1.0).sum() > 500 and (seen == 4.0).sum() >= 3, (
        " ".join(f"mode {m:g}: {(mode == m).sum()} sent, {(seen == m).sum()} seen" for m in (1.0, 2.0, 3.0, 4.0))
        + "\n" + "\n".join(run.lines[-14:]))
    to = mode[index[1:]][np.diff(index) == 1]  # the mode of the command each move goes to
    speed = np.abs(v).max(axis=1)
    assert speed[to == 3.0].max() <= 0.95 * 0.25 * (1 + 1e-6)  # approaching
    assert speed[to == 4.0].max() <= 0.95 * 0.5 * (1 + 1e-6)  # levelling at the end, at most exit_speed
