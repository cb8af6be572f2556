"""Loop analysis: the linearised graph against hand-derived models and the nonlinear simulation."""

import json
import math

import control
import numpy as np
import pytest
from conftest import ROOT
from scipy.optimize import brentq

from plateflow.runners.analysis import loop as analysis
from plateflow.runners.analysis.blockwise import block_models, interconnected
from plateflow.runners.analysis.linearize import Probe, linearize, operating_point
from plateflow.runners.cli import main

SIM = ROOT / "graphs" / "sim_closed_loop.yaml"

CLOSED_FORM = """
name: closed_form
rate: 50
blocks:
  plant: {type: lti, A: [[0, 1], [0, 0]], B: [[0], [-2.0]], C: [[1, 0], [0, 1]], u_unit: rad, y_unit: [m, m/s]}
  pid:   {type: pid, kp: 0.8, ki: 0.3, kd: 0.6, i_max: 10.0, u_max: 10.0}
  lp:    {type: lowpass, n: 0, tau: 0.05}
  delay: {type: delay, shape: [], ticks: 2}
connections:
  - plant.y[0] -> pid.e_p
  - plant.y[1] -> pid.e_v
  - pid.u -> lp.u
  - lp.y -> delay.u
  - delay.y -> plant.u
"""


def hand_loop(z, T=0.02, b=-2.0, kp=0.8, ki=0.3, kd=0.6, tau=0.05, ticks=2):
    """The loop at pid.u by hand, factored (evaluated as written, no polynomial expansion):
    ZOH double integrator (position b T^2 (z+1) / 2 (z-1)^2, velocity b T / (z-1)), PID with
    I_k = I_{k-1} + T e_k (T z / (z-1)), low-pass a z / (z - 1 + a), delay z^-ticks;
    L = -(PID . plant . low-pass . delay)."""
    pos = b * T**2 * (z + 1) / (2 * (z - 1) ** 2)
    vel = b * T / (z - 1)
    a = 1 - math.exp(-T / tau)
    return -((kp + ki * T * z / (z - 1)) * pos + kd * vel) * (a * z / (z - (1 - a))) * z**-ticks


def hand_margins(T=0.02):
    """Gain and phase crossovers of hand_loop solved by bisection from a dense grid."""
    L = lambda w: hand_loop(np.exp(1j * w * T))  # noqa: E731
    w = np.logspace(-1, math.log10(0.999 * math.pi / T), 20000)  # Nyquist itself is real: not a crossover
    mag, im = np.abs(L(w)) - 1, L(w).imag
    gc = [brentq(lambda x: abs(L(x)) - 1, w[i], w[i + 1], xtol=1e-14) for i in np.nonzero(np.diff(np.sign(mag)))[0]]
    pc = [brentq(lambda x: L(x).imag, w[i], w[i + 1], xtol=1e-14) for i in np.nonzero(np.diff(np.sign(im)))[0]
          if L(w[i]).real < 0]
    return L, gc, pc


