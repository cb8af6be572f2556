"""The ball-on-plate plant against closed forms, docs/pipeline.md's 1-D model and the classical two-tilt model."""

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from plateflow.registry import block_class

G = 9.81


def plant(dt=1e-3, **params):
    params.setdefault("size", 10.0)  # physics tests: no edge
    b = block_class("ball_on_plate")("ball", dt, **params)
    b.configure()
    return b


def run(p, seconds, motion):
    """Drive the plant with motion(t) -> (R_WP, omega_W, alpha_W[, a_O]) (a plate centre at rest
    when a_O is not given); return the X history."""
    n = round(seconds / p.dt)
    out = np.empty((n + 1, 4))
    out[0] = p.output()[0]
    for k in range(n):
        m = motion(k * p.dt)
        p.update(*m, *(() if len(m) == 4 else (np.zeros(3),)))
        out[k + 1] = p.output()[0]
    return out


def fixed_tilt(theta):
    R = pin.exp3(np.asarray(theta, float))
    return lambda t: (R, np.zeros(3), np.zeros(3))


@pytest.mark.parametrize("inertia, factor", [("solid", 5 / 7), ("shell", 3 / 5)])
def test_fixed_tilt_acceleration(inertia, factor):
    tilt = 0.05
    # u_x = tilt: a rotation about -y_P (docs/pipeline.md stage 3); the ball accelerates toward -x
    p = plant(inertia=inertia, damping=0.0)
    X = run(p, 1.0, fixed_tilt([0.0, -tilt, 0.0]))
    acc = -factor * G * np.sin(tilt)
    np.testing.assert_allclose(X[-1], [0.5 * acc, 0.0, acc, 0.0], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("inertia, factor", [("solid", 5 / 7), ("shell", 3 / 5)])
def test_a_level_plate_moved_sideways_leaves_the_ball_behind(inertia, factor):
    """The plate centre accelerating at a constant a along world x (no turn): in the plate's
    frame the ball accelerates at -a / (1 + c), x(t) = -a t^2 / (2 (1 + c))."""
    a = 0.8
    p = plant(inertia=inertia, damping=0.0)
    X = run(p, 1.0, lambda t: (np.eye(3), np.zeros(3), np.zeros(3), np.array([a, 0.0, 0.0])))
    np.testing.assert_allclose(X[-1], [-0.5 * factor * a, 0.0, -factor * a, 0.0], rtol=1e-10, atol=1e-12)


def test_lifting_the_plate_straight_up_is_more_gravity():
    """A vertical acceleration a_z adds to gravity: a plate tilted by 0.05 rad and lifted at
    g / 2 accelerates the ball 1.5 times as fast as the same plate at rest."""
    tilt = 0.05
    R = pin.exp3(np.array([0.0, -tilt, 0.0]))
    still = run(plant(), 1.0, lambda t: (R, np.zeros(3), np.zeros(3)))
    lifted = run(plant(), 1.0, lambda t: (R, np.zeros(3), np.zeros(3), np.array([0.0, 0.0, G / 2])))
    np.testing.assert_allclose(lifted[-1], 1.5 * still[-1], rtol=1e-10)


def test_level_plate_at_rest_does_not_drift():
    p = plant()
    X = run(p, 10.0, fixed_tilt([0.0, 0.0, 0.0]))
    assert np.abs(X).max() == 0.0


def test_one_axis_rotation_matches_spec_model_with_radius():
    """docs/pipeline.md, one dimension: (1 + k) xddot = (1 + k) rho a'' + x a'^2 - g sin a, with a the
    tilt that lowers the -x edge, here a = -theta for R_WP = Ry(theta)."""
    rho, k, A, w = 0.02, 0.4, 0.08, 6.0
    theta = lambda t: A * np.sin(w * t)
    dtheta = lambda t: A * w * np.cos(w * t)
    ddtheta = lambda t: -A * w * w * np.sin(w * t)

    def motion(t):
        return pin.exp3(np.array([0.0, theta(t), 0.0])), np.array([0.0, dtheta(t), 0.0]), np.array([0.0, ddtheta(t), 0.0])

    def spec(t, s):
        a, da, dda = -theta(t), -dtheta(t), -ddtheta(t)
        return [s[1], ((1 + k) * rho * dda + s[0] * da**2 - G * np.sin(a)) / (1 + k)]

    # the ZOH plant sees motion(t_k) over [t_k, t_k + dt]; compare at 0.1 ms steps
    p = plant(dt=1e-4, radius=rho, damping=0.0, x0=[0.02, 0.0, 0.0, 0.0])
    X = run(p, 2.0, motion)
    ref = solve_ivp(spec, (0, 2.0), [0.02, 0.0], t_eval=np.linspace(0, 2.0, X.shape[0]), rtol=1e-11, atol=1e-13)
    err = np.abs(X[:, 0] - ref.y[0]).max()
    assert err < 2e-4 * np.abs(ref.y[0]).max()
    assert np.abs(X[:, 1]).max() == 0.0
    # and the radius term matters: without it the answer is centimetres off
    p0 = plant(dt=1e-4, radius=1e-9, damping=0.0, x0=[0.02, 0.0, 0.0, 0.0])
    assert np.abs(run(p0, 2.0, motion)[:, 0] - X[:, 0]).max() > 0.005


def test_two_tilt_rotation_matches_classical_model_at_small_radius():
    """Awtar et al. (2002): (1+k) xdd = x a'^2 + y a' b' - g sin a, (1+k) ydd = y b'^2 + x a' b' - g sin b,
    with a about y (lowering +x: here R = Ry(-a)) and b about x (R = Rx(b) lowers +y)."""
    k, A, B, wa, wb = 0.4, 0.06, 0.05, 3.0, 4.0
    a = lambda t: A * np.sin(wa * t)
    b = lambda t: B * np.sin(wb * t + 0.5)
    da = lambda t: A * wa * np.cos(wa * t)
    db = lambda t: B * wb * np.cos(wb * t + 0.5)
    dda = lambda t: -A * wa**2 * np.sin(wa * t)
    ddb = lambda t: -B * wb**2 * np.sin(wb * t + 0.5)

    def motion(t):
        # R = Ry(-a) Rx(b): world angular velocity of the composition, and its derivative
        Ry = pin.exp3(np.array([0.0, -a(t), 0.0]))
        R = Ry @ pin.exp3(np.array([b(t), 0.0, 0.0]))
        ey, ex = np.array([0.0, 1.0, 0.0]), Ry @ np.array([1.0, 0.0, 0.0])
        w = -da(t) * ey + db(t) * ex
        dex = np.cross(-da(t) * ey, ex)
        al = -dda(t) * ey + ddb(t) * ex + db(t) * dex
        return R, w, al

    def classical(t, s):
        x, y, xd, yd = s
        return [xd, yd, (x * da(t) ** 2 + y * da(t) * db(t) - G * np.sin(a(t))) / (1 + k),
                (y * db(t) ** 2 + x * da(t) * db(t) - G * np.sin(b(t))) / (1 + k)]

    p = plant(dt=1e-3, radius=1e-4, damping=0.0, x0=[0.03, -0.02, 0.0, 0.0])
    X = run(p, 3.0, motion)
    ref = solve_ivp(classical, (0, 3.0), [0.03, -0.02, 0.0, 0.0], t_eval=np.linspace(0, 3.0, X.shape[0]),
                    rtol=1e-10, atol=1e-12)
    scale = np.abs(ref.y[:2]).max()
    # the classical model drops the spin-about-normal coupling and uses small-angle rates:
    # third-order in the tilt, here well under 2 % of the motion
    assert np.abs(X[:, :2] - ref.y[:2].T).max() < 0.02 * scale


def test_ball_leaving_the_plate_freezes_and_reports():
    p = plant(size=0.30, x0=[0.14, 0.0, 0.5, 0.0])
    for _ in range(200):
        p.update(np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3))
    X, on = p.output()
    assert on == 0.0 and abs(X[0]) <= 0.15 and np.all(np.isfinite(X))


