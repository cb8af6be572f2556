"""Sample and hold: the input taken at the block's own ticks (a zero-order hold across rates), or on a trigger's rising edge."""

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register


@register("sample_hold")
class SampleHold(Block):
    """y = u at each of the block's ticks, held between them for the blocks that read it at any
    rate: a zero-order hold at the block's `rate` (a 30 Hz sampler on a 500 Hz signal).

    With `trigger: rising`, an input `trigger` too: y[k] = u[k] at the ticks where trigger rises
    through 0.5 (trigger[k] > 0.5 >= trigger[k-1]) and at the first tick, else y[k] = y[k-1]
    (Simulink's Sample and Hold on an event). Linearised, the plain hold is y = u; the triggered
    one holds (its output is a function of its state between edges).
    """

    params = (
        Param("n", "int", 0, "number of elements (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("trigger", "str", "none", "none: every tick of the block's rate; rising: on the trigger input's rising "
              "edge through 0.5", choices=("none", "rising")),
        Param("unit", "unit", "*", "unit of u and y (* accepts any)"),
    )
    inputs = (Port("u", "shape", "$unit"),)  # with trigger: rising, also `trigger` (setup)
    outputs = (Port("y", "shape", "$unit"),)
    feedthrough = {"y": ("u",)}

    def setup(self):
        self.shape = [self.n] if self.n else []
        if self.trigger == "none":
            self.state = ()
            self.output, self.update = self._sampled, None
        else:
            self.inputs = (Port("u", "shape", "$unit"), Port("trigger", (), "1", "samples u when it rises through 0.5"))
            self.feedthrough = {"y": ("u", "trigger")}
            self.state = (State("y", "shape", "*"), State("armed", (), "1", abstract=True))

    def reset(self):
        self.y = np.zeros(self.shape) if self.n else 0.0
        self.armed = -1.0  # -1: the first tick samples; 1: the trigger is at or below 0.5 (an edge may come); 0: above

    def _sampled(self, u):
        return u

    def _held(self, u, trigger):
        """What y is this tick: u on an edge (or the first tick), else the held value."""
        edge = self.armed < 0.0 or (self.armed > 0.0 and trigger > 0.5)
        return (np.array(u, float) if self.n else float(u)) if edge else self.y

    def output(self, u, trigger):
        return self._held(u, trigger)

    def update(self, u, trigger):
        self.y = self._held(u, trigger)
        self.armed = 1.0 if trigger <= 0.5 else 0.0
