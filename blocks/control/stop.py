"""Stop the run when a condition holds, like Simulink's Stop Simulation block."""

from plateflow.blocks.core import Block, Param, Port, State, register


@register("stop")
class Stop(Block):
    """Ends the run at the tick where u is zero (`when: zero`) or nonzero (`when: nonzero`).

    The runner checks `stopped` after every tick, finishes that tick's log row and reports
    `message` with the time. A NaN counts as nonzero.
    """

    inputs = (Port("u", (), "*", "the watched scalar"),)
    params = (
        Param("when", "str", "zero", "stop when u is zero or nonzero", choices=("zero", "nonzero")),
        Param("message", "str", "stop condition met", "why the run ended, as reported"),
    )
    state = (State("stopped", (), "1", abstract=True),)
    can_stop = True

    def reset(self):
        self.stopped = 0.0

    def output(self, u):
        if (u == 0.0) == (self.when == "zero"):
            self.stopped = 1.0