@pytest.mark.parametrize("inertia, c", [("solid", 2 / 5), ("shell", 2 / 3)])
def test_ball_on_a_turntable_circles_at_c_over_1_plus_c_of_the_plate_rate(inertia, c):
    """A classical closed form: on a level plate turning at Omega about its normal, a ball rolling
    without slipping moves, seen from the world, on a circle at c / (1 + c) Omega (2/7 for a
    solid ball, 2/5 for a shell) with constant speed, whatever its spin about the normal. The
    ball starts at rest on the plate 5 cm from the axis, so its world velocity is Omega x r."""
    Omega, r0 = 2.0, np.array([0.05, 0.0])
    p = plant(dt=1e-3, inertia=inertia, damping=0.0, x0=[r0[0], r0[1], 0.0, 0.0], spin0=1.5)
    motion = lambda t: (pin.exp3(np.array([0.0, 0.0, Omega * t])), np.array([0.0, 0.0, Omega]), np.zeros(3))  # noqa: E731
    T = 3.0
    X = run(p, T, motion)
    t = np.arange(len(X)) * p.dt
    # the block's state is in {P}; the world position is R_WP(t) r_P (the plate level, turning about z)
    cos, sin = np.cos(Omega * t), np.sin(Omega * t)
    world = np.column_stack([cos * X[:, 0] - sin * X[:, 1], sin * X[:, 0] + cos * X[:, 1]])
    wb = c / (1 + c) * Omega
    v0 = Omega * np.array([-r0[1], r0[0]])  # Omega z x r0
    # r(t) = r0 + (R(wb t) - I) J v0 / wb with J a quarter turn: the circle the velocity v0 e^{i wb t} draws
    expected = np.column_stack([r0[0] + (np.sin(wb * t) * v0[0] - (1 - np.cos(wb * t)) * v0[1]) / wb,
                                r0[1] + (np.sin(wb * t) * v0[1] + (1 - np.cos(wb * t)) * v0[0]) / wb])
    assert np.abs(world - expected).max() < 1e-6
    assert np.abs(world - r0).max() > 0.03  # it did go round a good part of the circle


