"""A notch: a second-order band-stop at a centre frequency, of a width and a depth, as a discretised transfer function."""

import math

from plateflow.blocks.core import MAX_ELEMENTS, Param, register

from .transfer_function import TransferFunction


@register("notch")
class Notch(TransferFunction):
    """y = N u per element, N(s) = (s^2 + 2 d z w0 s + w0^2) / (s^2 + 2 z w0 s + w0^2), w0 = 2 pi f0,
    z = 1 / (2 Q): |N| = 1 far from f0 and `depth` (0: a full notch, 0.1: -20 dB) at f0; the
    band of width f0 / Q around it (Q = f0 / width, width in Hz).

    Discretised by Tustin prewarped at f0 (python-control's sample_system): the discrete N is as
    deep, at exactly f0, as N(s) is.
    """

    params = (
        Param("f0", "float", 10.0, "the centre frequency (Hz)", lo=0.0, open_lo=True),
        Param("q", "float", 2.0, "the quality factor Q = f0 / width (the -3 dB width of a full notch)", lo=0.0,
              open_lo=True),
        Param("depth", "float", 0.0, "the gain at f0 (0: a full notch; 1: none)", lo=0.0, hi=1.0),
        Param("n", "int", 0, "number of elements, each filtered alike (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("unit", "unit", "*", "unit of u and y (* accepts any)"),
    )

    def setup(self):
        w0, z = 2.0 * math.pi * self.f0, 1.0 / (2.0 * self.q)
        if not w0 * self.dt < math.pi:
            raise ValueError(f"f0 {self.f0:g} Hz: at or above the Nyquist frequency {0.5 / self.dt:g} Hz")
        self.num, self.den = [1.0, 2.0 * self.depth * z * w0, w0 * w0], [1.0, 2.0 * z * w0, w0 * w0]
        self.domain, self.method, self.prewarp = "s", "tustin", self.f0
        super().setup()
