"""The closed-loop simulation: its metrics, the shipped targets, the stop on leaving the plate."""

import csv
import math

import numpy as np
import pytest
from conftest import ROOT

import plateflow
from plateflow.registry import block_class
from plateflow.runners.ballplate import metrics
from plateflow.runners.ballplate.scenario import simulate
from plateflow.runners.cli import main

SIM = ROOT / "graphs" / "sim_closed_loop.yaml"
SIM_100 = ROOT / "graphs" / "sim_closed_loop_100hz.yaml"


# --- metrics against closed forms -------------------------------------------------------------
def test_step_metrics_of_a_first_order_response():
    tau, dt = 0.3, 1e-4
    t = np.arange(0, 3, dt)
    p = np.stack([0.1 * (1 - np.exp(-t / tau)), 0 * t], axis=1)
    m = metrics.step_response(t, p, [0, 0], [0.1, 0], 0.0)
    assert m["settling_s"] == pytest.approx(tau * math.log(50), abs=2 * dt)  # e^-t/tau = 0.02
    assert m["overshoot_pct"] == 0.0
    assert m["steady_state_error_m"] == pytest.approx(np.mean(0.1 * np.exp(-t[t >= t[-1] - 1.0] / tau)), rel=1e-6)


def test_step_metrics_of_a_second_order_response():
    zeta, wn, dt = 0.4, 5.0, 1e-4
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(0, 6, dt)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    p = np.stack([0.05 * y, 0.05 * y], axis=1)  # a diagonal step of 0.05 sqrt(2)
    m = metrics.step_response(t, p, [0, 0], [0.05, 0.05], 0.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-4)
    # 2 % settling: the last time |1 - y| = 0.02, found by bisection on the closed form
    e = lambda s: abs(1 - (1 - math.exp(-zeta * wn * s) * (math.cos(wd * s) + zeta / math.sqrt(1 - zeta**2)  # noqa: E731
                                                           * math.sin(wd * s)))) - 0.02
    grid = np.arange(0, 6, 1e-3)
    last = max(s for s in grid if e(s) > 0)
    lo, hi = last, last + 1e-3
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if e(mid) > 0 else (lo, mid)
    assert m["settling_s"] == pytest.approx(lo, abs=2 * dt)


def test_tracking_metrics_rms_and_max():
    t = np.linspace(0, 10, 1001)
    r = np.stack([np.cos(t), np.sin(t)], axis=1)
    p = r * 1.01  # radial error 0.01 everywhere
    m = metrics.tracking(t, p, r, 2.0)
    assert m["rms_error_m"] == pytest.approx(0.01) and m["max_error_m"] == pytest.approx(0.01)


# --- the shipped closed loop meets the targets ------------------------------------------------
@pytest.mark.parametrize("path", [SIM, SIM_100])
def test_step_of_10_cm_settles_within_2_5_s_with_little_overshoot(path):
    _, rec, res = simulate(path, 6.0)
    s = rec.scores()
    assert res.stopped_by is None and s["on_plate"]
    assert s["settling_s"] <= 2.5 and s["overshoot_pct"] <= 10.0
    assert s["steady_state_error_m"] < 0.002
    assert s["max_joint_speed_rad_s"] <= math.pi  # the UR7e limit held by the firmware


def test_circle_is_tracked_within_4_mm_rms_after_the_first_lap():
    _, rec, _ = simulate(SIM, 20.0, {"reference.kind": "circle", "reference.amplitude": 0.08,
                                     "reference.period": 10.0})
    s = rec.scores()
    assert s["on_plate"] and s["scored_from_s"] == 10.0
    assert s["rms_error_m"] <= 0.004


# The README's table (python bench/scenarios.py: median over camera seeds 0-4, 30 s, 30 Hz loop):
# figure8 RMS 6.16 mm, square RMS 9.50 mm; hold RMS 0.79 mm, max 3.96 mm (noise-driven: by seed).
@pytest.mark.parametrize("kind, rms_mm, rel", [("figure8", 6.16, 0.03), ("square", 9.50, 0.03)])
def test_figure8_and_square_track_as_the_readme_says(kind, rms_mm, rel):
    _, rec, res = simulate(SIM, 30.0, {"reference.kind": kind, "camera.seed": 0})
    s = rec.scores()
    assert res.stopped_by is None and s["on_plate"]
    assert s["rms_error_m"] * 1e3 == pytest.approx(rms_mm, rel=rel)


def test_hold_stays_within_the_camera_noise():
    _, rec, res = simulate(SIM, 30.0, {"reference.kind": "hold", "camera.seed": 0})
    s = rec.scores()
    assert res.stopped_by is None and s["on_plate"]
    assert s["rms_error_m"] < 1e-3 and s["max_error_m"] < 5e-3  # 1 mm camera noise, README: 0.79 / 3.96 mm


def test_100_hz_variant_runs_the_controller_file_at_100_hz():
    g = plateflow.load_graph(SIM_100)
    assert g.blocks["ctl.pid_x"].dt == pytest.approx(0.01)
    assert g.blocks["ctl.lowpass"].dt == pytest.approx(0.01) and g.blocks["camera"].dt == pytest.approx(1 / 60)
    assert plateflow.load_graph(SIM).blocks["ctl.pid_x"].dt == pytest.approx(1 / 30)


