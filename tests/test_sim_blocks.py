"""Firmware, plate motion, camera and estimator blocks against hand-derived behaviour."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import make_block

from plateflow.blocks.control.kinematics import Q_HOME


def make(type_name, dt, **params):
    return make_block(type_name, "b", dt, **params)


def test_firmware_respects_limits_and_reaches_a_held_target():
    fw = make("arm_firmware", 0.002, v_max=np.pi, a_max=8.0, lookahead=0.1)
    target = np.array(Q_HOME) + np.array([0.5, -0.3, 0.2, 1.0, -0.8, 2.0])
    qd_max = qdd_max = 0.0
    for _ in range(3000):  # 6 s
        fw.update(target)
        q, qd, qdd = fw.output()
        qd_max, qdd_max = max(qd_max, np.abs(qd).max()), max(qdd_max, np.abs(qdd).max())
    assert qd_max <= np.pi + 1e-12 and qdd_max <= 8.0 + 1e-9
    assert qd_max > 0.9 * np.pi  # the big move was speed-limited, not slow for another reason
    np.testing.assert_allclose(q, target, atol=1e-6)


def test_firmware_interpolates_over_the_lookahead():
    fw = make("arm_firmware", 1e-5, lookahead=0.1, bandwidth=2000.0, a_max=1e6, v_max=100.0)
    target = np.array(Q_HOME) + 0.01
    for _ in range(5000):
        fw.update(target)
    # half way at 50 ms of 100; the servo's speed feed-forward leaves no lag on the 0.1 rad/s ramp
    np.testing.assert_allclose(fw.output()[0], np.array(Q_HOME) + 0.005, atol=1e-5)
    np.testing.assert_allclose(fw.output()[1], 0.1, rtol=1e-3)
    for _ in range(6000):
        fw.update(target)
    np.testing.assert_allclose(fw.output()[0], target, atol=1e-6)


def test_firmware_lookahead_zero_follows_the_streaming_period():
    fw = make("arm_firmware", 1e-4, lookahead=0.0, bandwidth=2000.0, a_max=1e6, v_max=100.0)
    targets = [np.array(Q_HOME) + 0.001 * k for k in range(1, 6)]
    for target in targets[:4]:  # a new target every 10 ms
        for _ in range(100):
            fw.update(target)
    for _ in range(50):  # half way through the next 10 ms segment
        fw.update(targets[4])
    assert fw.la == pytest.approx(0.01)
    np.testing.assert_allclose(fw.output()[0], targets[3] + 0.0005, atol=2e-5)
    np.testing.assert_allclose(fw.output()[1], 0.001 / 0.01, rtol=1e-2)  # speed feed-forward: no lag
    for _ in range(50):
        fw.update(targets[4])
    np.testing.assert_allclose(fw.output()[0], targets[4], atol=2e-5)


def test_firmware_with_time_from_start_input_moves_a_late_target_at_its_senders_speed():
    """Targets 0.001 rad apart sent every 10 ms with time_from_start 10 ms, the fourth arriving
    9 ms late (at 29 ms, 1 ms before the fifth). On the message's time_from_start the fourth
    segment runs from 0.0029 rad (the third's 90 %) over 10 ms, so the set-point is at 0.00301
    rad when the fifth comes, whose segment then moves at (0.005 - 0.00301) / 0.01 = 0.199 rad/s
    and ends at 40 ms. On the arrival period (none in the message: the fallback) the fourth
    lasts 9 ms (0.0029 + 0.0011 / 9 at 30 ms) and the fifth is asked in 1 ms, at 1.98 rad/s.
    The servo (bandwidth 2000 rad/s, speed fed forward) follows the set-point closely."""
    def play(tfs):
        fw = make("arm_firmware", 1e-4, lookahead=0.0, bandwidth=2000.0, a_max=1e6, v_max=100.0,
                  time_from_start="input")
        targets = [np.array(Q_HOME) + 0.001 * k for k in range(1, 6)]
        arrive = [0, 100, 200, 290, 300]  # ticks of 0.1 ms
        reached = None
        for k in range(600):
            i = max(n for n, a in enumerate(arrive) if a <= k)
            fw.update(targets[i], tfs)
            q, qd, _ = fw.output()
            if k == 349:
                mid = qd[0]
            if reached is None and q[0] - Q_HOME[0] >= 0.005 - 2e-5:
                reached = (k + 1) * 1e-4
        return fw, mid, reached

    fw, speed, reached = play(0.01)
    assert fw.la == pytest.approx(0.01) and fw.start[0] - Q_HOME[0] == pytest.approx(0.00301)
    assert speed == pytest.approx(0.199, rel=1e-3) and reached == pytest.approx(0.040, abs=5e-4)
    fw, speed, reached = play(float("nan"))
    assert fw.la == pytest.approx(0.001) and fw.start[0] - Q_HOME[0] == pytest.approx(0.0029 + 0.0011 / 9)
    assert reached < 0.0315  # at 1.98 rad/s: there within 1.5 ms of the fifth's arrival, not 10


def test_plate_motion_rates_match_finite_differences():
    pm = make("plate_motion", 0.002)
    q0, v, a = np.array(Q_HOME) + 0.1, np.array([0.1, -0.2, 0.3, 0.5, -0.4, 0.6]), np.array([1.0, 0.5, -0.3, 2.0, 1.0, -1.5])
    q = lambda t: q0 + v * t + 0.5 * a * t * t
    h = 1e-5
    R0, w0, al0, _ = pm.output(q(0), v, a)
    Rp = pm.output(q(h), v + a * h, a)[0]
    Rm = pm.output(q(-h), v - a * h, a)[0]
    np.testing.assert_allclose(w0, pin.log3(Rp @ Rm.T) / (2 * h), atol=1e-7)
    wp = pm.output(q(h), v + a * h, a)[1]
    wm = pm.output(q(-h), v - a * h, a)[1]
    np.testing.assert_allclose(al0, (wp - wm) / (2 * h), atol=1e-6)
    assert pm.output(q(0), v, a)[3].any()  # the default, centre: carried, moves the centre
    fixed = make("plate_motion", 0.002, centre="fixed")
    assert not fixed.output(q(0), v, a)[3].any()  # centre: fixed, SPEC's idealisation


def test_a_carried_plate_centre_accelerates_as_its_position_s_second_difference():
    """centre: carried: a_O is d^2/dt^2 of the plate centre's position by forward kinematics
    (pinocchio's frame placement), along a joint trajectory with speed and acceleration."""
    pm = make("plate_motion", 0.002, centre="carried", plate_offset=[0.0, 0.0, 0.08])
    q0, v, a = np.array(Q_HOME) + 0.1, np.array([0.1, -0.2, 0.3, 0.5, -0.4, 0.6]), np.array([1.0, 0.5, -0.3, 2.0, 1.0, -1.5])
    q = lambda t: q0 + v * t + 0.5 * a * t * t

    def centre(t):
        pm.output(q(t), v + a * t, a)
        return pm._pose.translation.copy()

    h = 1e-4
    a_O = pm.output(q(0), v, a)[3]
    second = (centre(h) - 2 * centre(0) + centre(-h)) / h**2
    np.testing.assert_allclose(a_O, second, atol=1e-5)
    assert np.linalg.norm(a_O) > 0.1  # the wrist's lever: tenths of m/s^2 here


def test_camera_latency_noise_free_and_dropouts():
    cam = make("camera", 1 / 30, latency=2 / 30, noise=0.0)
    seen = []
    for k in range(5):
        seen.append(cam.output())
        cam.update(np.array([0.01 * k, 0.0, 0.0, 0.0]))
    # captured at tick k, seen at tick k + 2
    assert [s[1] for s in seen] == [0, 0, 1, 2, 3]
    assert [round(s[0][0], 12) for s in seen] == [0.0, 0.0, 0.0, 0.01, 0.02]
    cam = make("camera", 1 / 30, latency=1 / 30, noise=0.0, dropout=1.0)
    for _ in range(5):
        cam.update(np.ones(4))
    assert cam.output()[1] == 0


def test_estimator_converges_on_constant_velocity_and_coasts():
    dt, lat = 1 / 30, 1 / 30
    cam = make("camera", dt, latency=lat, noise=0.001, seed=3)
    est = make("ball_estimator", dt, latency=lat, noise=0.001, q_acc=1e-4, lost_after=0.3)
    v = np.array([0.05, -0.03])
    for k in range(150):  # 5 s
        t = k * dt
        meas, seq = cam.output()
        X, lost = est.output(meas, seq, np.eye(3))  # level plate: no modelled acceleration
        cam.update(np.array([0.02 + v[0] * t, v[1] * t, v[0], v[1]]))
    t = 149 * dt
    np.testing.assert_allclose(X[:2], [0.02 + v[0] * t, v[1] * t], atol=1.5e-3)  # latency predicted away
    np.testing.assert_allclose(X[2:], v, atol=5e-3)
    assert lost == 0.0
    # frames stop: the estimate coasts on the velocity, then flags the ball as lost
    for k in range(150, 165):
        X, lost = est.output(meas, seq, np.eye(3))
    t = 164 * dt
    np.testing.assert_allclose(X[:2], [0.02 + v[0] * t, v[1] * t], atol=3e-3)
    assert lost == 1.0


def test_estimator_driven_by_the_tilt_tracks_an_accelerating_ball_without_lag():
    """Plate tilted by 0.05 rad about y: the ball accelerates at (5/7) g sin(0.05) along x_P
    (x = 0.5 a t^2). The tilt-driven filter follows; the constant-velocity one (g = 0) lags."""
    dt, lat, tilt = 1 / 30, 1 / 30, 0.05
    R = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])  # R_y(tilt)
    a = (R.T @ [0, 0, -9.81])[0] / 1.4
    assert a == pytest.approx((5 / 7) * 9.81 * np.sin(tilt))  # +y rotation lowers the +x edge (docs/pipeline.md)
    errors = {}
    for g in (9.81, 0.0):
        cam = make("camera", dt, latency=lat, noise=0.0)
        est = make("ball_estimator", dt, latency=lat, noise=0.001, q_acc=2e-4, g=g)
        for k in range(45):  # 1.5 s
            t = k * dt
            X, _ = est.output(*cam.output(), R)
            cam.update(np.array([0.5 * a * t * t, 0.0, a * t, 0.0]))
        errors[g] = (abs(X[0] - 0.5 * a * t * t), abs(X[2] - a * t))
    assert errors[9.81][0] < 1e-4 and errors[9.81][1] < 1e-3  # m, m/s
    assert errors[0.0][0] > 20 * errors[9.81][0] and errors[0.0][1] > 0.02


