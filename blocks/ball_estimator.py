"""Ball-state estimator: a constant-velocity Kalman filter per plate axis, latency-compensated."""

import numpy as np

from .core import Block, Param, Port, State, register


@register("ball_estimator")
class BallEstimator(Block):
    """X = (x, y, xdot, ydot) in {P} at the controller rate from delayed camera positions.

    Per axis, state (p, v), model p' = v, v' = w (white acceleration, spectral density q_acc).
    A new frame (seq advanced) is the position `latency` s ago: the filter is predicted to that
    time and updated there (measurement noise r), then X is the filter predicted to now, so the
    controller sees no camera latency beyond the model error. Without new frames X coasts on the
    velocity; after `lost_after` s without one, `lost` is 1 (the controller may hold).
    Until the first frame X is zero.
    """

    inputs = (Port("meas", (2,), "m", "delivered position"), Port("seq", (), "1", "frames delivered"))
    outputs = (
        Port("X", (4,), ("m", "m", "m/s", "m/s"), "estimated ball state in {P}"),
        Port("lost", (), "1", "1 when no frame arrived for lost_after s"),
    )
    params = (
        Param("latency", "float", 0.033, "age of a delivered frame (s)", lo=0.0),
        Param("noise", "float", 0.001, "measurement noise standard deviation (m)", lo=0.0, open_lo=True),
        Param("q_acc", "float", 0.005, "acceleration noise spectral density (m^2/s^3)", lo=0.0, open_lo=True),
        Param("lost_after", "float", 0.3, "time without a frame before the ball counts as lost (s)", lo=0.0),
    )
    state = (State("x", (2, 2), "m, m/s"), State("P", (2, 2, 2), "m^2"), State("t_meas", (), "s"),
             State("t", (), "s"), State("seq_seen", (), "1"))

    def reset(self):
        self.x = np.zeros((2, 2))  # axis, (p, v): at measurement time t_meas
        self.P = np.array([np.diag([1.0, 1.0])] * 2)
        self.t = 0.0
        self.t_meas = -np.inf
        self.seq_seen = 0.0

    def _correct(self, h, meas):
        """Predict both axes over h s (F = [[1, h], [0, 1]], Q = q_acc [[h^3/3, h^2/2], [h^2/2, h]]),
        then update with the measured positions (H = [1, 0], R = noise^2). In scalars: 2x2 per axis."""
        q, R = self.q_acc, self.noise**2
        q11, q12, q22 = q * h**3 / 3.0, q * h * h / 2.0, q * h
        x, P = self.x.tolist(), self.P.tolist()
        for i in range(2):
            p, v = x[i]
            (a, b), (_, d) = P[i]
            p, a, b = p + h * v, a + 2.0 * h * b + h * h * d + q11, b + h * d + q12
            d += q22
            S = a + R
            k0, k1 = a / S, b / S
            r = meas[i] - p
            x[i] = [p + k0 * r, v + k1 * r]
            P[i] = [[a - k0 * a, b - k0 * b], [b - k0 * b, d - k1 * b]]
        self.x, self.P = np.array(x), np.array(P)

    def output(self, meas, seq):
        t = self.t
        self.t = t + self.dt
        if seq != self.seq_seen:
            t_frame = t - self.latency
            if np.isfinite(self.t_meas):
                self._correct(t_frame - self.t_meas, meas)
            else:
                self.x = np.array([[meas[0], 0.0], [meas[1], 0.0]])
                self.P = np.array([np.diag([self.noise**2, 1.0])] * 2)
            self.t_meas = t_frame
            self.seq_seen = seq
        if not np.isfinite(self.t_meas):
            return np.zeros(4), 1.0
        h = t - self.t_meas
        (p0, v0), (p1, v1) = self.x.tolist()
        lost = 1.0 if h - self.latency > self.lost_after else 0.0
        return np.array((p0 + h * v0, p1 + h * v1, v0, v1)), lost
