"""The robot runner against the robot emulator: two processes over loopback DDS (see conftest)."""

import csv
import logging
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
from conftest import ROOT

from plateflow.blocks.ros2 import dds
from plateflow.runners.cli import main

ROBOT = str(ROOT / "graphs" / "robot_ros2.yaml")


def emulator(tmp_path, *args, duration=12.0):
    log = tmp_path / "emu.csv"
    p = subprocess.Popen([sys.executable, "-m", "plateflow", "emulate-robot", "--duration", str(duration),
                          "--log", str(log), "--log-rate", "100", *args],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    states = dds.reader("/joint_states", "sensor_msgs/msg/JointState")
    t0 = time.monotonic()
    while not states.take(1):  # until it publishes (its start takes longer on a loaded machine)
        assert time.monotonic() - t0 < 30 and p.poll() is None, "the emulator did not start"
        time.sleep(0.02)
    return p, log


def rows(path):
    return list(csv.DictReader(open(path)))


def vec(r, name, n):
    return np.array([float(r[f"{name}[{i}]"]) for i in range(n)])


def traffic(out, block, key):
    return int(re.search(rf"{block} (?:\w+ \d+, )*{key} (\d+)", out).group(1))


def test_runner_balances_the_emulated_ball_and_streams_every_tick(tmp_path, capsys):
    emu, emu_log = emulator(tmp_path)
    try:
        t0 = time.monotonic()
        assert main(["run", ROBOT, "--realtime", "--duration", "6", "--log", str(tmp_path / "run.csv")]) == 0
        t_run = time.monotonic() - t0
    finally:
        emu.send_signal(signal.SIGTERM)
        emu_out, _ = emu.communicate(timeout=10)
    out = capsys.readouterr().out
    assert emu.returncode == 0, emu_out  # SIGTERM: a clean stop, log flushed
    log = rows(tmp_path / "run.csv")
    assert len(log) == 180 and 5.9 < t_run < 9.0
    values = np.array([[float(v) for k, v in r.items()] for r in log])
    assert np.all(np.isfinite(values))  # no NaN anywhere
    modes = [float(r["mode"]) for r in log]
    assert modes[-1] == 1.0 and modes.count(0.0) <= 3  # running within a few ticks of the start
    sent_ticks = sum(m != 0.0 for m in modes)
    assert traffic(out, "command", "out") == sent_ticks + 1  # every tick once the pose is known, and the final hold
    assert int(re.search(r"missed (\d+)", out).group(1)) <= 5  # a shared machine's stalls, not the loop's
    # the ball, as the emulator saw it: held within 5 mm of the centre after the 1 s ramp and settling
    emu_rows = rows(emu_log)
    t = np.array([float(r["t"]) for r in emu_rows])
    X = np.array([vec(r, "X_true", 2) for r in emu_rows])
    # the emulator stops right after the runner: its last 3.5 s are the runner's, well after the ramp
    window = (t > t[-1] - 3.5) & (t < t[-1] - 0.3)
    assert window.sum() > 200 and np.abs(X[window]).max() < 0.005


def test_emulator_killed_mid_run_the_runner_holds_and_reports(tmp_path, capsys, caplog):
    emu, _ = emulator(tmp_path)
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    killer = subprocess.Popen([sys.executable, "-c", f"import os, time; time.sleep(3); os.kill({emu.pid}, 9)"])
    try:
        assert main(["run", ROBOT, "--realtime", "--duration", "5", "--log", str(tmp_path / "run.csv")]) == 0
    finally:
        killer.wait(timeout=10)
        emu.wait(timeout=10)
    log = rows(tmp_path / "run.csv")
    modes = [float(r["mode"]) for r in log]
    assert 1.0 in modes and modes[-1] == 2.0  # ran, then held when the joint states stopped
    held = [vec(r, "q_cmd", 6) for r, m in zip(log, modes) if m == 2.0][-10:]
    assert all(np.array_equal(h, held[0]) for h in held)  # one pose, no new corrections
    assert any("hold (joint states" in rec.getMessage() for rec in caplog.records)
    out = capsys.readouterr().out
    assert "timing at 30 Hz" in out and "messages:" in out


def test_no_ball_data_holds_the_plate_where_it_is(tmp_path, caplog):
    emu, _ = emulator(tmp_path, "--set", "camera.dropout=1.0", duration=5.0)  # a tracker that sees nothing
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    try:
        assert main(["run", ROBOT, "--realtime", "--duration", "2", "--log", str(tmp_path / "run.csv")]) == 0
    finally:
        emu.send_signal(signal.SIGTERM)
        emu.wait(timeout=10)
    log = rows(tmp_path / "run.csv")
    modes = [float(r["mode"]) for r in log]
    assert 1.0 not in modes and modes[-1] == 2.0
    q = [vec(r, "q", 6) for r in log][-1]
    np.testing.assert_allclose(vec(log[-1], "q_cmd", 6), q, atol=1e-6)  # held at the measured pose
    assert any("no ball data" in rec.getMessage() for rec in caplog.records)


def test_sigterm_stops_the_runner_cleanly(tmp_path):
    emu, _ = emulator(tmp_path)
    log = tmp_path / "run.csv"
    try:
        runner = subprocess.Popen([sys.executable, "-m", "plateflow", "run", ROBOT, "--realtime", "--duration", "60",
                                   "--log", str(log)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, env=os.environ)
        time.sleep(4.0)
        runner.send_signal(signal.SIGTERM)
        out, err = runner.communicate(timeout=10)
    finally:
        emu.send_signal(signal.SIGTERM)
        emu.wait(timeout=10)
    assert runner.returncode == 0, err
    assert "(interrupted)" in out and "timing at 30 Hz" in out
    ticks = int(re.search(r"(\d+) ticks", out).group(1))
    assert len(rows(log)) == ticks > 30  # every tick that ran is in the log
    sent = traffic(out, "command", "out")
    modes = [float(r["mode"]) for r in rows(log)]
    assert sent == sum(m != 0.0 for m in modes) + 1  # and the final hold went out