def test_closed_form_loop_equals_the_hand_derived_one(write_graph):
    op = operating_point(write_graph(CLOSED_FORM), "home", settle=0.0)
    loop = analysis.loop_at(op, "pid.u")
    assert loop.lifted.single_rate and loop.L.dt == 0.02
    L, gc, pc = hand_margins()
    for w in (0.1, 0.7, 2.0, 5.0, 20.0, 100.0):
        assert loop.at(w) == pytest.approx(L(w), rel=1e-9)
    # one gain crossover; the loop (triple integrator and a lead) is conditionally stable, with
    # a phase crossover below it (a gain-reduction margin) and one above it
    assert len(gc) == 1 and len(pc) == 2
    assert loop.w_gc == pytest.approx(gc[0], abs=1e-6)
    assert loop.pm_deg == pytest.approx(180 + math.degrees(np.angle(L(gc[0]))), abs=1e-6)
    # the gain margin is the one nearest instability on a log scale (python-control's convention):
    # here the lower crossover, a gain reduction of 9.02 dB, not the upper one's +26.3 dB
    gm_hand = [-20 * math.log10(abs(L(x).real)) for x in pc]
    assert abs(gm_hand[0]) < abs(gm_hand[1])
    assert loop.w_pc == pytest.approx(pc[0], abs=1e-6)
    assert loop.gm_db == pytest.approx(gm_hand[0], abs=1e-6)
    # delay margin from the hand-derived crossover alone: the phase margin over the crossover frequency
    pm_hand = math.radians(180 + math.degrees(np.angle(L(gc[0]))))
    assert loop.delay_margin_s == pytest.approx(pm_hand / gc[0], rel=1e-6)
    # the second route: each block's own model joined by python-control's interconnect
    ic = control.ss(interconnected(op, open_at="pid.u"))
    assert ic.input_labels == ["pid/u[0]"] and ic.output_labels == ["pid/u[0]"]
    for w in (0.1, 2.0, 100.0):
        assert -complex(np.asarray(ic(np.exp(1j * w * 0.02))).reshape(-1)[0]) == pytest.approx(L(w), rel=1e-9)
    models = block_models(op)
    np.testing.assert_allclose(models["lp"].A, [[math.exp(-0.02 / 0.05)]], rtol=1e-9)  # the low-pass, exactly
    np.testing.assert_allclose(models["pid"].D, [[0.8 + 0.3 * 0.02, 0.6]], rtol=1e-9)  # kp + ki dt, kd
    # closed-loop poles: the roots of 1 + L by hand, L = N / D in z
    zz = np.poly1d([1, 0])
    T, b, kp, ki, kd, a = 0.02, -2.0, 0.8, 0.3, 0.6, 1 - math.exp(-0.02 / 0.05)
    D = 2 * (zz - 1) ** 3 * (zz - (1 - a)) * zz**2
    N = -((kp * (zz - 1) + ki * T * zz) * b * T**2 * (zz + 1) + 2 * kd * b * T * (zz - 1) ** 2) * a * zz
    roots = np.sort_complex(np.roots((D + N).coeffs))
    cl = analysis.closed_loop(op)
    assert cl.neutral == [] and len(cl.z) == len(roots) and cl.stable
    np.testing.assert_allclose(np.sort_complex(cl.z), roots, atol=1e-6)
    # the loop's own model closed again (what `plateflow analyze` does) gives the same poles
    closed = analysis.closed_loop(op, cut=loop.lifted)
    np.testing.assert_allclose(np.sort_complex(closed.z), roots, atol=1e-6)


def test_shipped_defaults_have_45_degrees_and_6_db_at_the_pid_output():
    op = operating_point(SIM, "home")
    for axis in ("ctl.pid_x.u", "ctl.pid_y.u"):
        loop = analysis.loop_at(op, axis)
        assert loop.pm_deg >= 45.0 and loop.gm_db >= 6.0
        assert loop.saturated == []
    assert analysis.closed_loop(op).stable


def test_small_step_predicted_by_python_control_matches_the_nonlinear_simulation():
    op = operating_point(SIM, "home")
    lin = linearize(op, drive=["reference.r"], measure=["ball.X"])
    H, n = lin.dt, round(3.0 / lin.dt)
    step = np.array([0.005, 0.0, 0.0, 0.0])
    U = np.tile(np.tile(step, len(lin.times["reference.r"]))[:, None], (1, n))
    res = control.forced_response(lin.ss, T=np.arange(n) * H, U=U)
    predicted = res.outputs.T.reshape(n, len(lin.times["ball.X"]), 4)[:, :, 0].ravel()  # x at 500 Hz

    probe = Probe(op, {"reference.r": "drive", "ball.X": "measure"})
    probe.restore()
    probe.sig["reference.r"].samples = step[None, :]
    probe.run(n * probe.period)
    simulated = np.array(probe.sig["ball.X"].seen)[: predicted.size, 0]
    assert simulated[-1] == pytest.approx(0.005, abs=5e-4)  # it did take the step
    rms = np.sqrt(np.mean((simulated - predicted) ** 2))
    assert rms <= 0.05 * 0.005


