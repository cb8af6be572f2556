"""docs/pipeline.md stage 6: per-element clip."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, register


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

    def output(self, u):
        return np.minimum(np.maximum(u, self._lo), self._hi)

    def _output_scalar(self, u):
        return min(max(u, -self._limit), self._limit)

    def saturation(self, u):
        on = np.nonzero(np.abs(np.atleast_1d(u)) >= self._hi)[0]
        return f"elements {on.tolist()} at their limits" if on.size else None
