"""Ball-state estimator: a Kalman filter per plate axis driven by the plate tilt, latency-compensated."""

import math

import numpy as np

from plateflow.blocks.core import Block, Param, Port, State, register


def propagate(p0, v0, p1, v1, t0, t1, acc, t_now, dt):
    """(p, v) per axis from t0 to t1 on the accelerations of the last ticks: row acc[-1 - m] was
    measured at t_now - m dt and applies until the next tick (the oldest also before it), held
    (rows (a_x, a_y)) or along its measured rate (rows (a_x, a_y, a_x', a_y'))."""
    last = len(acc) - 1
    t = t0
    while t1 - t > 1e-12:
        m = math.ceil((t_now - t) / dt - 1e-9)  # t in [t_now - m dt, t_now - (m - 1) dt)
        if m <= 0:
            end, i = t1, last
        else:
            end = t_now - (m - 1) * dt
            end = t1 if end > t1 else end
            i = last - m if m < last else 0
        row = acc[i]
        h = end - t
        a0, a1 = row[0], row[1]
        if len(row) > 2:  # a(t) = a_i + a_i' (t - t_i), t_i = t_now - (last - i) dt
            j0, j1 = row[2], row[3]
            s = t - (t_now - (last - i) * dt)
            a0, a1 = a0 + j0 * s, a1 + j1 * s
            p0, v0 = p0 + h * v0 + 0.5 * h * h * a0 + h * h * h / 6.0 * j0, v0 + h * a0 + 0.5 * h * h * j0
            p1, v1 = p1 + h * v1 + 0.5 * h * h * a1 + h * h * h / 6.0 * j1, v1 + h * a1 + 0.5 * h * h * j1
        else:
            p0, v0 = p0 + h * v0 + 0.5 * h * h * a0, v0 + h * a0
            p1, v1 = p1 + h * v1 + 0.5 * h * h * a1, v1 + h * a1
        t = end
    return p0, v0, p1, v1


def estimate(x, P, acc, row, m0, m1, new, t, t_meas, dt, latency, q, R, prior, now, X):
    """One tick at time t: the rows of the last ticks' accelerations acc shift and this tick's
    `row` is appended ((a_x, a_y), or (a_x, a_y, a_x', a_y') with their rates). Two predictions
    of the filter's state x (at the last frame's time t_meas) are carried forward a tick at a
    time on those rows (propagate, exact for piecewise-constant or -linear accelerations):
    `prior` to t - latency, `now` to t. A new frame (`new`, position (m0, m1)) was taken at
    t - latency: the update there starts from `prior`, with the covariance over h = t - latency
    - t_meas s (F = [[1, h], [0, 1]], Q = q [[h^3/3, h^2/2], [h^2/2, h]]), H = [1, 0] and noise
    variance R, 2x2 per axis; then `now` is the update predicted over the latency. X (4) gets
    `now` as (p_x, p_y, v_x, v_y), zeros before the first frame. A tick thus propagates over one
    or two of the rows (over the latency's on a frame's tick), not over all of them since the
    last frame; the rows span latency + 2 ticks, all that `prior`'s step needs. x (axis, (p, v)),
    P (axis, 2, 2), acc, prior, now (axis, (p, v)) and X are written in place (nested lists
    here, float64 arrays in the compiled path: plateflow.blocks.jit compiles this same
    function); returns the time of the last frame."""
    n, w = len(acc), len(row)
    for i in range(n - 1):
        for j in range(w):
            acc[i][j] = acc[i + 1][j]
    for j in range(w):
        acc[n - 1][j] = row[j]
    t_frame = t - latency
    if math.isfinite(t_meas):  # prior: from the tick before's t - latency (or t_meas) to this one's
        t0 = t_frame - dt if t_frame - dt > t_meas else t_meas
        prior[0][0], prior[0][1], prior[1][0], prior[1][1] = propagate(prior[0][0], prior[0][1], prior[1][0], prior[1][1],
                                                                       t0, t_frame, acc, t, dt)
    if new:
        if math.isfinite(t_meas):
            h = t_frame - t_meas
            q11, q12, q22 = q * h**3 / 3.0, q * h * h / 2.0, q * h
            for i in range(2):
                p, v, mi = prior[i][0], prior[i][1], (m0 if i == 0 else m1)
                a, b, d = P[i][0][0], P[i][0][1], P[i][1][1]
                a, b = a + 2.0 * h * b + h * h * d + q11, b + h * d + q12
                d += q22
                S = a + R
                k0, k1 = a / S, b / S
                r = mi - p
                x[i][0], x[i][1] = p + k0 * r, v + k1 * r
                P[i][0][0], P[i][0][1], P[i][1][0], P[i][1][1] = a - k0 * a, b - k0 * b, b - k0 * b, d - k1 * b
        else:  # the first frame: the position, at rest, with its noise
            x[0][0], x[0][1], x[1][0], x[1][1] = m0, 0.0, m1, 0.0
            for i in range(2):
                P[i][0][0], P[i][0][1], P[i][1][0], P[i][1][1] = R, 0.0, 0.0, 1.0
        t_meas = t_frame
        for i in range(2):
            prior[i][0], prior[i][1] = x[i][0], x[i][1]
        now[0][0], now[0][1], now[1][0], now[1][1] = propagate(x[0][0], x[0][1], x[1][0], x[1][1], t_meas, t, acc, t, dt)
    elif math.isfinite(t_meas):  # now: from the tick before to this one
        t0 = t - dt if t - dt > t_meas else t_meas
        now[0][0], now[0][1], now[1][0], now[1][1] = propagate(now[0][0], now[0][1], now[1][0], now[1][1], t0, t, acc, t, dt)
    if not math.isfinite(t_meas):
        X[0], X[1], X[2], X[3] = 0.0, 0.0, 0.0, 0.0
        return t_meas
    X[0], X[1], X[2], X[3] = now[0][0], now[1][0], now[0][1], now[1][1]
    return t_meas


