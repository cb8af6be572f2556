"""A biquad: one second-order section, in s (discretised prewarped at its natural frequency) or in z."""

import math

from plateflow.blocks.core import MAX_ELEMENTS, Param, register

from .transfer_function import TransferFunction


@register("biquad")
class Biquad(TransferFunction):
    """y = G u per element, one second-order section, coefficients highest power first:

    `domain: s`: G(s) = (b0 s^2 + b1 s + b2) / (a0 s^2 + a1 s + a2), discretised by Tustin
    prewarped at `f0` (Hz): by default the denominator's natural frequency sqrt(a2 / a0) / (2 pi),
    so that a resonance or a notch stays at its frequency (python-control's sample_system).
    `domain: z`: G(z) = (b0 z^2 + b1 z + b2) / (a0 z^2 + a1 z + a2), the digital biquad
    b0 + b1 z^-1 + b2 z^-2 over a0 + a1 z^-1 + a2 z^-2 as a filter design tool gives it
    (scipy.signal.iirfilter's b, a), run as given.
    """

    params = (
        Param("b", "vector", [0.0, 0.0, 1.0], "numerator b0, b1, b2 (highest power first)", size=3),
        Param("a", "vector", [1.0, 1.0, 1.0], "denominator a0, a1, a2 (highest power first; a0 not 0)", size=3),
        Param("domain", "str", "s", "s: continuous, discretised at the block's period; z: discrete as given",
              choices=("s", "z")),
        Param("f0", "float", 0.0, "domain s: Tustin's prewarping frequency (Hz; 0: the natural frequency "
              "sqrt(a2 / a0) / (2 pi), or none when the denominator has none below Nyquist)", lo=0.0),
        Param("n", "int", 0, "number of elements, each filtered alike (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("unit", "unit", "*", "unit of u and y (* accepts any)"),
    )

    def setup(self):
        a0, a1, a2 = (float(v) for v in self.a)
        if a0 == 0.0:
            raise ValueError("a0 (the leading denominator coefficient) is 0: not a second-order section")
        self.num, self.den = list(self.b), list(self.a)
        self.method, self.prewarp = "tustin", 0.0
        if self.domain == "s":
            f0 = self.f0
            if not f0 and a2 / a0 > 0.0:
                f0 = math.sqrt(a2 / a0) / (2.0 * math.pi)
                f0 = f0 if 2.0 * math.pi * f0 * self.dt < math.pi else 0.0  # above Nyquist: plain Tustin
            self.prewarp = f0
        elif self.f0:
            raise ValueError("f0 (the prewarping frequency) goes with domain: s")
        super().setup()
