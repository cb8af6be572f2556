"""docs/pipeline.md stage 6: per-element clip, or the whole step scaled into its limits."""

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


def _scale_kernel(u, hi, y):
    """Clip.output in `mode: scale`, compiled (numba): y = s u, s = min(1, min_j hi_j / |u_j|)
    over the finite u_j; a non-finite u_j clipped alone (a NaN stays NaN, +-inf gives +-hi_j)."""
    n = len(y)
    if len(u) != n:
        raise ValueError("u has another number of elements than the clip")
    s = 1.0
    for j in range(n):
        a = abs(u[j])
        if a > hi[j] and a < np.inf:
            r = hi[j] / a
            if r < s:
                s = r
    for j in range(n):
        v = u[j]
        if abs(v) < np.inf:
            y[j] = s * v
        elif v > 0.0:
            y[j] = hi[j]
        elif v < 0.0:
            y[j] = -hi[j]
        else:
            y[j] = v


@register("clip")
class Clip(Block):
    """y_j = clip(u_j, -limit_j, +limit_j); limit is one value or one per element (unit of u).

    `mode: scale` scales the whole vector by one factor instead, y = s u with
    s = min(1, min_j limit_j / |u_j|): every element within its limit and the step's direction
    kept (a joint step of the plate-pose IK, clipped joint by joint, would move the plate's
    centre: the wrist's share is cut and the upper arm's is not). A non-finite element is
    clipped alone (a NaN stays NaN) and does not set s.
    """

    pure = True

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("n", "int", 6, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("limit", "vector", 0.05, "limit, one value or one per element", lo=0.0, size="n", scalar_ok=True),
        Param("mode", "str", "joint", "joint: each element clipped (SPEC stage 6); scale: the vector scaled by one "
              "factor into the limits (its direction kept)", choices=("joint", "scale")),
    )

    def setup(self):
        self.shape = [self.n] if self.n else []
        self._hi = np.broadcast_to(np.asarray(self.limit, dtype=float), (max(self.n, 1),)).copy()
        self._lo = -self._hi
        if not self.n:
            self._limit = float(self._hi[0])
            self.output = self._output_scalar  # a scalar: scaling it is clipping it
        elif self.mode == "scale":
            self._hi_list = self._hi.tolist()
            self.output = self._output_scaled

    def configure(self):
        if self.compiled and self.n:  # numpy's two ufuncs cost more than the n comparisons, cold most of all
            from plateflow.blocks import jit

            self._f64c = jit.f64c
            if self.mode == "scale":
                self._kernel = jit.entry(_scale_kernel, jit.void(*[jit.F1] * 3))
                self.output = self._output_scaled_compiled
            else:
                self._kernel = jit.entry(_clip_kernel, jit.void(*[jit.F1] * 4))
                self.output = self._output_compiled

    def output(self, u):
        return np.minimum(np.maximum(u, self._lo), self._hi)

    def _output_compiled(self, u):
        y = np.empty(self.n)
        self._kernel(self._f64c(u), self._lo, self._hi, y)
        return y

    def _output_scaled(self, u):
        y = [0.0] * self.n
        _scale_kernel(u.tolist(), self._hi_list, y)
        return np.array(y)

    def _output_scaled_compiled(self, u):
        y = np.empty(self.n)
        self._kernel(self._f64c(u), self._hi, y)
        return y

    def _output_scalar(self, u):
        return min(max(u, -self._limit), self._limit)

    def saturation(self, u):
        on = np.nonzero(np.abs(np.atleast_1d(u)) >= self._hi)[0]
        return f"elements {on.tolist()} at their limits" if on.size else None
