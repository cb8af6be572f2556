"""The library blocks added beside the pipeline's: transfer_function against scipy.signal's
discretisation and simulation (an implementation apart from python-control's sample_system, which
the block uses) and the defining properties of prewarped Tustin and the matched map; deadband by
hand, and named by `analyze` where it cuts the loop."""

import math
import re

import numpy as np
import pytest
import scipy.signal as sig
from conftest import ROOT, make_block

import plateflow
from plateflow.problems import GraphError

DT = 0.01


def response(b, u):
    """y over the input sequence u, ticked as a graph ticks the block: output, then update."""
    y = []
    b.reset()
    for v in u:
        y.append(b.output(v) if b.feedthrough["y"] else b.output())
        if b.update is not None:
            b.update(v)
    return np.array(y)


def compiled(type_name, **params):
    b = make_block(type_name, "tf", DT, **params)
    b.compiled = True
    b.configure()
    return b


SECOND_ORDER = {"num": [400.0], "den": [1.0, 8.0, 400.0]}  # wn 20 rad/s, zeta 0.2
LEAD = {"num": [0.1, 1.0], "den": [0.01, 1.0]}  # (0.1 s + 1) / (0.01 s + 1): proper, feeds through


@pytest.mark.parametrize("G, method, scipy_method", [(SECOND_ORDER, "zoh", "zoh"), (SECOND_ORDER, "tustin", "bilinear"),
                                                     (LEAD, "zoh", "zoh"), (LEAD, "tustin", "bilinear")])
def test_the_step_response_is_scipys_discretisation_simulated(G, method, scipy_method):
    """200 ticks of a unit step (and of a random input) through the block and through
    scipy.signal.cont2discrete + dlsim of the same G(s): equal to 1e-12."""
    b = make_block("transfer_function", "tf", DT, method=method, **G)
    numd, dend, _ = sig.cont2discrete((G["num"], G["den"]), DT, method=scipy_method)
    rng = np.random.default_rng(0)
    for u in (np.ones(200), rng.normal(size=200)):
        _, want = sig.dlsim((np.trim_zeros(np.ravel(numd), "f"), dend, DT), u)  # zoh leads with a 0
        np.testing.assert_allclose(response(b, u), np.ravel(want), rtol=0, atol=1e-12)
    assert b.feedthrough["y"] == (() if method == "zoh" and G is SECOND_ORDER else ("u",))


def test_prewarped_tustin_matches_the_continuous_response_at_the_prewarp_frequency():
    """A notch s^2 + w0^2 over s^2 + (w0 / Q) s + w0^2 at 12 Hz, Q 2, at 100 Hz: prewarped at 12 Hz,
    G(e^(j w0 dt)) = G(j w0) = 0 exactly; plain Tustin moves the notch (at 12 Hz it is not 0)."""
    w0 = 2 * math.pi * 12.0
    G = {"num": [1.0, 0.0, w0 * w0], "den": [1.0, w0 / 2.0, w0 * w0]}
    z = np.exp(1j * w0 * DT)
    warped = make_block("transfer_function", "tf", DT, method="tustin", prewarp=12.0, **G)
    plain = make_block("transfer_function", "tf", DT, method="tustin", **G)
    at = lambda b: np.polyval(b.numd, z) / np.polyval(b.dend, z)  # noqa: E731
    assert abs(at(warped)) < 1e-12 and abs(at(plain)) > 0.05
    f = 3.0  # elsewhere the prewarped map is s = (w0 / tan(w0 dt / 2)) (z - 1) / (z + 1), by hand
    zf = np.exp(2j * math.pi * f * DT)
    s = w0 / math.tan(w0 * DT / 2) * (zf - 1) / (zf + 1)
    want = np.polyval(G["num"], s) / np.polyval(G["den"], s)
    assert np.polyval(warped.numd, zf) / np.polyval(warped.dend, zf) == pytest.approx(want, abs=1e-12)


def test_matched_maps_poles_and_zeros_by_the_exponential_and_keeps_the_dc_gain():
    """(s + 5) / ((s + 2)(s + 30)), matched: zeros and poles at e^(p dt), G(1) = G(0) = 5 / 60."""
    b = make_block("transfer_function", "tf", DT, num=[1.0, 5.0], den=[1.0, 32.0, 60.0], method="matched")
    np.testing.assert_allclose(np.sort(np.roots(b.dend)), np.sort(np.exp(np.array([-30.0, -2.0]) * DT)), atol=1e-14)
    assert np.abs(np.roots(b.numd) - np.exp(-5.0 * DT)).min() < 1e-14
    assert np.polyval(b.numd, 1.0) / np.polyval(b.dend, 1.0) == pytest.approx(5.0 / 60.0, rel=1e-12)


