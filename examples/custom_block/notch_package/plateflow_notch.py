"""A notch filter block of a lab's own (`lab_notch`: plateflow's library has a `notch` of its
own), shipped as a package that registers it through an entry point."""

import math

import numpy as np

import plateflow


@plateflow.register("lab_notch")
class Notch(plateflow.Block):
    """Second-order notch at f0 (Hz) with quality factor Q, per element:

        H(s) = (s^2 + w0^2) / (s^2 + (w0 / Q) s + w0^2)

    discretised by the bilinear transform pre-warped at w0, so the discrete filter has its zero
    exactly at f0 (|H| = 0 there) and unit gain at DC. Direct form II transposed; the output
    reads this tick's input.
    """

    inputs = (plateflow.Port("u", ("n",), "*", "signal"),)
    outputs = (plateflow.Port("y", ("n",), "*", "signal with f0 removed"),)
    params = (
        plateflow.Param("n", "int", 1, "number of elements", lo=1, hi=1024),
        plateflow.Param("f0", "float", 10.0, "notch frequency (Hz), below the Nyquist frequency", lo=0.0, open_lo=True),
        plateflow.Param("Q", "float", 2.0, "quality factor: f0 over the -3 dB width", lo=0.0, open_lo=True),
    )
    state = (plateflow.State("z", (2, "n"), "*"),)

    def setup(self):
        if self.f0 >= 0.5 / self.dt:
            raise ValueError(f"f0 = {self.f0} Hz is not below the Nyquist frequency {0.5 / self.dt:g} Hz")
        w0 = 2 * math.pi * self.f0
        K = w0 / math.tan(w0 * self.dt / 2)  # pre-warped bilinear: s = K (z - 1) / (z + 1)
        a0 = K * K + K * w0 / self.Q + w0 * w0
        self._b = np.array([K * K + w0 * w0, 2 * (w0 * w0 - K * K), K * K + w0 * w0]) / a0
        self._a = np.array([2 * (w0 * w0 - K * K), K * K - K * w0 / self.Q + w0 * w0]) / a0

    def reset(self):
        self.z = np.zeros((2, self.n))

    def output(self, u):
        (b0, b1, b2), (a1, a2) = self._b, self._a
        z = self.z
        y = b0 * u + z[0]
        self.z = np.array([b1 * u - a1 * y + z[1], b2 * u - a2 * y])
        return y
