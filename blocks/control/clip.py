"""docs/pipeline.md stage 6: per-element clip."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, register


def _clip_kernel(u, lo, hi, y):
    """Clip.output, compiled (numba): y_j = min(max(u_j, lo_j), hi_j); a NaN stays NaN, as in numpy."""
    if u.shape[0] != y.shape[0]:
        raise ValueError("u has another number of elements than the clip")
    for j in range(y.shape[0]):
        v = u[j]
        if v < lo[j]:
            v = lo[j]
        if v > hi[j]:
            v = hi[j]
        y[j] = v


@register("clip")
class Clip(Block):
    """y_j = clip(u_j, -limit_j, +limit_j); limit is one value or one per element (unit of u)."""

    pure = True

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("n", "int", 6, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("limit", "vector", 0.05, "limit, one value or one per element", lo=0.0, size="n", scalar_ok=True),
    )

    def setup(self):
        self.shape = [self.n] if self.n else []
        self._hi = np.broadcast_to(np.asarray(self.limit, dtype=float), (max(self.n, 1),)).copy()
        self._lo = -self._hi
        if not self.n:
            self._limit = float(self._hi[0])
            self.output = self._output_scalar

    def configure(self):
        if self.compiled and self.n:  # numpy's two ufuncs cost more than the n comparisons, cold most of all
            from plateflow.blocks import jit

            self._kernel, self._f64c = jit.entry(_clip_kernel, jit.void(*[jit.F1] * 4)), jit.f64c
            self.output = self._output_compiled

    def output(self, u):
        return np.minimum(np.maximum(u, self._lo), self._hi)

    def _output_compiled(self, u):
        y = np.empty(self.n)
        self._kernel(self._f64c(u), self._lo, self._hi, y)
        return y

    def _output_scalar(self, u):
        return min(max(u, -self._limit), self._limit)

    def saturation(self, u):
        on = np.nonzero(np.abs(np.atleast_1d(u)) >= self._hi)[0]
        return f"elements {on.tolist()} at their limits" if on.size else None