def test_a_z_domain_filter_is_taken_as_given_and_runs_on_each_element():
    """A moving average (z + 1) / (2 z) on 3 elements: y_k = (u_k + u_(k-1)) / 2 for each."""
    b = make_block("transfer_function", "tf", DT, num=[0.5, 0.5], den=[1.0, 0.0], domain="z", n=3)
    u = np.arange(12.0).reshape(4, 3)
    b.reset()
    out = []
    for v in u:
        out.append(b.output(v).copy())
        b.update(v)
    np.testing.assert_allclose(out, np.vstack([u[:1] / 2, (u[1:] + u[:-1]) / 2]), atol=1e-15)


@pytest.mark.parametrize("G", [SECOND_ORDER, LEAD])
def test_compiled_equals_python(G):
    """The compiled update sums A x in its own order: equal to rounding (1e-13 over 300 ticks)."""
    rng = np.random.default_rng(1)
    u = rng.normal(size=300)
    np.testing.assert_allclose(response(compiled("transfer_function", **G), u),
                               response(make_block("transfer_function", "tf", DT, **G), u), rtol=0, atol=1e-13)


@pytest.mark.parametrize("params, said", [
    ({"num": [1.0, 0.0, 0.0], "den": [1.0, 1.0]}, "not proper"),
    ({"num": [1.0], "den": [0.0, 1.0]}, "non-zero leading coefficient"),
    ({"num": [1.0], "den": [1.0, 1.0], "prewarp": 5.0}, "prewarp goes with domain: s and method: tustin"),
    ({"num": [1.0], "den": [1.0, 1.0], "method": "tustin", "prewarp": 60.0}, "Nyquist"),
])
def test_a_filter_that_cannot_be_is_a_load_error_naming_the_block(tmp_path, params, said):
    g = tmp_path / "g.yaml"
    spec = ", ".join(f"{k}: {v}" for k, v in params.items())
    g.write_text(f"rate: 100\ninputs: {{u: {{unit: m}}}}\noutputs: {{y: {{unit: m}}}}\nblocks:\n"
                 f"  f: {{type: transfer_function, {spec}}}\nconnections: [u -> f.u, f.y -> y]\n")
    with pytest.raises(GraphError) as e:
        plateflow.load_graph(g)
    assert "f" in str(e.value) and said in str(e.value)