def test_sine_sweep_matches_the_prediction_around_crossover():
    op = operating_point(SIM, "home")
    fc = analysis.loop_at(op, "ctl.pid_x.u").w_gc / (2 * math.pi)
    points = analysis.sweep(op, "ctl.pid_x.u", [fc * k for k in (0.4, 0.6, 0.8, 1.0, 1.3, 1.8)], 0.005, periods=3)
    assert len(points) == 6
    for p in points:  # measured agreement 0.002 dB / 0.006 deg at this amplitude; a few % off would fail
        assert abs(20 * math.log10(abs(p.measured) / abs(p.predicted))) <= 0.01
        assert abs(math.degrees(np.angle(p.measured / p.predicted))) <= 0.05
    assert min(abs(p.measured) for p in points) < 1 < max(abs(p.measured) for p in points)  # spans crossover


def test_an_operating_point_with_the_tilt_clip_active_is_flagged():
    op = operating_point(SIM, "sim:0.2", {"ctl.u_max": 0.04})  # 0.10 m step: u = 1.3 * 0.1 wants 0.13 rad
    loop = analysis.loop_at(op, "ctl.pid_x.u")
    flagged = dict(loop.saturated)
    assert "ctl.pid_x" in flagged and "u_max" in flagged["ctl.pid_x"]
    assert "ctl.pid_y" not in flagged
    assert abs(loop.at(loop.w_gc if np.isfinite(loop.w_gc) else 1.0)) < 1e-6  # a clipped PID passes nothing


def test_analyze_cli_json_and_bad_input(capsys, tmp_path):
    assert main(["analyze", str(SIM), "--open-at", "ctl.pid_x.u", "--json", "--bode", str(tmp_path / "b.png")]) == 0
    doc = json.loads(capsys.readouterr().out)
    (loop,) = doc["loops"]
    assert loop["phase_margin_deg"] >= 45 and doc["closed_loop_stable"] and doc["saturated"] == []
    assert (tmp_path / "b.png").stat().st_size > 10_000
    assert main(["analyze", str(SIM), "--open-at", "ctl.pid_x.nope"]) == 2
    assert "not a block output" in capsys.readouterr().err
    assert main(["analyze", str(SIM), "--open-at", "ctl.pid_x.u", "--op", "later"]) == 2
    assert "expected home or sim:T" in capsys.readouterr().err
    assert main(["analyze", str(SIM), "--open-at", "ctl.kin.R_WP"]) == 2
    assert "scalar" in capsys.readouterr().err


def test_peak_sensitivity_against_the_hand_derived_loop(write_graph):
    """Ms = max over the unit circle of |1 / (1 + L)|, with L by hand (hand_loop), on a dense
    grid refined by a bounded search: a second computation, not the analysis's own."""
    from scipy.optimize import minimize_scalar

    op = operating_point(write_graph(CLOSED_FORM), "home", settle=0.0)
    loop = analysis.loop_at(op, "pid.u")
    L = lambda w: hand_loop(np.exp(1j * w * 0.02))  # noqa: E731
    w = np.logspace(-2, math.log10(math.pi / 0.02), 50000)
    s = np.abs(1 / (1 + L(w)))
    i = int(np.argmax(s))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    best = minimize_scalar(lambda x: -abs(1 / (1 + L(x))), bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-12})
    assert loop.ms == pytest.approx(-best.fun, rel=1e-6)


def test_the_bode_plot_is_titled_with_the_graph_file_s_name_not_its_path(tmp_path, monkeypatch):
    """A graph found by its shipped name resolves to a path in site-packages; the figure's title
    names the file only (a path ran off both sides of the plot)."""
    from plateflow.runners.analysis import plots
    from plateflow.runners.cli import main

    titles = []
    monkeypatch.setattr(plots, "plot_bode", lambda loop, path, title, *a: titles.append(title))
    graph = str(ROOT / "graphs" / "sim_closed_loop.yaml")
    assert main(["analyze", graph, "--open-at", "ctl.pid_x.u", "--bode", str(tmp_path / "b.png")]) == 0
    assert titles and titles[0].startswith("sim_closed_loop.yaml: loop at ctl.pid_x.u") and str(ROOT) not in titles[0]


COUPLED = """
name: coupled
rate: 50
blocks:
  plant: {type: lti, continuous: false, A: [[0.9, 0.2], [0.1, 0.5]], B: [[1, 0], [0, 1]], C: [[1, 0], [0, 1]]}
  k:     {type: gain, shape: [2], k: -0.2}
connections:
  - plant.y -> k.u
  - k.y -> plant.u
"""


