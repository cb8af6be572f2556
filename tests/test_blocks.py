"""Each docs/pipeline.md stage against values worked out by hand."""

import math

import numpy as np
import pinocchio as pin
import pytest
from conftest import Q_HOME

from plateflow.registry import block_class


def make(type_name, dt=0.1, **params):
    return block_class(type_name)("b", dt, **params)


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
    d = make("rotation_residual").output(np.array([0.05, 0.0, 0.0]), R)
    np.testing.assert_allclose(d, [0.03, 0.01, -0.03], atol=1e-14)
    R_ref = pin.exp3(np.array([0.0, 0.1, 0.0]))
    d = make("rotation_residual", R_ref=R_ref).output(np.zeros(3), R_ref)
    np.testing.assert_allclose(d, 0.0, atol=1e-14)


def test_rotation_residual_exact_mode_is_the_rotation_still_to_make():
    R = pin.exp3(np.array([0.3, 0.2, -0.1]))
    theta_tar = np.array([-0.2, 0.4, 0.1])
    d = make("rotation_residual", mode="exact").output(theta_tar, R)
    np.testing.assert_allclose(pin.exp3(d) @ R, pin.exp3(theta_tar), atol=1e-12)  # applied in {W}, it lands


def test_rotation_residual_rejects_a_non_rotation():
    with pytest.raises(ValueError, match="rotation"):
        make("rotation_residual", R_ref=np.diag([1.0, 1.0, -1.0]))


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
