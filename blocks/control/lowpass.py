"""docs/pipeline.md stage 7: first-order low-pass per element, exact under a zero-order hold."""

import math

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register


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

    def reset(self):
        self.y = np.zeros(self.n) if self.n else 0.0

    def output(self, u):
        y = self.y + self._a * (u - self.y)
        self.y = y
        return y