def plate_acceleration(R_WP, J_r, qdot, k, rates, row):
    """row[:2] = (a_x, a_y) = g_P,xy / (1 + c) = -k R_WP[2, :2] (k = g / (1 + c)); with `rates`,
    row[2:] = their rates -k (w_x R_WP[1, j] - w_y R_WP[0, j]), omega = J_r qdot (a non-finite
    omega counts as zero: a hold). Nested lists here, float64 arrays compiled."""
    r0, r1, r2 = R_WP[0], R_WP[1], R_WP[2]
    row[0], row[1] = -k * r2[0], -k * r2[1]
    if rates:
        j0, j1 = J_r[0], J_r[1]
        wx = wy = 0.0
        for j in range(6):
            wx += j0[j] * qdot[j]
            wy += j1[j] * qdot[j]
        if not (math.isfinite(wx) and math.isfinite(wy)):
            wx = wy = 0.0
        row[2], row[3] = -k * (wx * r1[0] - wy * r0[0]), -k * (wx * r1[1] - wy * r0[1])


def estimate_tick(R_WP, J_r, qdot, k, rates, row, x, P, acc, m0, m1, new, t, t_meas, dt, latency, q, R, prior, now, X):
    """One tick: this tick's accelerations (plate_acceleration), then estimate(); returns the
    time of the last frame. The compiled path is this function as one kernel."""
    plate_acceleration(R_WP, J_r, qdot, k, rates, row)
    return estimate(x, P, acc, row, m0, m1, new, t, t_meas, dt, latency, q, R, prior, now, X)


