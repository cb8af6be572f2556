"""The feed-forward variant of the controller (graphs/ball_on_plate_ff.yaml), a graph edit of the
seed's pipeline: its tilt against the closed form, its loop margins against the seed's, and its
tracking on the closed loop."""

import math

import numpy as np
import pytest
from conftest import ROOT, make_block

import plateflow
from plateflow.runners.analysis import loop as analysis
from plateflow.runners.analysis.linearize import operating_point
from plateflow.runners.ballplate.scenario import simulate

FF = ROOT / "graphs" / "ball_on_plate_ff.yaml"
SIM, SIM_FF = ROOT / "graphs" / "sim_closed_loop.yaml", ROOT / "graphs" / "sim_closed_loop_ff.yaml"
G, C = 9.81, 2 / 5


def test_feed_forward_tilt_on_a_circle_is_a_w2_over_the_rolling_gain_toward_the_centre():
    """On the circle the reference acceleration is A w^2 toward the centre; the tilt that rolls a
    solid ball that way is u_ff = A w^2 / (g / (1 + c)) in magnitude, and (u_x > 0 rolls toward
    -x) it points along the ball's position from the centre. With the ball on its reference the
    PID adds nothing, so the tilt the controller sends to the wiring is u_ff itself."""
    A, T = 0.08, 10.0
    w = 2 * math.pi / T
    g = plateflow.load_graph(FF)
    ref = make_block("reference", "ref", 1 / 30, kind="circle", amplitude=A, period=T)
    q = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
    for _ in range(40):
        r, a = ref.output()
        g.step({"X": r, "r": r, "q": q, "a_ref": a})
        u = np.array([g.read("tilt_x.y"), g.read("tilt_y.y")])
        assert np.linalg.norm(u) == pytest.approx(A * w * w * (1 + C) / G, rel=1e-4)  # ff_gain has 5 digits
        np.testing.assert_allclose(u / np.linalg.norm(u), r[:2] / A, atol=1e-9)


def test_the_tilt_clip_acts_on_the_sum():
    g = plateflow.load_graph(FF)
    zero, q = np.zeros(4), np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0])
    g.step({"X": np.array([0.1, 0.0, 0.0, 0.0]), "r": zero, "q": q, "a_ref": np.array([-1.0, 0.0])})
    assert g.read("pid_x.u") == pytest.approx(0.13)  # kp 1.3 x 0.1 m: inside the PID's own (wide) clip
    assert g.read("ff.y")[0] == pytest.approx(0.14271)
    assert g.read("tilt_x.y") == 0.15  # 0.27 clipped to u_max


def test_the_feed_forward_leaves_the_loop_margins_as_they_were():
    """It acts outside the loop: the loop opened at the PID output is the same system."""
    seed = analysis.loop_at(operating_point(SIM, "home"), "ctl.pid_x.u")
    ff = analysis.loop_at(operating_point(SIM_FF, "home"), "ctl.pid_x.u")
    assert ff.pm_deg == pytest.approx(seed.pm_deg, abs=1e-6) and ff.gm_db == pytest.approx(seed.gm_db, abs=1e-6)
    assert ff.w_gc == pytest.approx(seed.w_gc, rel=1e-9) and ff.ms == pytest.approx(seed.ms, rel=1e-9)


@pytest.mark.parametrize("kind, seconds, key, bound", [
    ("circle", 30.0, "rms_error_m", 0.002),   # the seed's loop: 3.39 mm
    ("figure8", 30.0, "rms_error_m", 0.002),  # 6.21 mm
    ("square", 30.0, "rms_error_m", 0.003),   # 9.72 mm (smooth corners here)
    ("step", 10.0, "overshoot_pct", 5.0),
    ("step", 10.0, "settling_s", 1.0),        # the seed's loop: 1.30 s (a raw step)
])
def test_the_variant_tracks_within_the_targets(kind, seconds, key, bound):
    over = {"reference.kind": kind, "camera.seed": 0}
    if kind == "circle":
        over["reference.amplitude"] = 0.08
    _, rec, res = simulate(SIM_FF, seconds, over)
    s = rec.scores()
    assert res.stopped_by is None and s["on_plate"]
    assert s[key] <= bound
