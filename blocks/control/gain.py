"""Constant gain."""

from ..core import MAX_ELEMENTS, Block, Param, Port, register


@register("gain")
class Gain(Block):
    """y = k u   (unit of u, scaled)."""

    inputs = (Port("u", "shape", "*"),)
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("shape", "ints", [], "shape of the signal ([] for a scalar)", lo=1, hi=MAX_ELEMENTS),
        Param("k", "float", 1.0, "gain"),
    )

    def output(self, u):
        return self.k * u
