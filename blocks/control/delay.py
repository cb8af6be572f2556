"""Pure delay of a whole number of ticks (a sensor latency, or a block that breaks a loop)."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register


@register("delay")
class Delay(Block):
    """y[n] = u[n - ticks]  (z^-ticks), y = initial before the first sample arrives.

    With ticks >= 1 the output depends on state only (no feedthrough), so a delay closes a
    feedback loop; ticks = 0 is a direct wire (y[n] = u[n]), which feeds through and does not.
    """

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("shape", "ints", [], "shape of the signal ([] for a scalar)", lo=1, hi=MAX_ELEMENTS),
        Param("ticks", "int", 1, "delay in ticks of this block's period (0: y = u, feeds through)", lo=0, hi=MAX_ELEMENTS),
        Param("initial", "float", 0.0, "every element's output before the first sample arrives"),
    )
    # a shift register, oldest first: the state layout does not move from tick to tick, so the
    # linearisation sees the delay as the LTI z^-ticks it is (a ring buffer's head would not)
    state = (State("buffer", "buffer_shape", "*"),)
    feedthrough = {"y": ()}

    def setup(self):
        self.buffer_shape = [self.ticks] + list(self.shape)
        self._scalar = not self.shape
        if self.ticks == 0:
            self.feedthrough = {"y": ("u",)}
            self.state = ()
            self.output = self._wire
            self.update = None

    def _wire(self, u):
        return float(u) if self._scalar else np.array(u, dtype=float)

    def reset(self):
        self.buffer = np.full(self.buffer_shape, self.initial)  # (0, ...) when ticks = 0

    def output(self):
        y = self.buffer[0]
        return float(y) if self._scalar else y.copy()

    def update(self, u):
        b = self.buffer
        b[:-1] = b[1:]
        b[-1] = u
