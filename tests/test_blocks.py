"""Each docs/pipeline.md stage against values worked out by hand."""

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import Q_HOME, make_block

import plateflow
from plateflow.registry import block_class


def make(type_name, dt=0.1, **params):
    return make_block(type_name, "b", dt, **params)


def test_tracking_error_is_state_minus_reference():
    e_p, e_v = make("tracking_error").output(np.array([0.3, -0.2, 1.0, 2.0]), np.array([0.1, 0.1, 0.5, -1.0]))
    np.testing.assert_allclose(e_p, [0.2, -0.3])
    np.testing.assert_allclose(e_v, [0.5, 3.0])


def test_pid_update_first_then_output():
    pid = make("pid", dt=0.1, kp=2.0, ki=3.0, kd=0.5, i_max=1.0, u_max=10.0)
    # I = 0 + 0.4*0.1 = 0.04; u = 2*0.4 + 3*0.04 + 0.5*(-0.2) = 0.8 + 0.12 - 0.1
    assert pid.output(0.4, -0.2) == pytest.approx(0.82)
    assert pid.I == pytest.approx(0.04)
    # second tick: I = 0.04 + 0.04 = 0.08; u = 0.8 + 0.24 + 0
    assert pid.output(0.4, 0.0) == pytest.approx(1.04)


def test_pid_antiwindup_clamp_and_output_clip():
    pid = make("pid", dt=1.0, kp=1.0, ki=1.0, kd=0.0, i_max=0.25, u_max=0.3)
    for _ in range(5):
        u = pid.output(1.0, 0.0)
    assert pid.I == 0.25  # clamped, not 5
    assert u == 0.3  # 1 + 0.25 clipped
    pid.reset()
    assert pid.output(-0.1, 0.0) == pytest.approx(-0.2)  # -0.1 + (-0.1): the clamp left no windup
    assert make("pid", u_max=0.3, kp=100.0).output(-1.0, 0.0) == -0.3


def rotation_axis(theta):
    n = np.linalg.norm(theta)
    return theta / n, n


def test_wiring_signs_at_level_plate():
    w = make("wiring")
    # u_x > 0 is a rotation about -y_P; u_y > 0 about +x_P (docs/pipeline.md stage 3)
    np.testing.assert_allclose(w.output(0.1, 0.0, np.eye(3)), [0.0, -0.1, 0.0])
    np.testing.assert_allclose(w.output(0.0, 0.1, np.eye(3)), [0.1, 0.0, 0.0])


def test_wiring_positive_u_x_rolls_ball_toward_minus_x():
    theta = make("wiring").output(0.1, 0.0, np.eye(3))
    R = pin.exp3(theta)
    g_P = R.T @ np.array([0.0, 0.0, -9.81])  # gravity in the tilted plate frame
    assert g_P[0] < 0 and abs(g_P[1]) < 1e-12  # the ball accelerates toward -x_P
    theta = make("wiring").output(0.0, 0.1, np.eye(3))
    g_P = pin.exp3(theta).T @ np.array([0.0, 0.0, -9.81])
    assert g_P[1] < 0 and abs(g_P[0]) < 1e-12  # u_y > 0 rolls it toward -y_P


def test_wiring_uses_plate_axes_in_world():
    R = pin.exp3(np.array([0.0, 0.0, np.pi / 2]))  # plate turned 90 deg about z: x_P = y_W, y_P = -x_W
    np.testing.assert_allclose(make("wiring").output(0.2, 0.0, R), [0.2, 0.0, 0.0], atol=1e-15)  # -0.2 * y_P
    np.testing.assert_allclose(make("wiring").output(0.0, 0.2, R), [0.0, 0.2, 0.0], atol=1e-15)  # 0.2 * x_P


def test_rotation_residual_subtracts_current_rotation():
    R = pin.exp3(np.array([0.02, -0.01, 0.03]))
    d = make("rotation_residual").output(np.array([0.05, 0.0, 0.0]), R, np.eye(3))
    np.testing.assert_allclose(d, [0.03, 0.01, -0.03], atol=1e-14)
    R_ref = pin.exp3(np.array([0.0, 0.1, 0.0]))
    d = make("rotation_residual").output(np.zeros(3), R_ref, R_ref)
    np.testing.assert_allclose(d, 0.0, atol=1e-14)


def test_rotation_residual_against_a_turned_reference_takes_the_product_in_the_world_frame():
    """R_ref turned 0.5 rad about z and the plate turned further by w = (0.04, -0.02, 0) in {W}:
    R_WP = Exp(w) R_ref, so theta_cur = Log(R_WP R_ref^T) = w exactly; the other order,
    Log(R_ref^T R_WP) = R_ref^T w, would be (0.04 cos 0.5 - 0.02 sin 0.5, ...): a different vector."""
    R_ref = pin.exp3(np.array([0.0, 0.0, 0.5]))
    w = np.array([0.04, -0.02, 0.0])
    theta_tar = np.array([0.01, 0.03, 0.0])
    d = make("rotation_residual").output(theta_tar, pin.exp3(w) @ R_ref, R_ref)
    np.testing.assert_allclose(d, theta_tar - w, atol=1e-14)
    assert np.abs(R_ref.T @ w - w).max() > 0.01  # the two orders differ by more than the tolerance


