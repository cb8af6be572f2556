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
        Param("q_acc", "float", 0.05, "acceleration noise spectral density (m^2/s^3)", lo=0.0, open_lo=True),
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

    def _F_Q(self, h):
        F = np.array([[1.0, h], [0.0, 1.0]])
        q = self.q_acc
        Q = q * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
        return F, Q

    def output(self, meas, seq):
        t = self.t
        self.t = t + self.dt
        if seq != self.seq_seen:
            t_frame = t - self.latency
            if np.isfinite(self.t_meas):
                F, Q = self._F_Q(t_frame - self.t_meas)
                self.x = self.x @ F.T
                self.P = F @ self.P @ F.T + Q
                R = self.noise**2
                for i in range(2):
                    S = self.P[i, 0, 0] + R
                    K = self.P[i, :, 0] / S
                    self.x[i] = self.x[i] + K * (meas[i] - self.x[i, 0])
                    self.P[i] = self.P[i] - np.outer(K, self.P[i, 0, :])
            else:
                self.x = np.array([[meas[0], 0.0], [meas[1], 0.0]])
                self.P = np.array([np.diag([self.noise**2, 1.0])] * 2)
            self.t_meas = t_frame
            self.seq_seen = seq
        if not np.isfinite(self.t_meas):
            return np.zeros(4), 1.0
        h = t - self.t_meas
        p = self.x[:, 0] + h * self.x[:, 1]
        lost = 1.0 if h - self.latency > self.lost_after else 0.0
        return np.array([p[0], p[1], self.x[0, 1], self.x[1, 1]]), lost
