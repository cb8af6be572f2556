"""Ball-state estimator: a Kalman filter per plate axis driven by the plate tilt, latency-compensated."""

import math

import numpy as np

from ..core import Block, Param, Port, State, register


@register("ball_estimator")
class BallEstimator(Block):
    """X = (x, y, xdot, ydot) in {P} at the controller rate from delayed camera positions.

    Per axis, state (p, v) and the constant-velocity model driven by the acceleration the plate
    tilt gives a rolling ball,

        p' = v,   v' = a + w,   a = g_P,xy / (1 + c),   g_P = R_WP^T (0, 0, -g),

    with w white (spectral density q_acc) for what the model leaves out (rotating-plate terms,
    rolling resistance, a wrong c). R_WP is the measured plate orientation at each tick; a is
    held between ticks. With g = 0 it is the plain constant-velocity filter.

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
    )
    # P follows the Riccati recursion whatever the data: held, like the clocks, when linearising
    state = (State("x", (2, 2), "m, m/s"), State("acc", "acc_shape", "m/s^2"),
             State("P", (2, 2, 2), "m^2", abstract=True), State("t_meas", (), "s", abstract=True),
             State("t", (), "s", abstract=True), State("seq_seen", (), "1", abstract=True))

    def setup(self):
        # accelerations of the last ticks, newest last: enough to span the latency and one tick
        self.acc_shape = [int(np.ceil(self.latency / self.dt)) + 2, 2]

    def reset(self):
        self.x = np.zeros((2, 2))  # axis, (p, v): at measurement time t_meas
        self.P = np.array([np.diag([1.0, 1.0])] * 2)
        self.acc = np.zeros(self.acc_shape)
        self.t = 0.0
        self.t_meas = -np.inf
        self.seq_seen = 0.0

    def _propagate(self, x, t0, t1):
        """(p, v) per axis from t0 to t1 on the held accelerations: acc[-1 - m] was measured at
        t_now - m dt and applies until the next tick (the oldest also before it)."""
        (p0, v0), (p1, v1) = x
        acc = self.acc.tolist()
        n, dt, t_now = len(acc), self.dt, self.t
        t = t0
        while t1 - t > 1e-12:
            m = math.ceil((t_now - t) / dt - 1e-9)  # t in [t_now - m dt, t_now - (m - 1) dt)
            end = t1 if m <= 0 else min(t1, t_now - (m - 1) * dt)
            a0, a1 = acc[n - 1 - min(max(m, 0), n - 1)]
            h = end - t
            p0, v0 = p0 + h * v0 + 0.5 * h * h * a0, v0 + h * a0
            p1, v1 = p1 + h * v1 + 0.5 * h * h * a1, v1 + h * a1
            t = end
        return [[p0, v0], [p1, v1]]

    def _correct(self, h, x, meas):
        """Covariance over h s (F = [[1, h], [0, 1]], Q = q_acc [[h^3/3, h^2/2], [h^2/2, h]]),
        then the update with the measured positions (H = [1, 0], R = noise^2); 2x2 per axis."""
        q, R = self.q_acc, self.noise**2
        q11, q12, q22 = q * h**3 / 3.0, q * h * h / 2.0, q * h
        P = self.P.tolist()
        for i in range(2):
            p, v = x[i]
            (a, b), (_, d) = P[i]
            a, b = a + 2.0 * h * b + h * h * d + q11, b + h * d + q12
            d += q22
            S = a + R
            k0, k1 = a / S, b / S
            r = meas[i] - p
            x[i] = [p + k0 * r, v + k1 * r]
            P[i] = [[a - k0 * a, b - k0 * b], [b - k0 * b, d - k1 * b]]
        self.x, self.P = np.array(x), np.array(P)

    def output(self, meas, seq, R_WP):
        t = self.t
        k = self.g / (1.0 + self.c)
        acc = self.acc
        acc[:-1] = acc[1:]
        acc[-1] = (-k * R_WP[2, 0], -k * R_WP[2, 1])  # g_P,xy / (1 + c), g_P = R^T (0, 0, -g)
        if seq != self.seq_seen:
            t_frame = t - self.latency
            if np.isfinite(self.t_meas):
                self._correct(t_frame - self.t_meas, self._propagate(self.x.tolist(), self.t_meas, t_frame), meas)
            else:
                self.x = np.array([[meas[0], 0.0], [meas[1], 0.0]])
                self.P = np.array([np.diag([self.noise**2, 1.0])] * 2)
            self.t_meas = t_frame
            self.seq_seen = seq
        if not np.isfinite(self.t_meas):
            self.t = t + self.dt
            return np.zeros(4), 1.0
        (p0, v0), (p1, v1) = self._propagate(self.x.tolist(), self.t_meas, t)  # on this tick's clock
        self.t = t + self.dt
        lost = 1.0 if t - self.t_meas - self.latency > self.lost_after else 0.0
        return np.array((p0, p1, v0, v1)), lost