def test_in_a_graph_it_steps_like_the_block():
    """The block in a graph file, stepped by the graph: the same numbers."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        g = Path(d) / "g.yaml"
        g.write_text("rate: 100\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\nblocks:\n"
                     "  f: {type: transfer_function, num: [400.0], den: [1.0, 8.0, 400.0], unit: m}\n"
                     "connections: [u -> f.u, f.y -> y]\n")
        graph = plateflow.load_graph(g)
        got = [graph.step({"u": 1.0})["y"] for _ in range(50)]
    want = response(make_block("transfer_function", "tf", DT, **SECOND_ORDER), np.ones(50))
    np.testing.assert_allclose(got, want, atol=1e-15)


def test_a_deadband_passes_the_excess_beyond_its_band():
    """w = 0.002: y = 0 inside, u -+ w outside, per element with one width each."""
    b = make_block("deadband", "db", DT, width=0.002)
    assert [b.output(u) for u in (0.0, 0.0015, -0.002, 0.005, -0.0035)] == pytest.approx([0, 0, 0, 0.003, -0.0015],
                                                                                      abs=1e-18)
    v = make_block("deadband", "db", DT, n=3, width=[0.1, 0.2, 0.3])
    np.testing.assert_allclose(v.output(np.array([0.05, -0.5, 0.4])), [0.0, -0.3, 0.1], atol=1e-15)
    assert "elements [0]" in v.saturation(np.array([0.05, -0.5, 0.4]))
    assert v.saturation(np.array([0.5, -0.5, 0.4])) is None


def test_analyze_names_the_deadband_that_cuts_the_loop(tmp_path):
    """The shipped loop with a deadband of 2 mrad after pid_x: at home (u = 0) its slope is 0, the
    loop at pid_x.u is L = 0, and analyze says which block cut it."""
    import subprocess
    import sys

    from conftest import ROOT

    pose = (ROOT / "graphs" / "ball_on_plate_pose.yaml").read_text()
    pose = pose.replace("  - pid_x.u -> wiring.u_x", "  - pid_x.u -> db.u\n  - db.y -> wiring.u_x")
    pose = pose.replace("\n  pid_x: ", "\n  db:         {type: deadband, width: 0.002}\n  pid_x: ", 1)
    (tmp_path / "pose.yaml").write_text(pose)
    loop = (ROOT / "graphs" / "sim_closed_loop.yaml").read_text().replace("include: ball_on_plate_pose.yaml",
                                                                          "include: pose.yaml")
    (tmp_path / "loop.yaml").write_text(loop)
    r = subprocess.run([sys.executable, "-m", "plateflow", "analyze", str(tmp_path / "loop.yaml"), "--open-at", "ctl.pid_x.u"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "no feedback" in r.stdout and "cut at the operating point by ctl.db: slope 0 for |u| < 0.002" in r.stdout


def test_the_blocks_guides_notch_runs_in_the_shipped_loop(tmp_path):
    """The guide's YAML line, wired as it says into a copy of the controller, balances the
    simulated step (exit 0, the ball on the plate) like the loop without it."""
    import subprocess
    import sys

    from conftest import ROOT, notched_loop

    notched_loop(ROOT / "graphs", tmp_path)
    r = subprocess.run([sys.executable, "-m", "plateflow", "run", str(tmp_path / "loop.yaml"), "--duration", "3",
                        "--set", "reference.kind=step"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "ctl.notch" in subprocess.run([sys.executable, "-m", "plateflow", "check", str(tmp_path / "loop.yaml")],
                                         capture_output=True, text=True, timeout=300).stdout


# --- lead_lag ---------------------------------------------------------------------------------
@pytest.mark.parametrize("zero, pole", [(1.0, 10.0), (5.0, 0.5)])  # a lead, a lag
def test_lead_lag_is_the_bilinear_map_prewarped_at_its_centre(zero, pole):
    """C(s) = k (s / wz + 1) / (s / wp + 1) through scipy.signal.bilinear at the sample rate that
    prewarps to the centre fc = sqrt(zero pole) (s = 2 fs' (z - 1) / (z + 1), 2 fs' = wc / tan(wc dt / 2)):
    the block's G(z) to 1e-12, its response to a random input by dlsim to 1e-12; at fc the
    discrete response equals C(j wc) to 1e-12, whose phase is the analytic
    asin((pole - zero) / (pole + zero)); its DC gain is k."""
    k = 2.5
    b = make_block("lead_lag", "ll", DT, zero=zero, pole=pole, gain=k)
    wz, wp, wc = 2 * math.pi * zero, 2 * math.pi * pole, 2 * math.pi * math.sqrt(zero * pole)
    numd, dend = sig.bilinear([k / wz, k], [1.0 / wp, 1.0], fs=wc / (2.0 * math.tan(wc * DT / 2.0)))
    np.testing.assert_allclose(b.numd, numd / dend[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.dend, dend / dend[0], rtol=0, atol=1e-12)
    u = np.random.default_rng(1).normal(size=300)
    _, want = sig.dlsim((numd, dend, DT), u)
    np.testing.assert_allclose(response(b, u), np.ravel(want), rtol=0, atol=1e-12)
    z = np.exp(1j * wc * DT)
    Gz = np.polyval(b.numd, z) / np.polyval(b.dend, z)
    Gs = k * (1j * wc / wz + 1) / (1j * wc / wp + 1)
    assert abs(Gz - Gs) < 1e-12
    assert np.angle(Gz) == pytest.approx(math.asin((pole - zero) / (pole + zero)), abs=1e-12)
    assert np.polyval(b.numd, 1.0) / np.polyval(b.dend, 1.0) == pytest.approx(k, rel=1e-12)


def test_lead_lag_by_zoh_is_scipys_and_compiled_equals_python():
    """method: zoh against scipy.signal.cont2discrete; on six elements, compiled equals Python (1e-13)."""
    b = make_block("lead_lag", "ll", DT, zero=2.0, pole=20.0, method="zoh")
    numd, dend, _ = sig.cont2discrete(([1 / (4 * math.pi), 1.0], [1 / (40 * math.pi), 1.0]), DT, method="zoh")
    np.testing.assert_allclose(b.numd, np.ravel(numd), rtol=0, atol=1e-12)
    u = np.random.default_rng(2).normal(size=(200, 6))
    params = {"zero": 2.0, "pole": 20.0, "n": 6}
    np.testing.assert_allclose(response(compiled("lead_lag", **params), u),
                               response(make_block("lead_lag", "ll", DT, **params), u), rtol=0, atol=1e-13)


# --- rate_limiter -----------------------------------------------------------------------------
def test_a_rate_limiter_ramps_at_its_rates_and_holds_on_nan():
    """rising 2/s, falling 1/s at dt 0.01: 0.02 a tick up, 0.01 down, by hand; the first tick
    passes its input (0.5); a NaN holds; within the rates the output is the input."""
    b = make_block("rate_limiter", "rl", DT, rising=2.0, falling=1.0)
    b.reset()
    got = [b.output(u) for u in [0.5, 1.0, 1.0, float("nan"), -1.0, 0.525, 0.53]]
    np.testing.assert_allclose(got, [0.5, 0.52, 0.54, 0.54, 0.53, 0.525, 0.53], rtol=0, atol=1e-15)


def test_a_rate_limiter_per_element_compiled_equals_python_and_linearises_to_a_pass_through():
    """Three elements with their own rates: compiled equals Python over a random walk with NaNs;
    linearised at rest (blockwise, by central differences) it is y = u: D = I, no dynamics."""
    from plateflow.runners.analysis.blockwise import _block_model

    params = {"n": 3, "rising": [1.0, 2.0, 3.0], "falling": [0.5, 1.0, 1.5]}
    u = np.cumsum(np.random.default_rng(3).normal(scale=0.02, size=(300, 3)), axis=0)
    u[[50, 120], [1, 2]] = np.nan
    py = response(make_block("rate_limiter", "rl", DT, **params), u)
    np.testing.assert_allclose(response(compiled("rate_limiter", **params), u), py, rtol=0, atol=1e-15)
    assert np.all(np.isfinite(py)) and np.all(np.abs(np.diff(py, axis=0)) <= np.array([0.01, 0.02, 0.03]) + 1e-15)
    b = make_block("rate_limiter", "rl", DT, **params)
    b.reset()
    b.output(np.zeros(3))
    m = _block_model(b, {"y": np.zeros(3), "started": 1.0}, [np.zeros(3)])
    np.testing.assert_allclose(m.D, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(m.C, 0.0, atol=1e-9)


# --- saturation and discrete_derivative --------------------------------------------------------
def test_a_saturation_holds_each_element_within_its_own_limits():
    """Asymmetric limits per element by hand; compiled equals Python; on a limit at the operating
    point it says so (slope 0: what analyze prints); lower above upper is a load error naming it."""
    b = make_block("saturation", "sat", DT, n=3, lower=[0.0, -2.0, -0.5], upper=[1.0, 0.5, 0.5])
    u = np.array([1.5, -3.0, 0.25])
    np.testing.assert_array_equal(b.output(u), [1.0, -2.0, 0.25])
    np.testing.assert_array_equal(compiled("saturation", n=3, lower=[0.0, -2.0, -0.5], upper=[1.0, 0.5, 0.5]).output(u),
                                  [1.0, -2.0, 0.25])
    assert "slope 0 at its limits [0, 1] (elements [0, 1])" in b.saturation(u) and b.saturation(np.array([0.5, 0, 0])) is None
    s = make_block("saturation", "sat", DT, lower=0.0, upper=1.0)
    assert [s.output(v) for v in (-1.0, 0.3, 2.0)] == [0.0, 0.3, 1.0]
    with pytest.raises(ValueError, match="lower 1 above upper 0"):
        make_block("saturation", "sat", DT, lower=1.0, upper=0.0)


@pytest.mark.parametrize("tau", [0.0, 0.05])
def test_a_discrete_derivative_is_scipys_backward_difference_of_s_over_tau_s_plus_1(tau):
    """s / (tau s + 1) by scipy.signal.cont2discrete's backward difference, simulated by dlsim
    from rest (the input starts at 0): the block's response to 1e-12, one element and six alike;
    a NaN gives 0 and leaves the state (the next finite input differences against the last finite one)."""
    u = np.concatenate([[0.0], np.cumsum(np.random.default_rng(4).normal(size=199))])
    numd, dend, _ = sig.cont2discrete(([1.0, 0.0], [tau, 1.0]), DT, method="backward_diff") if tau else \
        (np.array([[1.0, -1.0]]) / DT, np.array([1.0, 0.0]), DT)
    _, want = sig.dlsim((np.ravel(numd), np.ravel(dend), DT), u)
    np.testing.assert_allclose(response(make_block("discrete_derivative", "d", DT, tau=tau), u), np.ravel(want),
                               rtol=0, atol=1e-12)
    six = response(make_block("discrete_derivative", "d", DT, tau=tau, n=6), np.repeat(u[:, None], 6, axis=1))
    np.testing.assert_allclose(six, np.repeat(np.ravel(want)[:, None], 6, axis=1), rtol=0, atol=1e-12)
    d = make_block("discrete_derivative", "d", DT, tau=0.0)
    d.reset()
    assert [d.output(v) for v in (1.0, 1.5, float("nan"), 2.5)] == pytest.approx([0.0, 50.0, 0.0, 100.0], abs=1e-12)


# --- notch ------------------------------------------------------------------------------------
@pytest.mark.parametrize("depth", [0.0, 0.1])
def test_a_notch_is_as_deep_at_its_centre_as_the_continuous_one_and_unity_far_from_it(depth):
    """f0 12 Hz, Q 2 at 100 Hz: the block's G(z) is scipy.signal.bilinear's map of
    (s^2 + 2 d z w0 s + w0^2) / (s^2 + 2 z w0 s + w0^2) at the rate that prewarps to f0, to 1e-12;
    |G| at f0 is the depth (to 1e-12), at DC 1, and the -3 dB points of a full notch are
    f0 (sqrt(1 + 1 / (4 Q^2)) +- 1 / (2 Q)) of the continuous one, mapped by the prewarp."""
    f0, q = 12.0, 2.0
    b = make_block("notch", "n", DT, f0=f0, q=q, depth=depth)
    w0, z = 2 * math.pi * f0, 1 / (2 * q)
    numd, dend = sig.bilinear([1.0, 2 * depth * z * w0, w0 * w0], [1.0, 2 * z * w0, w0 * w0],
                              fs=w0 / (2 * math.tan(w0 * DT / 2)))
    np.testing.assert_allclose(b.numd, numd / dend[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.dend, dend / dend[0], rtol=0, atol=1e-12)
    G = lambda f: np.polyval(b.numd, np.exp(2j * math.pi * f * DT)) / np.polyval(b.dend, np.exp(2j * math.pi * f * DT))  # noqa: E731
    assert abs(G(f0)) == pytest.approx(depth, abs=1e-12) and abs(G(0.0)) == pytest.approx(1.0, abs=1e-12)
    if depth == 0.0:
        K = w0 / math.tan(w0 * DT / 2)  # s = K (z - 1) / (z + 1): a continuous w maps to 2 atan(w / K) / dt
        for side in (+1, -1):
            w3 = w0 * (math.sqrt(1 + 1 / (4 * q * q)) + side / (2 * q))
            assert abs(G(math.atan(w3 / K) / (math.pi * DT))) == pytest.approx(1 / math.sqrt(2), abs=1e-9)


# --- biquad -----------------------------------------------------------------------------------
def test_a_biquad_in_s_is_the_bilinear_map_prewarped_at_its_natural_frequency():
    """A resonance 400 / (s^2 + 8 s + 400) (wn 20 rad/s) at 100 Hz: the block's G(z) is
    scipy.signal.bilinear's at the rate that prewarps to wn, to 1e-12, so |G(e^(j wn dt))| is the
    continuous |G(j wn)| = 400 / (8 wn) = 2.5 exactly; with f0 given, prewarped there instead."""
    b = make_block("biquad", "q", DT, b=[0.0, 0.0, 400.0], a=[1.0, 8.0, 400.0])
    wn = 20.0
    numd, dend = sig.bilinear([400.0], [1.0, 8.0, 400.0], fs=wn / (2 * math.tan(wn * DT / 2)))
    np.testing.assert_allclose(b.numd, np.r_[np.zeros(3 - numd.size), numd] / dend[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.dend, dend / dend[0], rtol=0, atol=1e-12)
    z = np.exp(1j * wn * DT)
    assert abs(np.polyval(b.numd, z) / np.polyval(b.dend, z)) == pytest.approx(2.5, abs=1e-12)
    at = make_block("biquad", "q", DT, b=[0.0, 0.0, 400.0], a=[1.0, 8.0, 400.0], f0=10.0)
    w = 2 * math.pi * 10.0
    _, dend = sig.bilinear([400.0], [1.0, 8.0, 400.0], fs=w / (2 * math.tan(w * DT / 2)))
    np.testing.assert_allclose(at.dend, dend / dend[0], rtol=0, atol=1e-12)


def test_a_biquad_in_z_filters_as_scipys_lfilter_on_each_element():
    """A digital low-pass from scipy.signal.iirfilter (b, a as given) on two elements: the block's
    outputs are lfilter's, to 1e-12."""
    bz, az = sig.iirfilter(2, 0.2, btype="low", ftype="butter")
    b = make_block("biquad", "q", DT, b=list(bz * 2.0), a=list(az * 2.0), domain="z", n=2)  # a0 = 2: normalised
    u = np.random.default_rng(5).normal(size=(60, 2))
    y = response(b, list(u))
    np.testing.assert_allclose(y, sig.lfilter(bz, az, u, axis=0), rtol=0, atol=1e-12)


