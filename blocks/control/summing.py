"""Weighted sum of two signals of one shape (a summing junction)."""

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, register


@register("sum")
class Sum(Block):
    """y = ka a + kb b   (the unit of a and b; ka = 1, kb = -1 is a comparator)."""

    pure = True

    inputs = (Port("a", "shape", "*"), Port("b", "shape", "*"))
    outputs = (Port("y", "shape", "*"),)
    params = (
        Param("shape", "ints", [], "shape of the signals ([] for a scalar)", lo=1, hi=MAX_ELEMENTS),
        Param("ka", "float", 1.0, "weight of a"),
        Param("kb", "float", 1.0, "weight of b"),
    )

    def output(self, a, b):
        return self.ka * a + self.kb * b
