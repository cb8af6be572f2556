"""Pure delay of a whole number of ticks (a sensor latency, or a block that breaks a loop)."""

import numpy as np

from .core import Block, Param, Port, State, register


@register("delay")
class Delay(Block):
    """y[n] = u[n - ticks]  (z^-ticks), y = initial before the first sample arrives.

    The output depends on state only (no feedthrough), so a delay closes a feedback loop.
    """

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("shape", "ints", [], "shape of the signal ([] for a scalar)", lo=1),
        Param("ticks", "int", 1, "delay in ticks of this block's period", lo=1),
        Param("initial", "float", 0.0, "every element's output before the first sample arrives"),
    )
    state = (State("buffer", "buffer_shape", "*"), State("head", (), "1", abstract=True))
    feedthrough = {"y": ()}

    def setup(self):
        self.buffer_shape = [self.ticks] + list(self.shape)
        self._scalar = not self.shape

    def reset(self):
        self.buffer = np.full(self.buffer_shape, self.initial)
        self.head = 0

    def output(self):
        y = self.buffer[int(self.head)]
        return float(y) if self._scalar else y.copy()

    def update(self, u):
        h = int(self.head)
        self.buffer[h] = u
        self.head = (h + 1) % self.ticks
