"""Loop analysis at a named signal: margins, sensitivity, poles, bandwidth; and a sine sweep.

Loop transfer at signal s (an analysis point, as in Simulink): the loop is cut at s, the
lifted model from the injected s to what s would have been is linearised (runners.linearize),
and L = -(that response): the negative-feedback convention, so the real loop is 1 + L = 0 and
python-control's margins apply. For a single-rate loop L is a discrete-time python-control
system at the signal's rate; for a multi-rate loop it is the fundamental response of the
periodic model on a frequency grid (a python-control FRD), which is what a sine sweep measures.

Reported: gain margin (dB) at the phase crossover, phase margin (deg) at the gain crossover,
delay margin PM / w_gc (s), peak sensitivity Ms = max |1 / (1 + L)|, closed-loop bandwidth
(first frequency where |L / (1 + L)| falls 3 dB below its low-frequency value), the
closed-loop poles (from the monodromy of the closed loop, as continuous-time equivalents
s = ln(z) / H), and every block at a limit at the operating point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.optimize import brentq

from .linearize import Lifted, OperatingPoint, Probe, linearize

GRID = 1500  # frequency points for FRD loops


@dataclass
class LoopReport:
    signal: str
    op: str
    rate_hz: float  # the signal's sample rate
    L: control.LTI  # discrete-time system (single-rate) or FRD
    omega: np.ndarray  # rad/s, the grid of the FRD and the plots
    response: np.ndarray  # L(j omega) on the grid
    gm_db: float
    w_pc: float  # rad/s, phase crossover (where the gain margin is read)
    pm_deg: float
    w_gc: float  # rad/s, gain crossover (where the phase margin is read)
    delay_margin_s: float
    ms: float
    bandwidth_hz: float
    saturated: list = field(default_factory=list)
    lifted: Lifted | None = None
    also: Lifted | None = None  # loop_at's `also`: the model from the signal to another one

    def at(self, omega: float) -> complex:
        """L at omega (rad/s), from the linear model itself (no interpolation)."""
        if self.lifted.single_rate:
            return complex(np.asarray(self.L(np.exp(1j * omega * self.lifted.dt))).reshape(-1)[0])
        return complex(-self.lifted.response([omega])[0, 0, 0])

    def as_dict(self) -> dict:
        return {"signal": self.signal, "operating_point": self.op, "rate_hz": self.rate_hz,
                "gain_margin_db": self.gm_db, "phase_crossover_hz": self.w_pc / (2 * math.pi),
                "phase_margin_deg": self.pm_deg, "gain_crossover_hz": self.w_gc / (2 * math.pi),
                "delay_margin_s": self.delay_margin_s, "peak_sensitivity": self.ms,
                "bandwidth_hz": self.bandwidth_hz,
                "saturated": [{"block": b, "limit": why} for b, why in self.saturated]}


def _grid(rate_hz: float) -> np.ndarray:
    return np.logspace(-2, math.log10(math.pi * rate_hz * 0.999), GRID)


def loop_at(op: OperatingPoint, signal: str, also: str | None = None) -> LoopReport:
    """The loop transfer at `signal` (a scalar block output) and its figures. `also`: a signal
    measured in the same linearisation (report.also: the model from `signal` to it)."""
    also = also if also != signal else None
    lin = linearize(op, drive=[signal], measure=[signal] + ([also] if also else []))
    lin, extra = lin.split(signal) if also else (lin, None)
    if lin.sizes[signal] != 1:
        raise ValueError(f"{signal}: a loop is opened at a scalar signal or at one element of a vector "
                         f"(this one has {lin.sizes[signal]}: {signal}[0] to {signal}[{lin.sizes[signal] - 1}])")
    t = lin.times[signal]
    rate = 1.0 / (t[1] - t[0]) if len(t) > 1 else 1.0 / lin.dt
    omega = _grid(rate)
    if lin.single_rate:
        L = -lin.lti()
        resp = L(np.exp(1j * omega * lin.dt))
        resp = np.asarray(resp).reshape(-1)
    else:
        resp = -lin.response(omega)[0, 0]
        L = control.frd(resp, omega)
    report = LoopReport(signal, op.label, rate, L, omega, resp, math.inf, math.nan, math.inf, math.nan, math.nan,
                        math.nan, math.nan, lin.saturated, lin, extra)
    # python-control picks the crossovers on the grid; each is then solved on the model itself
    grid = L if isinstance(L, control.FrequencyResponseData) else control.frd(resp, omega)
    _, _, _, wpc, wgc, _ = control.stability_margins(grid)
    if np.isfinite(wgc):
        wgc = _refine(lambda w: abs(report.at(w)) - 1.0, omega, wgc)
        report.w_gc, report.pm_deg = wgc, 180.0 + math.degrees(np.angle(report.at(wgc)))
        report.pm_deg = (report.pm_deg + 180.0) % 360.0 - 180.0
    if np.isfinite(wpc):
        wpc = _refine(lambda w: report.at(w).imag, omega, wpc)
        report.w_pc, report.gm_db = wpc, -20 * math.log10(abs(report.at(wpc).real))
    T = resp / (1 + resp)
    low = abs(T[0])
    below = np.nonzero(np.abs(T) < low / math.sqrt(2))[0]
    bw = omega[below[0]] / (2 * math.pi) if below.size else float("nan")
    report.ms = _peak(lambda w: abs(1 / (1 + report.at(w))), omega, np.abs(1 / (1 + resp)))
    report.bandwidth_hz = bw
    if np.isfinite(report.w_gc):
        report.delay_margin_s = math.radians(report.pm_deg) / report.w_gc
    return report


def _peak(f, omega: np.ndarray, values: np.ndarray) -> float:
    """The maximum of f over frequency: the grid's largest value, refined on the model between
    its neighbours (a bounded scalar search), never below the grid's."""
    from scipy.optimize import minimize_scalar

    i = int(np.argmax(values))
    lo, hi = omega[max(i - 1, 0)], omega[min(i + 1, len(omega) - 1)]
    if hi <= lo:
        return float(values[i])
    best = minimize_scalar(lambda w: -f(w), bounds=(lo, hi), method="bounded", options={"xatol": 1e-12 * hi})
    return float(max(values[i], -best.fun))


