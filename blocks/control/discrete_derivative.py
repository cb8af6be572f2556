"""A filtered discrete derivative: s / (tau s + 1) by the backward difference."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register


@register("discrete_derivative")
class DiscreteDerivative(Block):
    """y[k] = (tau y[k-1] + u[k] - u[k-1]) / (tau + dt) per element: s / (tau s + 1) with s
    replaced by the backward difference (1 - z^-1) / dt (unit of u per s; tau in s, 0 for the
    bare difference (u[k] - u[k-1]) / dt). The first tick's u is its own previous one (no kick
    from 0 at start-up); a non-finite u gives 0 and leaves the state as it was.
    """

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("n", "int", 0, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("tau", "float", 0.0, "the filter's time constant (s; 0: none)", lo=0.0),
    )
    state = (State("u_prev", "shape", "*"), State("y", "shape", "*"), State("started", (), "1", abstract=True))
    feedthrough = {"y": ("u",)}

    def setup(self):
        self.shape = [self.n] if self.n else []
        self._a, self._b = self.tau / (self.tau + self.dt), 1.0 / (self.tau + self.dt)

    def reset(self):
        self.u_prev = np.zeros(self.n) if self.n else 0.0
        self.y = np.zeros(self.n) if self.n else 0.0
        self.started = 0.0

    def output(self, u):
        u = np.asarray(u, float) if self.n else float(u)
        ok = np.isfinite(u)
        if not self.started:
            self.started = 1.0
            self.u_prev = np.where(ok, u, 0.0) if self.n else (u if ok else 0.0)
        y = self._a * self.y + self._b * (u - self.u_prev)
        if self.n:
            y = np.where(ok, y, 0.0)
            self.u_prev, self.y = np.where(ok, u, self.u_prev), np.where(ok, y, self.y)
            return y
        if not ok:
            return 0.0
        self.u_prev, self.y = u, float(y)
        return self.y
