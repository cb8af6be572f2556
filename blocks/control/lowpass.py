"""docs/pipeline.md stage 7: first-order low-pass per element, exact under a zero-order hold."""

import math

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register


def _lowpass_kernel(u, y0, a, y):
    """LowPass.output, compiled (numba): y_j = y0_j + a (u_j - y0_j)."""
    if u.shape[0] != y.shape[0] or y0.shape[0] != y.shape[0]:
        raise ValueError("u or the state has another number of elements than the low-pass")
    for j in range(y.shape[0]):
        y[j] = y0[j] + a * (u[j] - y0[j])


@register("lowpass")
class LowPass(Block):
    """y <- y + a (u - y),  a = 1 - exp(-dt / tau): the ZOH discretisation of 1 / (tau s + 1).

    The state is updated first and y is this tick's value (direct feedthrough).
    """

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("n", "int", 6, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("tau", "float", 0.05, "time constant (s)", lo=0.0, open_lo=True),
    )
    state = (State("y", "shape", "*"),)

    def setup(self):
        self.shape = [self.n] if self.n else []
        self._a = 1.0 - math.exp(-self.dt / self.tau)

    def configure(self):
        if self.compiled and self.n:
            from plateflow.blocks import jit

            self._kernel, self._f64c = jit.entry(_lowpass_kernel, jit.void(jit.F1, jit.F1, jit.f, jit.F1)), jit.f64c
            self.output = self._output_compiled

    def reset(self):
        self.y = np.zeros(self.n) if self.n else 0.0

    def output(self, u):
        y = self.y + self._a * (u - self.y)
        self.y = y
        return y

    def _output_compiled(self, u):
        y = np.empty(self.n)
        self._kernel(self._f64c(u), self._f64c(self.y), self._a, y)
        self.y = y
        return y
