"""docs/pipeline.md stage 1: tracking error in {P}."""

from plateflow.blocks.core import Block, Port, register

BALL_STATE_UNIT = ("m", "m", "m/s", "m/s")


@register("tracking_error")
class TrackingError(Block):
    """e_p = (x - x_r, y - y_r) in m; e_v = (xdot - xdot_r, ydot - ydot_r) in m/s.

    X and r are (x, y, xdot, ydot) in the plate frame {P}.
    """

    pure = True

    inputs = (Port("X", (4,), BALL_STATE_UNIT, "ball state"), Port("r", (4,), BALL_STATE_UNIT, "reference"))
    outputs = (Port("e_p", (2,), "m", "position error"), Port("e_v", (2,), "m/s", "velocity error"))

    def output(self, X, r):
        e = X - r
        return e[:2], e[2:]