def test_spin_about_the_normal_couples_into_a_plate_turning_about_its_x_axis():
    """With gravity off, a plate turning at constant w about x_P and a ball spinning at sigma0
    about the normal at the centre: the model's own equations reduce to xdd = k c rho w sigma,
    sigma' = -w xd / rho, so xd(t) = (k c rho w sigma0 / W) sin(W t), W = w sqrt(k c), y = 0."""
    w, sigma0, rho = 1.5, 20.0, 0.02
    p = plant(dt=1e-3, damping=0.0, g=0.0, radius=rho, spin0=sigma0)
    motion = lambda t: (pin.exp3(np.array([w * t, 0.0, 0.0])), np.array([w, 0.0, 0.0]), np.zeros(3))  # noqa: E731
    X = run(p, 4.0, motion)
    t = np.arange(len(X)) * p.dt
    k, c = 1 / 1.4, 0.4
    W = w * np.sqrt(k * c)
    np.testing.assert_allclose(X[:, 2], (k * c * rho * w * sigma0 / W) * np.sin(W * t), atol=1e-7)
    assert np.abs(X[:, 2]).max() > 0.05 and np.abs(X[:, 1]).max() < 1e-9


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def two_axis_motion(A=0.15, f=1.5, phase=1.0, B=0.15):
    """R(t) = Rx(a) Ry(b), a = A sin(w t), b = B sin(w t + phase): exact orientation, angular
    velocity omega = a' x + b' Rx(a) y and acceleration alpha = a'' x + b'' Rx(a) y + a' b' x X (Rx(a) y),
    in world axes."""
    w = 2 * np.pi * f
    x = np.array([1.0, 0.0, 0.0])

    def at(t):
        a, da, dda = A * np.sin(w * t), A * w * np.cos(w * t), -A * w * w * np.sin(w * t)
        b, db, ddb = B * np.sin(w * t + phase), B * w * np.cos(w * t + phase), -B * w * w * np.sin(w * t + phase)
        y_rot = _rx(a) @ np.array([0.0, 1.0, 0.0])
        return (_rx(a) @ _ry(b), da * x + db * y_rot, dda * x + ddb * y_rot + da * db * np.cross(x, y_rot))

    return at


