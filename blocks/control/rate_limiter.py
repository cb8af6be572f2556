"""A rate limiter: the output follows the input at no more than a rising and a falling rate."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register


def _rate_limit_kernel(u, y0, up, down, y):
    """RateLimiter.output, compiled (numba): y_j = y0_j + min(max(u_j - y0_j, -down_j), up_j);
    a non-finite u_j holds y0_j."""
    if u.shape[0] != y.shape[0] or y0.shape[0] != y.shape[0]:
        raise ValueError("u or the state has another number of elements than the rate limiter")
    for j in range(y.shape[0]):
        d = u[j] - y0[j]
        if not np.isfinite(d):
            d = 0.0
        if d > up[j]:
            d = up[j]
        if d < -down[j]:
            d = -down[j]
        y[j] = y0[j] + d


@register("rate_limiter")
class RateLimiter(Block):
    """y[k] = y[k-1] + clip(u[k] - y[k-1], -falling dt, rising dt) per element (unit of u; the
    rates in unit of u per s, one value or one per element, on the block's own dt).

    The first tick passes u (y[-1] = u[0]: no ramp from 0 at start-up); a non-finite u holds
    the output where it is. Within its rates the block is y = u, and so it is linearised.
    """

    inputs = (Port("u", "shape", "$unit"),)
    outputs = (Port("y", "shape", "$unit"),)
    params = (
        Param("n", "int", 0, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("rising", "vector", 1.0, "the largest rate up (unit of u per s)", lo=0.0, open_lo=True, size="n",
              scalar_ok=True),
        Param("falling", "vector", 1.0, "the largest rate down (unit of u per s)", lo=0.0, open_lo=True, size="n",
              scalar_ok=True),
        Param("unit", "unit", "*", "unit of u and y (* accepts any)"),
    )
    state = (State("y", "shape", "*"), State("started", (), "1", abstract=True))
    feedthrough = {"y": ("u",)}

    def setup(self):
        self.shape = [self.n] if self.n else []
        width = (max(self.n, 1),)
        self._up = np.broadcast_to(np.asarray(self.rising, float) * self.dt, width).copy()
        self._down = np.broadcast_to(np.asarray(self.falling, float) * self.dt, width).copy()

    def configure(self):
        if self.compiled and self.n:
            from plateflow.blocks import jit

            self._kernel, self._f64c = jit.entry(_rate_limit_kernel, jit.void(jit.F1, jit.F1, jit.F1, jit.F1, jit.F1)), \
                jit.f64c
            self._limited = self._limited_compiled

    def reset(self):
        self.y = np.zeros(self.n) if self.n else 0.0
        self.started = 0.0

    def output(self, u):
        if not self.started:
            self.started = 1.0
            u = np.asarray(u, float)
            y = np.where(np.isfinite(u), u, 0.0)
            self.y = y if self.n else float(y)
            return self.y
        self.y = self._limited(u)
        return self.y

    def _limited(self, u):
        d = np.nan_to_num(np.asarray(u, float) - self.y, nan=0.0, posinf=0.0, neginf=0.0)
        y = self.y + np.clip(d, -self._down, self._up)
        return y if self.n else float(y[0])

    def _limited_compiled(self, u):
        y = np.empty(self.n)
        self._kernel(self._f64c(u), self._f64c(self.y), self._up, self._down, y)
        return y
