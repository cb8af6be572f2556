"""A SISO transfer function, num(s)/den(s) discretised at the block's period or num(z)/den(z)."""

import math

import numpy as np

from plateflow.blocks.core import MAX_ELEMENTS, Block, Param, Port, State, register

MAX_ORDER = 20  # the highest order a transfer function block takes (a higher one is ill-conditioned as polynomials)


def _tf_update(A, B, x, u, xn):
    """TransferFunction.update, compiled (numba): xn[:, j] = A x[:, j] + B u_j for each element j."""
    n, m = A.shape[0], x.shape[1]
    if u.shape[0] != m:
        raise ValueError("u has another number of elements than the transfer function")
    for j in range(m):
        for i in range(n):
            acc = B[i] * u[j]
            for k in range(n):
                acc += A[i, k] * x[k, j]
            xn[i, j] = acc


@register("transfer_function")
class TransferFunction(Block):
    """y = G(z) u per element, G given as polynomial coefficients, highest power first.

    `domain: s`: G(s) = num(s) / den(s) discretised at the block's period dt by python-control's
    `sample_system`: `method: zoh` (exact under a zero-order hold), `tustin` (s = (2/dt)(z-1)/(z+1);
    with `prewarp` f0 > 0 Hz, s = (w0 / tan(w0 dt / 2)) (z-1)/(z+1), w0 = 2 pi f0, so that G(z) equals
    G(s) exactly at f0: a notch's centre stays put) or `matched` (poles and zeros mapped by
    z = e^(s dt), the gain matched at DC). `domain: z`: num(z) / den(z) as given.

    Realised as x+ = A x + B u, y = C x + D u (controllable canonical form); a G(z) with D = 0
    (num of lower degree than den) reads only its state and closes feedback loops, else y
    depends on this tick's u. With `n` > 0 the same filter runs on each of n elements.
    Order at most MAX_ORDER; a non-proper G or a zero leading den coefficient is a load error.
    """

    inputs = (Port("u", "shape", "$unit"),)
    outputs = (Port("y", "shape", "$unit"),)
    params = (
        Param("num", "vector", [1.0], "numerator coefficients, highest power first"),
        Param("den", "vector", [1.0, 1.0], "denominator coefficients, highest power first"),
        Param("domain", "str", "s", "s: continuous, discretised at the block's period; z: discrete as given",
              choices=("s", "z")),
        Param("method", "str", "zoh", "discretisation of a G(s) (python-control's sample_system)",
              choices=("zoh", "tustin", "matched")),
        Param("prewarp", "float", 0.0, "tustin: the frequency where G(z) = G(s) exactly (Hz; 0: none)", lo=0.0),
        Param("n", "int", 0, "number of elements, each filtered alike (0: a scalar)", lo=0, hi=MAX_ELEMENTS),
        Param("unit", "unit", "*", "unit of u and y (* accepts any)"),
    )
    state = (State("x", ("order", "width"), "*"),)
    feedthrough = {"y": ()}

    def setup(self):
        num, den = np.atleast_1d(np.asarray(self.num, float)), np.atleast_1d(np.asarray(self.den, float))
        if den.size == 0 or den[0] == 0.0 or num.size == 0:
            raise ValueError("den needs a non-zero leading coefficient, and num at least one coefficient")
        if den.size - 1 > MAX_ORDER:
            raise ValueError(f"order {den.size - 1}: more than the {MAX_ORDER} a transfer function block takes")
        num = np.trim_zeros(num, "f") if num.any() else np.zeros(1)
        if num.size > den.size:
            raise ValueError(f"num of degree {num.size - 1} over den of degree {den.size - 1}: not proper")
        if self.prewarp and (self.domain != "s" or self.method != "tustin"):
            raise ValueError("prewarp goes with domain: s and method: tustin")
        if self.prewarp and not 2.0 * math.pi * self.prewarp * self.dt < math.pi:
            raise ValueError(f"prewarp {self.prewarp:g} Hz: at or above the Nyquist frequency {0.5 / self.dt:g} Hz")
        if self.domain == "s":
            import control

            kw = {"prewarp_frequency": 2.0 * math.pi * self.prewarp} if self.prewarp else {}
            Gz = control.sample_system(control.tf(num, den), self.dt, self.method, **kw)
            num, den = np.asarray(Gz.num[0][0], float), np.asarray(Gz.den[0][0], float)
        self.numd, self.dend = num / den[0], den / den[0]  # G(z), den monic
        self._A, self._B, self._C, self._D = self._realise(self.numd, self.dend)
        self.order = self._A.shape[0]
        self.width = max(self.n, 1)
        self.shape = [self.n] if self.n else []
        if self._D != 0.0:
            self.feedthrough = {"y": ("u",)}
            self.output = self._output_direct
        if not self.order:  # a static gain: no state
            self.update = None

    @staticmethod
    def _realise(num, den):
        """Controllable canonical form of num(z)/den(z), den monic of degree r: A's first row
        -den[1:], ones below the diagonal; B = e_1; D = num_0 (num padded to degree r);
        C = num[1:] - D den[1:]."""
        r = den.size - 1
        b = np.concatenate([np.zeros(r + 1 - num.size), num])
        A, B = np.zeros((r, r)), np.zeros(r)
        if r:
            A[0, :] = -den[1:]
            A[1:, :-1] = np.eye(r - 1)
            B[0] = 1.0
        D = float(b[0])
        C = b[1:] - D * den[1:]
        return A, B, C, D

    def configure(self):
        if self.compiled and self.order:
            from plateflow.blocks import jit

            self._kernel = jit.entry(_tf_update, jit.void(jit.F2, jit.F1, jit.F2, jit.F1, jit.F2))
            self._f64c = jit.f64c
            self.update = self._update_compiled

    def reset(self):
        self.x = np.zeros((self.order, self.width))

    def output(self):
        return self._shaped(self._C @ self.x)

    def _output_direct(self, u):
        return self._shaped(self._C @ self.x + self._D * np.atleast_1d(u))

    def _shaped(self, y):
        """y per element, or the scalar of a block with n = 0."""
        return float(y[0]) if not self.n else y

    def update(self, u):
        self.x = self._A @ self.x + np.outer(self._B, np.atleast_1d(u))

    def _update_compiled(self, u):
        x = np.empty((self.order, self.width))  # new each tick: a reader may keep the last state
        self._kernel(self._A, self._B, self.x, self._f64c(np.atleast_1d(u)), x)
        self.x = x