def _refine(f, omega: np.ndarray, w0: float) -> float:
    """The root of f nearest w0, by Brent's method between the grid points that bracket it."""
    i = int(np.clip(np.searchsorted(omega, w0), 1, len(omega) - 1))
    for lo, hi in ((omega[i - 1], omega[i]), (omega[max(i - 2, 0)], omega[min(i + 1, len(omega) - 1)])):
        if f(lo) * f(hi) <= 0:
            return float(brentq(f, lo, hi, xtol=1e-13, rtol=1e-13))
    return float(w0)


@dataclass
class ClosedLoop:
    z: np.ndarray  # eigenvalues of the closed loop over one hyperperiod, neutral ones excluded
    H: float  # s
    neutral: list[str]  # the states that make up the |z| = 1 modes
    saturated: list

    @property
    def stable(self) -> bool:
        return bool(np.all(np.abs(self.z) < 1.0))


def closed_loop(op: OperatingPoint, tol: float = 1e-6, cut: Lifted | None = None) -> ClosedLoop:
    """Closed-loop poles over one hyperperiod. Modes on the unit circle (|z| = 1 within tol:
    states the loop neither moves nor sees, like joints held by the firmware or the ball's
    spin) are listed apart as neutral rather than called unstable. `cut`: a model of op already
    linearised with a loop cut open (loop_at's), closed again instead of linearising anew."""
    lin = cut if cut is not None else linearize(op)
    if not lin.A.size:
        return ClosedLoop(np.zeros(0), lin.dt, [], lin.saturated)
    z, V = np.linalg.eig(lin.closed() if cut is not None else lin.A)
    on = np.abs(np.abs(z) - 1.0) < tol
    neutral = []
    if on.any():  # the states with a share of at least 20 % in an orthonormal basis of those modes
        Q, _ = np.linalg.qr(V[:, on])
        share = np.linalg.norm(Q, axis=1)
        neutral = sorted(lin.states[i] for i in range(len(share)) if share[i] >= 0.2)
    return ClosedLoop(z[~on], lin.dt, neutral, lin.saturated)


