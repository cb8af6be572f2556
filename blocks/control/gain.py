"""Constant gain."""

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, register


@register("gain")
class Gain(Block):
    """y = k u. y has the unit of u, or `unit` when k converts (rad per m/s^2 turns an
    acceleration into a tilt)."""

    pure = True

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "$unit"),)
    params = (
        Param("shape", "ints", [], "shape of the signal ([] for a scalar)", lo=1, hi=MAX_ELEMENTS),
        Param("k", "float", 1.0, "gain (the unit of y per unit of u)"),
        Param("unit", "unit", "*", "unit of y (* : the unit of u)"),
    )

    def output(self, u):
        return self.k * u
