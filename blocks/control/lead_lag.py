"""A lead or lag compensator, C(s) = k (s / wz + 1) / (s / wp + 1), as a discretised transfer function."""

import math

from plateflow.blocks.core import MAX_ELEMENTS, Param, register

from .transfer_function import TransferFunction


@register("lead_lag")
class LeadLag(TransferFunction):
    """y = C u per element, C(s) = gain (s / wz + 1) / (s / wp + 1), wz = 2 pi zero, wp = 2 pi pole (Hz).

    zero < pole is a lead (phase up to asin((pole - zero) / (pole + zero)) at the centre
    sqrt(zero pole) Hz, gain x pole / zero at high frequency), zero > pole a lag. The DC gain is
    `gain`. Discretised as transfer_function does (python-control's sample_system); `tustin`,
    the default, is prewarped at the centre, where the discrete C equals C(j w) exactly.
    """

    params = (
        Param("zero", "float", 1.0, "the zero's frequency (Hz)", lo=0.0, open_lo=True),
        Param("pole", "float", 10.0, "the pole's frequency (Hz)", lo=0.0, open_lo=True),
        Param("gain", "float", 1.0, "the DC gain (unit of y per unit of u)"),
        Param("method", "str", "tustin", "discretisation (python-control's sample_system; tustin prewarped at "
              "the centre frequency)", choices=("zoh", "tustin", "matched")),
        Param("n", "int", 0, "number of elements, each filtered alike (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("unit", "unit", "*", "unit of u and y (* accepts any)"),
    )

    def setup(self):
        wz, wp = 2.0 * math.pi * self.zero, 2.0 * math.pi * self.pole
        self.num, self.den, self.domain = [self.gain / wz, self.gain], [1.0 / wp, 1.0], "s"
        self.centre = math.sqrt(self.zero * self.pole)
        self.prewarp = self.centre if self.method == "tustin" and 2.0 * math.pi * self.centre * self.dt < math.pi else 0.0
        super().setup()
