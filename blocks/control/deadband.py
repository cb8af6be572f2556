"""A deadband: no output while |u| is within the band, the excess beyond it outside."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, register


@register("deadband")
class Deadband(Block):
    """y_j = 0 for |u_j| <= w_j, else u_j - w_j sign(u_j) (unit of u); w one value or one per element.

    Its slope is 0 inside the band and 1 outside: linearised at an operating point inside it,
    the block passes nothing and cuts any loop it is in, which `saturation()` says so that
    `plateflow analyze` names it.
    """

    pure = True

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("n", "int", 0, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("width", "vector", 0.001, "half-width w of the band, one value or one per element", lo=0.0,
              size="n", scalar_ok=True),
    )

    def setup(self):
        self.shape = [self.n] if self.n else []
        self._w = np.broadcast_to(np.asarray(self.width, dtype=float), (max(self.n, 1),)).copy()
        if not self.n:
            self._half = float(self._w[0])
            self.output = self._output_scalar

    def output(self, u):
        return u - np.clip(u, -self._w, self._w)

    def _output_scalar(self, u):
        w = self._half
        return u - w if u > w else (u + w if u < -w else 0.0 * u)

    def saturation(self, u):
        inside = np.nonzero(np.abs(np.atleast_1d(u)) < self._w)[0]
        if not inside.size:
            return None
        where = "" if not self.n else f" (elements {inside.tolist()})"
        return (f"slope 0 for |u| < {self._w[inside[0]]:g}{where}: the deadband passes nothing at the operating point "
                "and cuts the loop there")