def test_rotation_residual_exact_mode_is_the_rotation_still_to_make():
    R = pin.exp3(np.array([0.3, 0.2, -0.1]))
    theta_tar = np.array([-0.2, 0.4, 0.1])
    d = make("rotation_residual", mode="exact").output(theta_tar, R, np.eye(3))
    np.testing.assert_allclose(pin.exp3(d) @ R, pin.exp3(theta_tar), atol=1e-12)  # applied in {W}, it lands


def test_clip_scalar_and_per_joint():
    np.testing.assert_allclose(make("clip", n=3, limit=0.1).output(np.array([0.5, -0.05, -0.2])), [0.1, -0.05, -0.1])
    c = make("clip", n=3, limit=np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(c.output(np.array([1.0, -1.0, 0.25])), [0.1, -0.2, 0.25])


def test_lowpass_is_the_zoh_discretisation():
    dt, tau = 0.01, 0.05
    lp = make("lowpass", dt=dt, n=1, tau=tau)
    ys = [lp.output(np.ones(1))[0] for _ in range(20)]
    # step response of 1/(tau s + 1) sampled exactly: 1 - exp(-t/tau) at t = k dt, k = 1..20
    np.testing.assert_allclose(ys, 1 - np.exp(-dt * np.arange(1, 21) / tau), rtol=1e-13)


def test_integrator_adds_step_to_measured_joints():
    np.testing.assert_allclose(make("integrator").output(Q_HOME, np.full(6, 0.01)), Q_HOME + 0.01)


def test_delay_shifts_by_ticks():
    d = make("delay", ticks=3, initial=-1.0)
    out = []
    for k in range(6):
        out.append(d.output())
        d.update(float(k))
    assert out == [-1.0, -1.0, -1.0, 0.0, 1.0, 2.0]
    v = make("delay", shape=[2], ticks=1)
    assert list(v.output()) == [0.0, 0.0]
    v.update(np.array([1.0, 2.0]))
    assert list(v.output()) == [1.0, 2.0]


def test_sum_and_gain():
    assert make("sum", ka=1.0, kb=-1.0).output(0.5, 0.2) == pytest.approx(0.3)
    np.testing.assert_allclose(make("gain", shape=[2], k=3.0).output(np.array([1.0, -2.0])), [3.0, -6.0])


def test_state_snapshot_restores():
    pid = make("pid", ki=1.0)
    pid.output(0.3, 0.0)
    snap = pid.get_state()
    u1 = pid.output(0.1, 0.0)
    pid.set_state(snap)
    assert pid.output(0.1, 0.0) == u1


@pytest.mark.parametrize("value, message", [
    (-1.0, ">= 0"), ("fast", "a number"), (math.inf, "finite"), (True, "a number"),
])
def test_param_validation(value, message):
    p = block_class("pid").param("kp")
    with pytest.raises(ValueError, match=message):
        p.validate(value, {})


# --- library gaps: lti with D, a delay of 0 ticks, a PID that differences its position --------

LEAD = """\
name: lead
rate: 50
inputs: {u: {shape: [], unit: rad}}
outputs: {y: {shape: [], unit: rad}}
blocks:
  lead: {type: lti, A: [[-20.0]], B: [[1.0]], C: [[-180.0]], D: [[10.0]], u_unit: rad, y_unit: rad}
connections:
  - u -> lead.u
  - lead.y -> y
"""


def test_lti_with_d_is_a_lead_filter_in_one_block(write_graph):
    """C(s) = 10 (s + 2) / (s + 20) = 10 - 180 / (s + 20): A = -20, B = 1, C = -180, D = 10.
    Against python-control's own ZOH discretisation of the transfer function, sample by sample."""
    import control

    g = plateflow.load_graph(write_graph(LEAD))
    u = np.sin(np.arange(200) * 0.05) + (np.arange(200) > 50)
    y = [g.step({"u": float(v)})["y"] for v in u]
    sysd = control.sample_system(control.tf([10, 20], [1, 20]), 1 / 50, method="zoh")
    _, y_ref = control.forced_response(sysd, np.arange(200) / 50, u)
    np.testing.assert_allclose(y, y_ref, rtol=1e-10, atol=1e-12)
    assert g.step({"u": 1.0})["y"] != g.step({"u": 0.0})["y"]  # y reads this tick's u


def test_lti_with_d_feeds_through_so_it_cannot_break_a_loop(write_graph):
    text = LEAD.replace("  - lead.y -> y\n", "  - lead.y -> back.u\n  - back.y -> y\n").replace(
        "  - u -> lead.u\n", "  - u -> s.a\n  - back.y -> s.b\n  - s.y -> lead.u\n").replace(
        "blocks:\n", "blocks:\n  s: {type: sum, ka: 1.0, kb: -1.0}\n  back: {type: gain, k: 1.0}\n")
    with pytest.raises(plateflow.GraphError, match="algebraic loop"):
        plateflow.load_graph(write_graph(text))
    # the same loop with D = 0 is strictly proper and closes
    plateflow.load_graph(write_graph(text.replace("D: [[10.0]]", "D: [[0.0]]")))


def test_lti_static_gain_and_bad_d_shape():
    k = make("lti", dt=0.1, A=[], D=[[2.0, -1.0]], u_unit="m", y_unit="m")
    assert k.feedthrough == {"y": ("u",)} and k.update is None and k.state == (k.state[0],)
    assert k.output(np.array([3.0, 4.0])) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="D \\[1, 2\\]: expected p x m = \\[1, 1\\]"):
        make("lti", dt=0.1, D=[[1.0, 2.0]])