def test_a_loop_opened_at_one_element_keeps_the_others_closed(write_graph, capsys):
    """A coupled two-input plant, x+ = A x + u, y = x, under u = -0.2 y. Opened at k.y[0] with
    element 1 still closed, by hand: (z - 0.5 + 0.2) y1 = 0.1 y0, so
    L0 = 0.2 / ((z - 0.9) - 0.2 0.1 / (z - 0.3)); at k.y[1], L1 = 0.2 / ((z - 0.5) - 0.02 / (z - 0.7)).
    Both equal loop_at's to 1e-9; the whole vector, or an element past its end, is refused naming
    the elements; the command line takes the element as a user writes it."""
    path = write_graph(COUPLED)
    op = operating_point(path, "home", settle=0.0)
    hand = {"k.y[0]": lambda z: 0.2 / ((z - 0.9) - 0.02 / (z - 0.3)),
            "k.y[1]": lambda z: 0.2 / ((z - 0.5) - 0.02 / (z - 0.7))}
    for signal, L in hand.items():
        loop = analysis.loop_at(op, signal)
        for w in (0.1, 1.0, 10.0, 100.0):
            assert loop.at(w) == pytest.approx(L(np.exp(1j * w * 0.02)), rel=1e-9)
    with pytest.raises(ValueError, match=r"k\.y\[0\] to k\.y\[1\]"):
        analysis.loop_at(op, "k.y")
    with pytest.raises(ValueError, match=r"k\.y\[2\]: k\.y has 2 elements \(0 to 1\)"):
        analysis.loop_at(op, "k.y[2]")
    assert main(["analyze", str(path), "--open-at", "k.y[1]", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["loops"][0]
    w = np.logspace(-2, math.log10(0.999 * math.pi / 0.02), 200000)
    ms = np.abs(1 / (1 + hand["k.y[1]"](np.exp(1j * w * 0.02)))).max()  # |L1| < 1 everywhere: no crossover
    assert out["signal"] == "k.y[1]" and out["peak_sensitivity"] == pytest.approx(ms, rel=1e-6)


NOTCHED = """
name: notched
rate: 100
blocks:
  plant: {type: transfer_function, domain: z, num: [0.05], den: [1, -0.95]}
  notch: {type: notch, f0: 12, q: 2, depth: 0.1}
  k:     {type: gain, k: -0.5}
connections:
  - plant.y -> notch.u
  - notch.y -> k.u
  - k.y -> plant.u
"""


def test_the_loop_with_a_notch_in_it_is_the_hand_built_python_control_loop(write_graph):
    """A first-order plant 0.05 / (z - 0.95) at 100 Hz, a notch at 12 Hz (Q 2, depth 0.1) on its
    output, u = -0.5 y: opened at k.y, L = 0.5 N(z) P(z), with N built by hand (scipy.signal's
    bilinear map at the rate that prewarps to 12 Hz) and joined by python-control: equal to
    loop_at's to 1e-7 across the band, the notch's dip at 12 Hz included."""
    import scipy.signal as sig

    dt, w0, z = 0.01, 2 * math.pi * 12.0, 1 / (2 * 2.0)
    nb, na = sig.bilinear([1.0, 2 * 0.1 * z * w0, w0 * w0], [1.0, 2 * z * w0, w0 * w0], fs=w0 / (2 * math.tan(w0 * dt / 2)))
    L = 0.5 * control.tf(nb, na, dt) * control.tf([0.05], [1.0, -0.95], dt)
    loop = analysis.loop_at(operating_point(write_graph(NOTCHED), "home", settle=0.0), "k.y")
    for w in np.r_[np.logspace(-1, math.log10(0.95 * math.pi / dt), 25), w0]:
        assert loop.at(w) == pytest.approx(complex(L(np.exp(1j * w * dt))), rel=1e-7), w
    assert abs(loop.at(w0)) == pytest.approx(0.1 * abs(0.5 * 0.05 / (np.exp(1j * w0 * dt) - 0.95)), rel=1e-9)