@register("ball_estimator")
class BallEstimator(Block):
    """X = (x, y, xdot, ydot) in {P} at the controller rate from delayed camera positions.

    Per axis, state (p, v) and the constant-velocity model driven by the acceleration the plate
    tilt gives a rolling ball,

        p' = v,   v' = a + w,   a = g_P,xy / (1 + c),   g_P = R_WP^T (0, 0, -g),

    with w white (spectral density q_acc) for what the model leaves out (rotating-plate terms,
    rolling resistance, a wrong c). R_WP is the measured plate orientation at each tick; a is
    held between ticks, or, with `tilt_rate`, follows its measured rate from the tick on,

        a(t) = a_k + a_k' (t - t_k),   a' = -g / (1 + c) d/dt R_WP[2, :2],
        d/dt R_WP = [omega]x R_WP,   omega = J_r qdot

    (omega^W from the measured joint speeds, which the UR driver publishes with the positions):
    at 30 Hz a plate tilting at 1 rad/s turns 0.03 rad between ticks, 0.2 m/s^2 of rolling
    acceleration a hold misses. A joint speed that is not finite counts as zero (a hold).
    With g = 0 it is the plain constant-velocity filter.

    A new frame (seq advanced) is the position `latency` s ago: the filter is predicted to that
    time and updated there (measurement noise r = noise^2), then X is the filter predicted to
    now on the accelerations since, so the controller sees no camera latency beyond the model
    error. Without new frames X coasts; after `lost_after` s without one, `lost` is 1. Until
    the first frame X is zero.
    """

    inputs = (Port("meas", (2,), "m", "delivered position"), Port("seq", (), "1", "frames delivered"),
              Port("R_WP", (3, 3), "1", "measured plate orientation"))
    outputs = (
        Port("X", (4,), ("m", "m", "m/s", "m/s"), "estimated ball state in {P}"),
        Port("lost", (), "1", "1 when no frame arrived for lost_after s"),
    )
    params = (
        Param("latency", "float", 0.033, "age of a delivered frame (s)", lo=0.0, hi=10.0),
        Param("noise", "float", 0.001, "measurement noise standard deviation (m)", lo=0.0, open_lo=True),
        Param("q_acc", "float", 0.0002, "acceleration noise spectral density (m^2/s^3)", lo=0.0, open_lo=True),
        Param("lost_after", "float", 0.3, "time without a frame before the ball counts as lost (s)", lo=0.0),
        Param("c", "float", 0.4, "ball inertia factor of the model (2/5 solid, 2/3 shell)", lo=0.0),
        Param("g", "float", 9.81, "gravity of the model (m/s^2); 0: constant velocity", lo=0.0),
        Param("tilt_rate", "bool", False, "also take the measured joint speeds and the plate's rotational Jacobian "
              "(inputs qdot, J_r): the model acceleration then follows its measured rate between ticks instead of "
              "holding"),
    )
    # P follows the Riccati recursion whatever the data: held, like the clocks, when linearising
    state = (State("x", (2, 2), "m, m/s"), State("acc", "acc_shape", "m/s^2"),
             State("prior", (2, 2), "m, m/s"), State("now", (2, 2), "m, m/s"),
             State("P", (2, 2, 2), "m^2", abstract=True), State("t_meas", (), "s", abstract=True),
             State("t", (), "s", abstract=True), State("seq_seen", (), "1", abstract=True))

    def setup(self):
        # accelerations of the last ticks, newest last: enough to span the latency and one tick
        self.acc_shape = [int(np.ceil(self.latency / self.dt)) + 2, 4 if self.tilt_rate else 2]
        self._k = self.g / (1.0 + self.c)  # the model's rolling acceleration per unit of tilt (m/s^2)
        if self.tilt_rate:
            self.inputs = self.inputs + (Port("J_r", (3, 6), "1", "rotational Jacobian of the plate, world-aligned"),
                                         Port("qdot", (6,), "rad/s", "measured joint speeds"))

    def configure(self):
        self._consts = (self.dt, self.latency, self.q_acc, self.noise**2)
        if self.compiled:  # numba's compilation of estimate_tick(), the same arithmetic
            from plateflow.blocks import jit

            self._tick = jit.entry(estimate_tick, jit.f(jit.F2, jit.F2, jit.F1, jit.f, jit.boolean, jit.F1, jit.F2,
                                                        jit.F3, jit.F2, jit.f, jit.f, jit.boolean, jit.f, jit.f, jit.f,
                                                        jit.f, jit.f, jit.f, jit.F2, jit.F2, jit.F1),
                                   (plate_acceleration, estimate, propagate))
            self._f64c = jit.f64c
            self._row = np.zeros(self.acc_shape[1])
            self._still = (np.zeros((3, 6)), np.zeros(6))  # J_r and qdot without tilt_rate: not read

    def reset(self):
        self.x = np.zeros((2, 2))  # axis, (p, v): at measurement time t_meas
        self.prior = np.zeros((2, 2))  # x predicted to the last tick's t - latency
        self.now = np.zeros((2, 2))  # x predicted to the last tick
        self.P = np.array([np.diag([1.0, 1.0])] * 2)
        self.acc = np.zeros(self.acc_shape)
        self.t = 0.0
        self.t_meas = -np.inf
        self.seq_seen = 0.0

    def output(self, meas, seq, R_WP, J_r=None, qdot=None):
        t = self.t
        new = bool(seq != self.seq_seen)
        self.seq_seen = seq
        m0, m1 = float(meas[0]), float(meas[1])
        rates = J_r is not None
        if self.compiled:
            f64c = self._f64c
            J_r, qdot = (f64c(J_r), f64c(qdot)) if rates else self._still
            X = np.empty(4)
            self.t_meas = self._tick(f64c(R_WP), J_r, qdot, self._k, rates, self._row, self.x, self.P, self.acc, m0, m1,
                                     new, t, self.t_meas, *self._consts, self.prior, self.now, X)
        else:
            x, P, acc, X = self.x.tolist(), self.P.tolist(), self.acc.tolist(), [0.0] * 4
            prior, now = self.prior.tolist(), self.now.tolist()
            J, qd = (J_r.tolist(), qdot.tolist()) if rates else (None, None)
            self.t_meas = estimate_tick(R_WP.tolist(), J, qd, self._k, rates, [0.0] * self.acc_shape[1], x, P, acc, m0,
                                        m1, new, t, self.t_meas, *self._consts, prior, now, X)
            self.x, self.P, self.acc, X = np.array(x), np.array(P), np.array(acc), np.array(X)
            self.prior, self.now = np.array(prior), np.array(now)
        self.t = t + self.dt
        if not math.isfinite(self.t_meas):
            return X, 1.0
        return X, 1.0 if t - self.t_meas - self.latency > self.lost_after else 0.0