def test_delay_of_zero_ticks_is_a_wire():
    d = make("delay", dt=0.1, shape=[2], ticks=0)
    assert d.feedthrough == {"y": ("u",)} and d.update is None and d.state == ()
    u = np.array([1.0, -2.0])
    y = d.output(u)
    np.testing.assert_array_equal(y, u)
    u[0] = 5.0
    assert y[0] == 1.0  # a fresh array: the contract's "a value once returned is never mutated"


def test_pid_backward_difference_derivative():
    """e_p = 0.1, 0.3, 0.2 at dt = 0.1: differences 0 (first tick), 2, -1 m/s."""
    pid = make("pid", dt=0.1, kp=1.0, ki=0.0, kd=0.5, u_max=10.0, derivative="difference")
    assert [p.name for p in pid.inputs] == ["e_p"]
    out = [pid.output(e) for e in (0.1, 0.3, 0.2)]
    np.testing.assert_allclose(out, [0.1 + 0.0, 0.3 + 0.5 * 2.0, 0.2 + 0.5 * -1.0], rtol=1e-12)
    pid.reset()
    assert pid.output(0.3) == pytest.approx(0.3)  # reset forgets the previous sample


def test_pid_difference_mode_in_a_graph_has_no_velocity_input(write_graph):
    text = """\
name: position_only
rate: 10
inputs: {x: {shape: [], unit: m}}
outputs: {u: {shape: [], unit: rad}}
blocks:
  pid: {type: pid, kp: 2.0, kd: 0.1, u_max: 10, derivative: difference}
connections:
  - x -> pid.e_p
  - pid.u -> u
"""
    g = plateflow.load_graph(write_graph(text))
    assert [g.step({"x": x})["u"] for x in (0.0, 0.5)] == pytest.approx([0.0, 2.0 * 0.5 + 0.1 * 5.0])
    with pytest.raises(plateflow.GraphError, match="pid.e_v: unknown port"):
        plateflow.load_graph(write_graph(text.replace("  - pid.u -> u\n", "  - pid.u -> u\n  - x -> pid.e_v\n")))


def test_every_block_type_holds_its_declared_state_in_the_declared_shape():
    """The contract the linearisation and snapshots rely on, for every built-in type with its
    default parameters: each declared state attribute has the shape its declaration says."""
    from plateflow.blocks import BUILTIN

    for type_name in BUILTIN:
        b = make(type_name, dt=0.002)
        for spec in b.state:
            value = getattr(b, spec.name)
            assert np.shape(value) == b.shape_of(spec), (type_name, spec.name)


def test_wrist_ik_refuses_a_negative_cut_off():
    with pytest.raises(ValueError, match="expected >= 0.0"):
        block_class("wrist_ik").param("rcond").validate(-0.1, {})


def test_clip_default_limit():
    c = make("clip", n=2)
    np.testing.assert_array_equal(c.output(np.array([0.2, -0.2])), [0.05, -0.05])


def test_pid_says_which_limit_is_active_and_on_which_side():
    pid = make("pid", dt=1.0, kp=1.0, ki=1.0, kd=0.5, i_max=0.25, u_max=0.3)
    assert pid.saturation(0.1, 0.0) is None
    assert pid.saturation(1.0, 0.2) == "output clipped at +u_max = 0.3 rad (unclipped 1.1)"
    assert pid.saturation(-1.0, -0.2) == "output clipped at -u_max = 0.3 rad (unclipped -1.1)"
    for _ in range(5):
        pid.output(-1.0, 0.0)  # the integral winds down to its clamp
    assert pid.saturation(0.0, 0.0) == "integral clamped at -i_max = 0.25 m s"


def test_defaults_and_ranges_of_the_stage_blocks():
    assert make("clip").output(np.full(6, 1.0)).shape == (6,)  # six joints by default
    assert make("clip", n=0, limit=0.2).output(0.5) == 0.2  # n = 0: a scalar
    for block, name, bad in (("pid", "kd", -0.1), ("pid", "kp", -0.1), ("wrist_ik", "locked", [-1])):
        with pytest.raises(ValueError):
            block_class(block).param(name).validate(bad, {})
    block_class("wrist_ik").param("locked").validate([5], {})  # wrist_3 may be locked
    lp = make("lowpass", dt=0.1, n=0, tau=0.1)  # a scalar low-pass starts at 0
    assert lp.output(1.0) == pytest.approx(1 - math.exp(-1.0))
