"""SPEC.md stage 7: first-order low-pass per element, exact under a zero-order hold."""

import math

import numpy as np

from .core import Block, Param, Port, State, register


@register("lowpass")
class LowPass(Block):
    """y <- y + a (u - y),  a = 1 - exp(-dt / tau): the ZOH discretisation of 1 / (tau s + 1).

    The state is updated first and y is this tick's value (direct feedthrough).
    """

    inputs = (Port("u", ("n",), "*"),)
    outputs = (Port("y", ("n",), "*"),)
    params = (
        Param("n", "int", 6, "number of elements", lo=1),
        Param("tau", "float", 0.05, "time constant (s)", lo=0.0, open_lo=True),
    )
    state = (State("y", ("n",), "*"),)

    def setup(self):
        self._a = 1.0 - math.exp(-self.dt / self.tau)

    def reset(self):
        self.y = np.zeros(self.n)

    def output(self, u):
        y = self.y + self._a * (u - self.y)
        self.y = y
        return y