def test_a_biquad_compiled_equals_python_on_each_element():
    """Its compiled update (the transfer function's kernel) against its Python one, a resonance on
    three elements over 300 ticks: equal to rounding."""
    params = {"b": [0.0, 0.0, 400.0], "a": [1.0, 8.0, 400.0], "n": 3}
    u = list(np.random.default_rng(2).normal(size=(300, 3)))
    np.testing.assert_allclose(response(compiled("biquad", **params), u), response(make_block("biquad", "q", DT, **params), u),
                               rtol=0, atol=1e-13)


@pytest.mark.parametrize("params, said", [({"a": [0.0, 1.0, 1.0]}, "a0 (the leading denominator coefficient) is 0"),
                                          ({"domain": "z", "f0": 5.0}, "f0 (the prewarping frequency) goes with domain: s")])
def test_a_biquad_that_cannot_be_is_refused(params, said):
    with pytest.raises(ValueError, match=re.escape(said)):
        make_block("biquad", "q", DT, **params)


# --- sample_hold ------------------------------------------------------------------------------
def test_a_sample_hold_at_its_rate_holds_a_faster_signal_between_its_ticks(write_graph):
    """u at 100 Hz through a sample_hold at 10 Hz: y at each base tick k is u at the last tick
    that is a multiple of 10, by hand."""
    path = write_graph("rate: 100\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\n"
                       "blocks:\n  zoh: {type: sample_hold, rate: 10}\nconnections: [u -> zoh.u, zoh.y -> y]\n")
    g = plateflow.load_graph(path)
    u = np.sin(np.arange(45) * 0.37)
    y = [g.step({"u": float(v)})["y"] for v in u]
    assert y == [u[k - k % 10] for k in range(45)]