def _tilting(rate, t):
    """The plate turning about world y at `rate` rad/s from level: R = R_y(rate t), and what a
    plate-mounted Jacobian and joint speeds report for it (omega = J_r qdot = (0, rate, 0))."""
    th = rate * t
    R = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    return R, np.hstack([np.eye(3), np.zeros((3, 3))]), np.array([0.0, rate, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("compiled", [False, True])
def test_estimator_with_the_tilt_rate_follows_a_plate_tilting_between_ticks(compiled):
    """Tilting at w = 0.6 rad/s, the ball's acceleration a = (5/7) g sin(w t) grows between the
    30 Hz ticks: x = k g (t / w - sin(w t) / w^2), xdot = k g (1 - cos(w t)) / w in closed form.
    Noise-free frames 33 ms late: with the tilt rate (a first-order hold on the measured rate)
    the estimate stays within 2 um and 0.06 mm/s of it (measured 1 um, 0.03 mm/s); holding the
    tilt, 0.22 mm and 5.9 mm/s off."""
    dt, lat, w, kg = 1 / 30, 1 / 30, 0.6, 9.81 / 1.4
    errors = {}
    for rate in (True, False):
        cam = make("camera", dt, latency=lat, noise=0.0)
        est = make("ball_estimator", dt, latency=lat, noise=1e-5, q_acc=1e-6, tilt_rate=rate)
        est.compiled = compiled
        est.configure()
        worst = np.zeros(2)
        for k in range(40):  # 1.33 s, to a 0.8 rad tilt
            t = k * dt
            R, J, qdot = _tilting(w, t)
            X, _ = est.output(*cam.output(), R, *((J, qdot) if rate else ()))
            x, xd = kg * (t / w - np.sin(w * t) / w**2), kg * (1 - np.cos(w * t)) / w
            if k >= 10:
                worst = np.maximum(worst, [abs(X[0] - x), abs(X[2] - xd)])
            cam.update(np.array([x, 0.0, xd, 0.0]))
        errors[rate] = worst
    assert errors[True][0] < 2e-6 and errors[True][1] < 6e-5
    assert errors[False][0] > 100 * errors[True][0] and errors[False][1] > 100 * errors[True][1]


def test_estimator_takes_a_joint_speed_that_is_not_finite_as_a_hold():
    dt, lat = 1 / 30, 1 / 30
    rate, hold = (make("ball_estimator", dt, latency=lat, tilt_rate=t) for t in (True, False))
    R, J, qdot = _tilting(0.6, 0.4)
    for k in range(5):
        Xr, _ = rate.output(np.array([0.01 * k, 0.0]), float(k), R, J, np.full(6, np.nan))
        Xh, _ = hold.output(np.array([0.01 * k, 0.0]), float(k), R)
        np.testing.assert_array_equal(Xr, Xh)
    assert np.isfinite(Xr).all() and Xr[0] > 0


def test_reference_velocity_and_acceleration_are_the_derivatives_of_position():
    """Central differences of the position give the velocity, and of the velocity the
    acceleration, for every kind (the square's corners excepted: they turn at once)."""
    for kind, extra in (("circle", {}), ("figure8", {}), ("square", {}), ("step", {"transition": "smooth"}),
                        ("hold", {})):
        ref = make("reference", 0.001, kind=kind, amplitude=0.08, period=10.0, t_start=0.5, **extra)
        out = [ref.output() for _ in range(20000)]
        r, a = np.array([o[0] for o in out]), np.array([o[1] for o in out])
        fd_v = np.gradient(r[:, :2], 0.001, axis=0)
        fd_a = np.gradient(r[:, 2:], 0.001, axis=0)
        smooth = np.all(np.abs(np.diff(r[:, 2:], axis=0)) < 1e-3, axis=1)  # away from square corners
        ok = np.r_[smooth, False] & np.r_[False, smooth]
        ok[:502] = ok[-2:] = False  # the start at t_start and the ends of the window
        if kind == "step":  # the quintic's jerk jumps where it ends: a difference across it is off by jerk h
            end = round((0.5 + ref.T_step) / 0.001)
            ok[end - 3:end + 3] = False
        np.testing.assert_allclose(fd_v[ok], r[ok, 2:], atol=2e-5)
        np.testing.assert_allclose(fd_a[ok], a[ok], atol=5e-4)
        if kind == "circle":  # the centripetal acceleration A w^2 toward the centre
            w = 2 * np.pi / 10.0
            np.testing.assert_allclose(np.linalg.norm(a[600:], axis=1), 0.08 * w * w, rtol=1e-12)
            np.testing.assert_allclose(np.einsum("ij,ij->i", a[600:], r[600:, :2]), -0.08 * w * w * 0.08, rtol=1e-9)


@pytest.mark.parametrize("centre", [[0.0, 0.0], [0.03, -0.02], [-0.0, -0.0]])
def test_a_hold_reference_is_the_path_at_the_centre_every_tick(centre):
    """kind hold gives, each tick, what the general output gives (the centre plus the path's
    zeros, -0.0 + 0.0 = +0.0 included), as one pair of arrays it never changes, its clock running
    on as the general path's does."""
    ref = make("reference", 0.01, kind="hold", centre=centre, a_lead=0.1)
    general = make("reference", 0.01, kind="hold", centre=centre, a_lead=0.1)
    general.output = type(general).output.__get__(general)  # the general path, as for every other kind
    outs = [ref.output() for _ in range(5)]
    for r, a in outs:
        r0, a0 = general.output()
        np.testing.assert_array_equal(r, r0)
        np.testing.assert_array_equal(np.signbit(r), np.signbit(r0))
        np.testing.assert_array_equal(a, a0)
    assert all(o[0] is outs[0][0] and o[1] is outs[0][1] for o in outs)
    np.testing.assert_array_equal(outs[0][0], [centre[0] + 0.0, centre[1] + 0.0, 0.0, 0.0])
    assert ref.t == general.t == pytest.approx(0.05)


def test_smooth_step_peak_acceleration_and_duration_are_as_the_formula_says():
    """A quintic of amplitude A over T: peak acceleration 10 A / (sqrt(3) T^2) at t = T (3 - sqrt 3) / 6,
    so accel_max 0.8 m/s^2 on 0.10 m gives T = sqrt(10 * 0.1 / (sqrt(3) * 0.8)) = 0.8495 s."""
    ref = make("reference", 0.0005, kind="step", amplitude=0.10, transition="smooth", accel_max=0.8)
    T = np.sqrt(10 * 0.1 / (np.sqrt(3) * 0.8))
    assert ref.T_step == pytest.approx(T, rel=1e-12) and T == pytest.approx(0.8495, abs=1e-4)
    out = [ref.output() for _ in range(4000)]
    x, v, a = (np.array([o[0][0] for o in out]), np.array([o[0][2] for o in out]), np.array([o[1][0] for o in out]))
    t = np.arange(4000) * 0.0005
    assert np.abs(a).max() == pytest.approx(0.8, rel=1e-5)
    assert t[np.argmax(a)] == pytest.approx(T * (3 - np.sqrt(3)) / 6, abs=0.0005)
    assert x[t >= T].min() == pytest.approx(0.10) and np.all(v[t >= T] == 0) and np.all(a[t >= T] == 0)
    assert v.max() == pytest.approx(1.875 * 0.10 / T, rel=1e-4)  # the quintic's peak speed 15 A / (8 T)
    raw = make("reference", 0.0005, kind="step", amplitude=0.10)
    assert raw.output()[0][0] == 0.10  # the raw step is still there


def test_estimator_latency_compensation_uses_each_ticks_own_acceleration():
    """A tilt that flips between +-0.05 rad every 9 ticks, a camera 3 frames late and noise-free:
    the ball's true motion is piecewise quadratic (the acceleration of each tick held over it), so
    the estimate predicted over the latency must use the accelerations of the right ticks to stay
    on it; the newest one in place of the oldest would put it millimetres off at each flip."""
    dt, lat = 1 / 30, 0.1
    cam = make("camera", dt, latency=lat, noise=0.0)
    est = make("ball_estimator", dt, latency=lat, noise=1e-4, q_acc=1e-6)
    x, v, worst = 0.0, 0.0, 0.0
    for k in range(120):
        tilt = 0.05 if (k // 9) % 2 == 0 else -0.05
        R = np.array([[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]])
        a = (R.T @ [0, 0, -9.81])[0] / 1.4
        X, _ = est.output(*cam.output(), R)
        if k > 60:
            worst = max(worst, abs(X[0] - x))
        cam.update(np.array([x, 0.0, v, 0.0]))
        x, v = x + v * dt + 0.5 * a * dt * dt, v + a * dt
    assert worst < 2e-4


def test_servo_holds_a_joint_at_rest_on_its_set_point_and_tracks_a_moving_one():
    """Per joint: at rest on its set-point nothing moves (q, 0, 0); at rest at the goal of a
    segment that starts elsewhere it tracks the interpolated set-point: the acceleration
    w^2 (s0 + f (s1 - s0) - q) + 2 w ((s1 - s0) ramp - qdot), by hand, f and ramp of the segment."""
    w, dt = 60.0, 0.002
    fw = make("arm_firmware", dt, bandwidth=w, lookahead=0.02, a_max=1e6, v_max=1e6)
    target = np.array([0.3, 0.3, 0.0, 0.0, 0.0, 0.0])
    fw.q, fw.qd = target.copy(), np.zeros(6)
    fw.start, fw.goal = np.array([0.3, 0.2, 0.0, 0.0, 0.0, 0.0]), target.copy()
    fw.t_seg, fw._seen = 0.008, target  # 8 ms into the segment; this target already seen
    fw.update(target)
    f, ramp = 0.010 / 0.02, 1 / 0.02  # 10 ms after this update
    q, qd, qdd = fw.output()
    assert (q[0], qd[0], qdd[0]) == (0.3, 0.0, 0.0) and np.all(qd[2:] == 0.0)
    acc = w * w * (0.2 + f * 0.1 - 0.3) + 2 * w * (0.1 * ramp - 0.0)
    assert qdd[1] == pytest.approx(acc) and qd[1] == pytest.approx(acc * dt) and q[1] == pytest.approx(0.3 + acc * dt * dt)


@pytest.mark.parametrize("compiled", [False, True])
def test_the_tilt_rate_row_is_the_derivative_of_the_model_acceleration_about_any_axis(compiled):
    """A plate turning about (0.3, -0.5, 0.2) rad/s (x, y and z at once) from a tilted pose: the
    acceleration rates the estimator appends (acc[-1, 2:]) equal the central finite difference
    of a(t) = -g / (1 + c) R(t)[2, :2] along R(t) = expm([w]x t) R0 (a second computation)."""
    from scipy.linalg import expm

    w = np.array([0.3, -0.5, 0.2])
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    R0 = expm(np.array([[0, -0.1, 0.2], [0.1, 0, -0.15], [-0.2, 0.15, 0]]))
    J, qdot = np.hstack([np.eye(3), np.zeros((3, 3))]), np.concatenate([w, np.zeros(3)])
    k = 9.81 / 1.4
    est = make("ball_estimator", 1 / 30, tilt_rate=True)
    est.compiled = compiled
    est.configure()
    for t in (0.0, 0.4, 1.1):
        R = expm(W * t) @ R0
        est.output(np.zeros(2), 0.0, R, J, qdot)
        h = 1e-6
        fd = (-k * (expm(W * (t + h)) @ R0)[2, :2] + k * (expm(W * (t - h)) @ R0)[2, :2]) / (2 * h)
        np.testing.assert_allclose(est.acc[-1, :2], -k * R[2, :2], atol=1e-12)
        np.testing.assert_allclose(est.acc[-1, 2:], fd, atol=1e-7)


def _whole_history_estimate(rows, frames, dt, latency, q, R):
    """The estimator's arithmetic as it was before it carried its predictions a tick at a time:
    at each tick the filter propagated from the last frame's time over every row since it (on
    the whole history here, where the block keeps latency + 2 ticks of rows, zeros before the
    first tick). rows[k]: tick k's acceleration row; frames: {k: (m0, m1)}. X per tick."""
    from plateflow.blocks.rig.ball_estimator import propagate

    pad = int(np.ceil(latency / dt)) + 2
    x, P, t_meas, out = [[0.0, 0.0], [0.0, 0.0]], [[[1.0, 0.0], [0.0, 1.0]] for _ in range(2)], -np.inf, []
    for k in range(len(rows)):
        t, acc = k * dt, [[0.0] * len(rows[0])] * pad + [list(r) for r in rows[:k + 1]]
        if k in frames:
            t_frame = t - latency
            if np.isfinite(t_meas):
                h = t_frame - t_meas
                p0, v0, p1, v1 = propagate(x[0][0], x[0][1], x[1][0], x[1][1], t_meas, t_frame, acc, t, dt)
                for i, (p, v, m) in enumerate(((p0, v0, frames[k][0]), (p1, v1, frames[k][1]))):
                    a, b, d = P[i][0][0], P[i][0][1], P[i][1][1]
                    a, b, d = a + 2 * h * b + h * h * d + q * h**3 / 3, b + h * d + q * h * h / 2, d + q * h
                    k0, k1 = a / (a + R), b / (a + R)
                    x[i] = [p + k0 * (m - p), v + k1 * (m - p)]
                    P[i] = [[a - k0 * a, b - k0 * b], [b - k0 * b, d - k1 * b]]
            else:
                x, P = [[frames[k][0], 0.0], [frames[k][1], 0.0]], [[[R, 0.0], [0.0, 1.0]] for _ in range(2)]
            t_meas = t_frame
        if not np.isfinite(t_meas):
            out.append(np.zeros(4))
            continue
        p0, v0, p1, v1 = propagate(x[0][0], x[0][1], x[1][0], x[1][1], t_meas, t, acc, t, dt)
        out.append(np.array([p0, p1, v0, v1]))
    return out


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("tilt_rate", [False, True])
@pytest.mark.parametrize("rate, every", [(30.0, 1), (100.0, 3), (500.0, 17)])
def test_the_estimate_carried_a_tick_at_a_time_is_the_whole_propagation_since_the_frame(rate, every, tilt_rate, compiled):
    """Frames every `every` ticks (30 Hz from a 500 Hz loop), with dropouts and a 0.3 s gap, 33 ms
    late, on a plate tilting along a random smooth path: the block's estimate, carried a tick at
    a time, equals within 1e-12 the filter propagated at each tick over every row since the
    frame (the arithmetic before, on the whole history: at 500 Hz the 19 rows the block keeps
    did not reach back to the frame before, and their oldest stood in for the rest)."""
    from plateflow.blocks.rig.ball_estimator import plate_acceleration

    dt, lat, q, noise = 1 / rate, 0.033, 2e-4, 0.001
    est = make("ball_estimator", dt, latency=lat, noise=noise, q_acc=q, tilt_rate=tilt_rate)
    est.compiled = compiled
    est.configure()
    rng = np.random.default_rng(int(rate) + tilt_rate)
    n, seq, meas, frames, rows, got = int(3 * rate), 0.0, np.zeros(2), {}, [], []
    for k in range(n):
        t = k * dt
        R, J, qdot = _tilting(0.6 + 0.3 * np.sin(t), 0.2 * np.sin(1.3 * t) + 0.1)
        if k % every == 0 and k > 2 and rng.random() > 0.2 and not 1.0 <= t < 1.3:
            seq += 1.0
            meas = np.array([0.05 * np.sin(t), 0.04 * np.cos(1.7 * t)]) + rng.normal(0, noise, 2)
            frames[k] = tuple(meas)
        row = [0.0] * (4 if tilt_rate else 2)
        plate_acceleration(R.tolist(), J.tolist(), qdot.tolist(), est._k, tilt_rate, row)
        rows.append(row)
        got.append(est.output(meas, seq, R, *((J, qdot) if tilt_rate else ()))[0])
    want = _whole_history_estimate(rows, frames, dt, lat, q, noise**2)
    np.testing.assert_allclose(np.array(got), np.array(want), rtol=0, atol=1e-12)
    assert len(frames) > 0.6 * n / every and np.abs(np.array(want)).max() > 0.01
