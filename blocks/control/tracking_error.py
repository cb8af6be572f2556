"""docs/pipeline.md stage 1: tracking error in {P}."""

import numpy as np

from plateflow.blocks.core import Block, Port, register

BALL_STATE_UNIT = ("m", "m", "m/s", "m/s")


def _error_kernel(X, r, e_p, e_v):
    """TrackingError.output, compiled (numba): e_p = X[:2] - r[:2], e_v = X[2:] - r[2:]."""
    if X.shape[0] != 4 or r.shape[0] != 4:
        raise ValueError("X and r must have 4 elements")
    e_p[0], e_p[1] = X[0] - r[0], X[1] - r[1]
    e_v[0], e_v[1] = X[2] - r[2], X[3] - r[3]


@register("tracking_error")
class TrackingError(Block):
    """e_p = (x - x_r, y - y_r) in m; e_v = (xdot - xdot_r, ydot - ydot_r) in m/s.

    X and r are (x, y, xdot, ydot) in the plate frame {P}.
    """

    pure = True

    inputs = (Port("X", (4,), BALL_STATE_UNIT, "ball state"), Port("r", (4,), BALL_STATE_UNIT, "reference"))
    outputs = (Port("e_p", (2,), "m", "position error"), Port("e_v", (2,), "m/s", "velocity error"))

    def configure(self):
        if self.compiled:  # a numpy subtraction costs more than its four floats, cold most of all
            from plateflow.blocks import jit

            self._kernel, self._f64c = jit.entry(_error_kernel, jit.void(*[jit.F1] * 4)), jit.f64c
            self.output = self._output_compiled

    def output(self, X, r):
        e = X - r
        return e[:2], e[2:]

    def _output_compiled(self, X, r):
        e_p, e_v = np.empty(2), np.empty(2)
        self._kernel(self._f64c(X), self._f64c(r), e_p, e_v)
        return e_p, e_v