def continuous_poles(z: np.ndarray, H: float) -> np.ndarray:
    """s = ln(z) / H for the poles off the origin (deadbeat modes have no continuous equivalent)."""
    z = z[np.abs(z) > 1e-9].astype(complex)
    s = np.log(z) / H
    return s[np.argsort(np.abs(s))]


def mimo_loop(op: OperatingPoint, signals: list[str], omega: np.ndarray) -> np.ndarray:
    """The loop transfer matrix L(j omega) cut at several scalar signals at once (fundamental)."""
    lin: Lifted = linearize(op, drive=signals, measure=signals)
    return -lin.response(omega)


class FrequencyError(ValueError):
    """A sweep frequency the signal's sampling cannot carry."""


@dataclass
class SweepPoint:
    f_hz: float  # the frequency measured: the requested one moved to fit whole samples in the window
    measured: complex  # L at f, from the nonlinear simulation
    predicted: complex  # L at f, from the linearisation
    requested_hz: float = math.nan


def settling_time(op: OperatingPoint, decades: float = 5.0) -> float:
    """Time for the slowest closed-loop mode to decay by e^decades (s), from its pole."""
    cl = closed_loop(op)
    s = continuous_poles(cl.z, cl.H)
    rate = -max(s.real) if s.size else math.inf
    return decades / rate if rate > 0 else math.inf


def sweep(op: OperatingPoint, signal: str, freqs_hz: list[float], amplitude: float,
          periods: int = 4, settle_s: float | None = None) -> list[SweepPoint]:
    """Inject amplitude sin(2 pi f t) into `signal` in the nonlinear simulation, from the
    operating point, and measure L(f) = -W / U: U, W the Fourier coefficients at f of the
    signal as injected (computed + sine) and as computed (what came back round the loop),
    over `periods` whole periods after a settling time (default: until the slowest closed-loop
    mode has decayed by e^5, at most 60 s; and at least two periods). f is moved to the nearest
    frequency with a whole number of samples in the window."""
    if settle_s is None:
        settle_s = min(60.0, settling_time(op))
    probe = Probe(op, {signal: "add"})
    tap = probe.sig[signal]
    if tap.shape != ():
        raise ValueError(f"{signal}: a sweep injects into a scalar signal")
    every = probe.every[signal.rpartition(".")[0]]
    Ts = every * probe.graph.dt
    for f in freqs_hz:
        if not f < 0.5 / Ts:
            raise FrequencyError(f"{f:g}: above the Nyquist frequency {0.5 / Ts:g} Hz of {signal} (sampled at "
                                 f"{1 / Ts:g} Hz): a sine there is an alias of a lower one")
    loop = loop_at(op, signal)
    points = []
    for asked in freqs_hz:
        n_meas = max(1, round(periods / (asked * Ts)))
        f = periods / (n_meas * Ts)
        n_settle = max(round(settle_s / Ts), round(2 / (f * Ts)))
        n = n_settle + n_meas
        t = np.arange(n) * Ts
        probe.restore()
        tap.samples = (amplitude * np.sin(2 * math.pi * f * t))[:, None]
        probe.run(n * every)
        w = np.array(tap.seen[:n])[:, 0]
        u = w + tap.samples[:, 0]
        ph = np.exp(-2j * math.pi * f * t[n_settle:])
        W, U = np.dot(w[n_settle:], ph), np.dot(u[n_settle:], ph)
        points.append(SweepPoint(f, -W / U, loop.at(2 * math.pi * f), asked))
    tap.samples = None
    return points