def test_a_triggered_sample_hold_takes_the_input_on_each_rising_edge_only():
    """The first tick samples; then only where the trigger rises through 0.5 (not while it stays
    up, not on its fall), by hand."""
    b = make_block("sample_hold", "s", DT, trigger="rising", n=2)
    u = [np.array([k, -k], float) for k in range(8)]
    trig = [0.0, 0.0, 1.0, 1.0, 0.2, 0.7, 0.5, 0.9]
    got = []
    for v, t in zip(u, trig):
        got.append(b.output(v, t).copy())
        b.update(v, t)
    assert [g[0] for g in got] == [0, 0, 2, 2, 2, 5, 5, 7]


def test_the_reference_lists_every_type_once_grouped_and_the_ports_a_setting_adds():
    """The generated block reference: each built-in type has one section, under the
    group Simulink's browser would put it in (the filters with the linear systems, saturation
    with the discontinuities); the estimator's qdot and J_r inputs, which the shipped robot graph
    wires, are listed as coming with tilt_rate: true, and sample_hold's trigger with trigger: rising."""
    from plateflow.blocks import BUILTIN
    from plateflow.runners.docs.reference_pages import blocks_page

    page = blocks_page()
    sections = re.findall(r"^### `(\w+)`$", page, re.M)
    assert sorted(sections) == sorted(BUILTIN)  # what ships: not the types other tests register in this process
    assert "`blocks/models/ur7e.urdf (shipped)`" in page and str(ROOT) not in page  # the same page on any machine
    groups = {m.group(1): m.start() for m in re.finditer(r"^## (.+)$", page, re.M)}

    def group_of(t):
        at = page.index(f"### `{t}`")
        return max((g for g, start in groups.items() if start < at), key=groups.get)
    assert group_of("biquad") == group_of("notch") == group_of("transfer_function")
    assert group_of("saturation").startswith("Discontinuities") and group_of("reference") == "Sources"
    est = page[page.index("### `ball_estimator`"):]
    assert "| `qdot` | [6] | rad/s | measured joint speeds (with `tilt_rate: true`) |" in est.split("### ")[1]
    assert "(with `trigger: rising`)" in page[page.index("### `sample_hold`"):].split("### ")[1]