def continuous_rhs(motion, c, rho, g):
    """The plant's continuous equations in vector form (the block's module docstring), written
    again with cross products: a second implementation, for solve_ivp."""
    n = np.array([0.0, 0.0, 1.0])

    def f(t, s):
        x, y, xd, yd, sigma = s
        R, w_W, al_W, *centre = motion(t)
        a_O = centre[0] if centre else np.zeros(3)
        w, al, gP = R.T @ w_W, R.T @ al_W, R.T @ (np.array([0.0, 0.0, -g]) - a_O)
        r, v = np.array([x, y, rho]), np.array([xd, yd, 0.0])
        spin = sigma - w[2]
        w_t = np.array([w[0], w[1], 0.0])
        rhs = gP - (np.cross(al, r) + np.cross(w, np.cross(w, r)) + 2 * np.cross(w, v)) \
            - c * (w[2] * np.cross(n, v) - rho * spin * w_t + rho * np.cross(al, n))
        a_rel = rhs[:2] / (1 + c)
        return [xd, yd, a_rel[0], a_rel[1], -(xd * w[0] + yd * w[1]) / rho]

    return f


def carried(motion, lever=np.array([0.0, 0.0, 0.15])):
    """motion(t) with the plate centre on a lever from a fixed pivot: p_O = R(t) lever, so
    a_O = alpha x p_O + omega x (omega x p_O) (the wrist turning the plate about a point below it)."""

    def at(t):
        R, w, al = motion(t)
        r = R @ lever
        return R, w, al, np.cross(al, r) + np.cross(w, np.cross(w, r))

    return at


@pytest.mark.parametrize("inertia, c, phase, B", [("solid", 2 / 5, 1.0, 0.15), ("shell", 2 / 3, 1.0, 0.15),
                                                ("solid", 2 / 5, np.pi / 2, 0.15), ("solid", 2 / 5, 0.0, 0.0)])
@pytest.mark.parametrize("lever", [False, True])
def test_the_plant_follows_a_brisk_tilt_to_within_a_tenth_of_a_mm(inertia, c, phase, B, lever):
    """0.15 rad at 1.5 Hz about one axis or two (out of phase), the ball starting off-centre with
    the velocity that cancels the tilt's drift (so it stays near the plate), 4 s at the
    simulator's 500 Hz with the plate's state given at the start of each 2 ms period, as the
    firmware and plate_motion give it: within 0.05 mm of solve_ivp's DOP853 at tight
    tolerances on the exact motion. (The motion held over the period was 1.8 to 22 mm off here:
    the unstable centrifugal terms amplify any error.) With `lever`, the plate is turned about a
    pivot 0.15 m below its centre, which then accelerates (a_O, taken at mid-period like alpha),
    and the ball rolls further: within 0.1 mm."""
    rho, g = 0.02, G
    motion = carried(two_axis_motion(phase=phase, B=B)) if lever else two_axis_motion(phase=phase, B=B)
    rhs = continuous_rhs(motion, c, rho, g)
    s0 = np.array([0.02, -0.01, 0.0, 0.0, 0.0])
    for _ in range(3):  # the initial velocity with no mean drift over the first two periods
        first = solve_ivp(rhs, (0, 4 / 3), s0, method="DOP853", rtol=1e-10, atol=1e-12)
        s0[2:4] -= (first.y[:2, -1] - first.y[:2, 0]) / (4 / 3)
    p = plant(dt=0.002, inertia=inertia, damping=0.0, radius=rho, x0=list(s0[:4]), step=0.001)
    X = run(p, 4.0, motion)
    t = np.arange(len(X)) * 0.002
    ref = solve_ivp(rhs, (0, 4.0), s0, method="DOP853", t_eval=t, rtol=1e-11, atol=1e-13)
    assert np.abs(X[:, :2] - ref.y[:2].T).max() < (1e-4 if lever else 5e-5)
    assert 0.02 < np.abs(ref.y[:2]).max() < (0.5 if lever else 0.3)  # it moved, and stayed within 30 (50) cm
