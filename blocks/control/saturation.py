"""A saturation: each element held within its own lower and upper limit."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Param, register

from .clip import Clip


@register("saturation")
class Saturation(Clip):
    """y_j = min(max(u_j, lower_j), upper_j) (unit of u); the limits one value or one per element,
    lower <= upper, not necessarily about 0 (a valve between 0 and 1, a one-sided torque).

    Its slope is 1 between the limits and 0 on them: linearised at an operating point on a
    limit the block passes nothing, which `saturation()` says so that `plateflow analyze`
    names it. A NaN stays NaN, as in numpy. Clip's per-element arithmetic (and its compiled
    kernel) with limits of its own.
    """

    params = (
        Param("n", "int", 0, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("lower", "vector", -1.0, "the lower limit, one value or one per element", size="n", scalar_ok=True),
        Param("upper", "vector", 1.0, "the upper limit, one value or one per element", size="n", scalar_ok=True),
    )

    def setup(self):
        self.shape = [self.n] if self.n else []
        width = (max(self.n, 1),)
        self._lo = np.broadcast_to(np.asarray(self.lower, float), width).copy()
        self._hi = np.broadcast_to(np.asarray(self.upper, float), width).copy()
        if np.any(self._lo > self._hi):
            j = int(np.argmax(self._lo > self._hi))
            raise ValueError(f"lower {self._lo[j]:g} above upper {self._hi[j]:g}" + (f" (element {j})" if self.n else ""))
        self.mode = "joint"  # Clip's per-element path
        if not self.n:
            self._a, self._b = float(self._lo[0]), float(self._hi[0])
            self.output = self._output_scalar

    def _output_scalar(self, u):
        return min(max(u, self._a), self._b)

    def saturation(self, u):
        u = np.atleast_1d(u)
        on = np.nonzero((u <= self._lo) | (u >= self._hi))[0]
        if not on.size:
            return None
        where = "" if not self.n else f" (elements {on.tolist()})"
        return (f"slope 0 at its limits [{self._lo[on[0]]:g}, {self._hi[on[0]]:g}]{where}: the saturation passes "
                "nothing at the operating point")