# --- leaving the plate, seeds, logs, plots ---------------------------------------------------
def test_a_ball_thrown_off_the_plate_stops_the_run_reports_it_and_keeps_the_log(tmp_path, capsys):
    log = tmp_path / "off.csv"
    code = main(["run", str(SIM), "--set", "ball.x0=[0.1, 0, 0.6, 0]", "--log", str(log)])
    out = capsys.readouterr().out
    assert code == 1
    assert "by fell: the ball left the plate" in out and "NO: it left the plate" in out
    rows = list(csv.DictReader(open(log)))
    ticks = int(out.split(" ticks,")[0].split()[-1])
    # every tick up to the stop on which the plant (every 3rd) or the controller (every 50th) ran
    # is logged, the stop's included: 0.05 m to the edge at about 0.6 m/s is ~0.08 s
    assert len(rows) == len(set(range(0, ticks, 3)) | set(range(0, ticks, 50))) and 0.05 < ticks / 1500 < 0.2
    assert round(float(rows[-1]["t"]) * 1500) == ticks - 1
    assert float(rows[-1]["on_plate"]) == 0.0 and float(rows[-2]["on_plate"]) == 1.0
    assert abs(float(rows[-1]["X_true[0]"])) <= 0.15  # frozen at the edge, not past it, not NaN


def test_stop_block_conditions():
    zero, nonzero = block_class("stop")("a", 0.1), block_class("stop")("b", 0.1, when="nonzero")
    zero.output(1.0), nonzero.output(0.0)
    assert zero.stopped == 0.0 and nonzero.stopped == 0.0
    zero.output(0.0), nonzero.output(float("nan"))
    assert zero.stopped == 1.0 and nonzero.stopped == 1.0


def test_same_seed_same_log_other_seed_other_log(tmp_path):
    logs = []
    for i, seed in enumerate((7, 7, 8)):
        p = tmp_path / f"{i}.csv"
        assert main(["run", str(SIM), "--duration", "1", "--seed", str(seed), "--log", str(p),
                     "--signals", "camera.meas", "--log-rate", "30"]) == 0
        logs.append(p.read_text())
    assert logs[0] == logs[1] and logs[0] != logs[2]


def test_seed_on_a_graph_without_noise_is_a_usage_error(capsys):
    from conftest import CONTROLLER

    assert main(["run", str(CONTROLLER), "--seed", "1", "--duration", "0.1"]) == 2
    assert "no block" in capsys.readouterr().err


def test_subsystem_ports_read_the_signal_that_feeds_them():
    g = plateflow.load_graph(SIM)
    for _ in range(200):
        g.tick()
    np.testing.assert_array_equal(g.reader("ctl.X")(), g.read("estimator.X"))
    np.testing.assert_array_equal(g.reader("ctl.q_target")(), g.read("ctl.integrator.q_target"))


def test_plot_draws_the_run_in_four_panels(tmp_path):
    """The PNG read back: its size, and in each quadrant (path, x and y, tilts, wrist joints) the
    ball's or the first signal's colour (matplotlib's C0) drawn, and the step's target mark (C3)
    in the path panel."""
    import matplotlib.image

    p = tmp_path / "run.png"
    assert main(["run", str(SIM), "--duration", "2", "--plot", str(p)]) == 0
    img = matplotlib.image.imread(p)[:, :, :3]
    h, w = img.shape[:2]
    assert (w, h) == (1320, 935)

    def count(region, rgb):
        return int((np.abs(region - np.array(rgb) / 255).max(axis=2) < 0.06).sum())

    quadrants = [img[: h // 2, : w // 2], img[: h // 2, w // 2:], img[h // 2:, : w // 2], img[h // 2:, w // 2:]]
    assert [count(q, (31, 119, 180)) > 50 for q in quadrants] == [True] * 4  # C0 lines in every panel
    assert count(quadrants[0], (214, 39, 40)) > 50  # the target's cross
    assert count(quadrants[1], (214, 39, 40)) == 0


def test_another_plate_mount_balances_as_well():
    """The mount set once (plate_rpy (0, 0, 0) and an 8 cm offset instead of (0, 0, pi/2) and
    5 cm) reaches the controller's kinematics and level reference, the plant's plate motion and
    the estimator alike: it balances as the default does, and wrist_3 does not wind up."""
    mount = {"plate_rpy": [0.0, 0.0, 0.0], "plate_offset": [0.0, 0.0, 0.08]}
    g = plateflow.load_graph(SIM, mount)
    assert np.abs(g.blocks["ctl.kin"]._R_home - np.eye(3)).max() > 0.5  # R_ref is no longer the identity
    _, rec, res = simulate(SIM, 10.0, mount)
    s = rec.scores()
    assert s["on_plate"] and s["settling_s"] <= 2.5 and s["overshoot_pct"] <= 10.0
    _, rec, _ = simulate(SIM, 20.0, {**mount, "reference.kind": "circle", "reference.amplitude": 0.08})
    assert rec.scores()["rms_error_m"] <= 0.004
    # wrist_3 (home 0) turns back and forth with the plate-pose IK (it takes the base's share of
    # the plate's yaw, 0.032 rad at most on this mount) but does not wind up: its mean over the
    # last half is within 0.1 mrad of home
    q5 = rec.q[: rec.n, 5]
    assert np.abs(q5).max() < 0.05 and abs(q5[rec.n // 2:].mean()) < 1e-4
