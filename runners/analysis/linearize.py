"""Linear models of a YAML graph at an operating point, from the blocks' own code.

Method. A graph is a multi-rate discrete-time system: each block ticks at its own period and
the schedule repeats every hyperperiod H (the lcm of the blocks' periods; for the 30 Hz loop on
a 500 Hz plant H = 0.1 s, three controller ticks). Started at phase 0, where every block ticks,
one hyperperiod of the compiled graph is a map

    x+ = Phi(x, v),   w = Psi(x, v)

from x, the non-abstract declared state of every block stacked, and v, the samples over H of the
driven signals, to the new state and w, the samples over H of the measured signals. Its Jacobian
at the operating point, by central differences of the real code with steps
h_i = 1e-6 max(1, |x_i|), is the lifted LTI model (A, B, C, D) at sample time H: exact for a
periodic (multi-rate) loop, the ordinary discrete-time linearisation for a single-rate graph,
and, for linear blocks, their model to rounding. Abstract states (clocks, counters, ring
indices, the Kalman covariance) are held at their operating-point values; parameters a block
declares `stochastic` (camera noise, dropouts) are zero.

Signals. A driven signal `block.port` is replaced, at each tick of its block, by the sample of v
(its consumers see v, held between ticks like any output); a measured signal is sampled at each
tick of its block, as computed. Opening a loop at s is driving and measuring s.

Per block (runners.analysis.blockwise): for a single-rate graph, each block's own linear model
joined with python-control's interconnect along the YAML wires, a second route to the same model.

Frequency response. A periodic system answers a sine at w with w and its aliases shifted by
multiples of 2 pi / H. The fundamental, what a sine sweep measures, is
    H0(w) = (1 / P_w) e_w(w)^H G(e^{j w H}) e_v(w),   G(z) = C (zI - A)^-1 B + D,
with e(w) the phasors e^{j w t_i} at the P sample times t_i of each signal within H. For a
single-rate graph it is the ordinary transfer function.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import control
import numpy as np

from plateflow.blocks.core import Block
from plateflow.compile import load_scheduled
from plateflow.graph import Graph

FD_STEP = 1e-6


def _discover(path, overrides) -> dict:
    """The overrides that make a graph deterministic: every `stochastic` parameter at zero."""
    sched = load_scheduled(path, overrides)
    return {f"{b.name}.{p}": 0.0 for b in sched.blocks for p in b.stochastic}


MAX_SIM_S = 3600.0  # the longest simulation to an operating point


@dataclass
class OperatingPoint:
    path: str
    overrides: dict[str, Any]  # what the graph was loaded with (deterministic, scenario)
    state: dict  # Graph.state() at phase 0 of the schedule
    t: float  # s, time of the snapshot
    label: str


def operating_point(path: str | Path, op: str = "home", overrides: dict | None = None,
                    settle: float = 3.0) -> OperatingPoint:
    """`home`: reference generators held at their centre, the loop run `settle` s from its
    initial state (plate level, ball at rest) so that filters and covariances settle.
    `sim:T`: the graph as configured (its scenario), run T s. Noise and dropouts off; the time
    is rounded up to a whole hyperperiod."""
    over = dict(overrides or {})
    if op == "home":
        sched = load_scheduled(path, over)
        over = {**{f"{b.name}.kind": "hold" for b in sched.blocks if b.type_name == "reference"}, **over}
        seconds = settle
    else:
        try:
            seconds = float(op[4:]) if op.startswith("sim:") else math.nan
        except ValueError:
            seconds = math.nan
        if not 0 <= seconds <= MAX_SIM_S:
            raise ValueError(f"operating point: expected home or sim:T (T in s, 0 to {MAX_SIM_S:g}), got {op!r}")
    over = {**_discover(path, over), **over}
    g = Graph(load_scheduled(path, over))
    period = len(g.phases)
    ticks = -(-round(seconds * g.rate) // period) * period
    for _ in range(ticks):
        g.tick()
    return OperatingPoint(str(path), over, g.state(), ticks * g.dt, op if op == "home" else f"sim:{ticks * g.dt:g}")


class Probe:
    """A compiled copy of the graph whose chosen block outputs can be replaced, offset or read.

    mode per signal: "drive" (consumers see the given samples), "add" (they see computed +
    samples), "measure" (read only). Samples are indexed by the block's tick count since reset.
    """

    def __init__(self, op: OperatingPoint, signals: dict[str, str]):
        sched = load_scheduled(op.path, op.overrides)
        self.op = op
        self.blocks = {b.name: b for b in sched.blocks}
        self.sig = {}
        for name, mode in signals.items():
            whole, element = split_element(name)
            blk, _, port = whole.rpartition(".")
            b = self.blocks.get(blk)
            names = [p.name for p in b.outputs] if b is not None else []
            if port not in names:
                raise ValueError(f"{whole}: not a block output of {op.path}")
            shape = b.shape_of(b.outputs[names.index(port)])
            size = int(np.prod(shape)) if shape else 1
            if element is not None and not (shape and element < size):
                raise ValueError(f"{name}: {whole} has {size} element{'s' if size > 1 else ''}" +
                                 (f" (0 to {size - 1})" if shape else ": a scalar, named without [k]"))
            self.sig[name] = _Tap(b, names.index(port), shape, mode, element)
        for tap in {id(t.block): t for t in self.sig.values()}.values():
            self._wrap(tap.block)
        self.graph = Graph(sched)
        self.period = len(self.graph.phases)
        self.every = dict(sched.every)

    def _wrap(self, b):
        taps = [t for t in self.sig.values() if t.block is b]
        orig = b.output

        def output(*u):
            out = orig(*u)
            multi = len(b.outputs) > 1
            vals = list(out) if multi else [out]
            for t in taps:
                vals[t.index] = t.apply(vals[t.index])
            return tuple(vals) if multi else vals[0]

        b.output = output

    def restore(self, x: np.ndarray | None = None, layout: list | None = None) -> None:
        """Every block to the operating point, then the non-abstract state from x."""
        self.graph.set_state(self.op.state)
        self.graph.k = 0
        if x is not None:
            for (bname, sname, sl, shape), b in ((entry, self.blocks[entry[0]]) for entry in layout):
                v = x[sl]
                setattr(b, sname, float(v[0]) if shape == () else v.reshape(shape).copy())
        for t in self.sig.values():
            t.reset()

    def state_layout(self) -> tuple[list, np.ndarray]:
        """[(block, state, slice, shape)] of the non-abstract states, and their values now."""
        layout, values, at = [], [], 0
        for name, b in self.blocks.items():
            for s in b.state:
                if s.abstract:
                    continue
                v = np.atleast_1d(np.asarray(getattr(b, s.name), dtype=float)).ravel()
                layout.append((name, s.name, slice(at, at + v.size), b.shape_of(s)))
                values.append(v)
                at += v.size
        return layout, (np.concatenate(values) if values else np.zeros(0))

    def inputs_now(self, name: str) -> list:
        """The values block `name`'s inputs hold now (its last tick's), in declared order."""
        read, wires = self.graph.read, self.graph.sched.wires
        out = []
        for p in self.blocks[name].inputs:
            w = wires[(name, p.name)]
            out.append(read(w.signal.name) if w.index is None else read(w.signal.name)[w.index])
        return out

    def run(self, ticks: int) -> None:
        phases, period, k0 = self.graph.phases, self.period, self.graph.k
        for k in range(ticks):
            phases[(k0 + k) % period]()
        self.graph.k = k0 + ticks


def split_element(signal: str) -> tuple[str, int | None]:
    """'ctl.ik.dq[3]' -> ('ctl.ik.dq', 3) (one element of a vector signal, flattened in C order);
    'ctl.pid_x.u' -> ('ctl.pid_x.u', None)."""
    m = re.fullmatch(r"(.+)\[(\d+)\]", signal)
    return (m.group(1), int(m.group(2))) if m else (signal, None)


class _Tap:
    """One block output, or one element of it (`element`: its index in the flattened output)."""

    def __init__(self, block, index, shape, mode, element=None):
        self.block, self.index, self.shape, self.mode, self.element = block, index, shape, mode, element
        self.size = 1 if element is not None or not shape else int(np.prod(shape))
        self.samples = None  # (n, size) drive or add values; None: nothing injected
        self.seen: list = []
        self.n = 0

    def reset(self):
        self.seen = []
        self.n = 0

    def apply(self, computed):
        c = np.array(computed, dtype=float).ravel()
        k = self.element
        self.seen.append(c if k is None else c[k:k + 1].copy())  # c[k] may be replaced below
        i = self.n
        self.n = i + 1
        if self.mode == "measure" or self.samples is None:
            return computed
        v = self.samples[min(i, len(self.samples) - 1)]
        if k is not None:  # the one element replaced (or offset), the others as computed
            c[k] = c[k] + v[0] if self.mode == "add" else v[0]
            return c.reshape(self.shape)
        if self.mode == "add":
            v = c + v
        return float(v[0]) if self.shape == () else v.reshape(self.shape).copy()


@dataclass
class Lifted:
    """The lifted model of the module docstring, with what python-control needs."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float  # the hyperperiod H (s)
    drive: list[str]
    measure: list[str]
    times: dict[str, np.ndarray]  # sample times within H of each signal (s)
    sizes: dict[str, int]
    saturated: list[tuple[str, str]]
    op: OperatingPoint
    states: list[str]

    def closed(self) -> np.ndarray:
        """The state map with the loop closed at the signals it was cut at (drive = measure): the
        drive takes the measured values, v = w = C x + D v, so A + B (I - D)^-1 C over H."""
        if self.drive != self.measure:
            raise ValueError("a model closes only where it was cut: drive and measure the same signals")
        if not self.B.size:
            return self.A
        return self.A + self.B @ np.linalg.solve(np.eye(self.D.shape[0]) - self.D, self.C)

    def split(self, first: str) -> tuple["Lifted", "Lifted"]:
        """Two models of the same linearisation: to the measured signal `first` (it leads the
        measured list), and to the others (their rows of C and D)."""
        if self.measure[0] != first:
            raise ValueError(f"{first} is not the first measured signal")
        n = len(self.times[first]) * self.sizes[first]
        cut = replace(self, C=self.C[:n], D=self.D[:n], measure=[first])
        rest = replace(self, C=self.C[n:], D=self.D[n:], measure=self.measure[1:])
        return cut, rest

    @property
    def ss(self) -> control.StateSpace:
        """The lifted model as a python-control system; `s[i]@j` is element i of signal s at its
        j-th sample within the hyperperiod (python-control reserves '.': names read ctl/pid_x/u)."""
        ins = [f"{pc_name(s)}[{i}]@{j}" for s in self.drive for j in range(len(self.times[s]))
               for i in range(self.sizes[s])]
        outs = [f"{pc_name(s)}[{i}]@{j}" for s in self.measure for j in range(len(self.times[s]))
                for i in range(self.sizes[s])]
        return control.ss(self.A, self.B, self.C, self.D, self.dt, inputs=ins, outputs=outs,
                          states=[pc_name(x) for x in self.states])

    @property
    def single_rate(self) -> bool:
        return all(len(self.times[s]) == 1 for s in self.drive + self.measure)

    def lti(self) -> control.StateSpace:
        """For single-rate signals: the ordinary discrete-time system at the signal rate, with
        the YAML signal names (element i of s named s[i])."""
        if not self.single_rate:
            raise ValueError("the signals tick more than once per hyperperiod: use the fundamental response")
        ins = [f"{pc_name(s)}[{i}]" for s in self.drive for i in range(self.sizes[s])]
        outs = [f"{pc_name(s)}[{i}]" for s in self.measure for i in range(self.sizes[s])]
        return control.ss(self.A, self.B, self.C, self.D, self.dt, inputs=ins, outputs=outs,
                          states=[pc_name(x) for x in self.states])

    def response(self, omega: np.ndarray) -> np.ndarray:
        """Fundamental frequency response H0(w), shape (measured elements, driven elements, len(omega)):
        H0 = Ew^H (D + C (zI - A)^-1 B) Ev at z = e^{jwH}, where Ev, Ew hold the phasors e^{jwt}
        of each signal's sample times t within H (Ew averaged over a signal's samples)."""
        omega = np.atleast_1d(np.asarray(omega, float))
        n = self.A.shape[0]
        cols = sum(self.sizes[s] for s in self.drive)
        out = np.zeros((omega.size, sum(self.sizes[s] for s in self.measure), cols), complex)
        diag = np.arange(n)
        for at in range(0, omega.size, 128):  # 128 frequencies at a time bound the (K, n, n) work arrays
            w = omega[at:at + 128]
            G = self._measured(self.D, w)
            if n:
                zI_A = np.broadcast_to(-self.A, (w.size, n, n)).astype(complex)
                zI_A[:, diag, diag] += np.exp(1j * w * self.dt)[:, None]
                G += self._measured(self.C, w) @ np.linalg.solve(zI_A, np.broadcast_to(self.B, (w.size,) + self.B.shape))
            out[at:at + w.size] = self._driven(G, w)
        return np.moveaxis(out, 0, -1)

    def _measured(self, M: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Ew^H M, shape (len(w), measured elements, M's columns): M's rows, one per sample of each
        measured element, averaged over the samples j with the phasors e^{-jwt_j}."""
        parts, at = [], 0
        for s in self.measure:
            t, size = self.times[s], self.sizes[s]
            ph = np.exp(-1j * w[:, None] * t[None, :]) / len(t)
            parts.append(np.einsum("kt,tic->kic", ph, M[at:at + len(t) * size].reshape(len(t), size, -1)))
            at += len(t) * size
        return np.concatenate(parts, axis=1) if parts else np.zeros((w.size, 0, M.shape[1]), complex)

    def _driven(self, G: np.ndarray, w: np.ndarray) -> np.ndarray:
        """G Ev: G's columns, one per sample of each driven element, summed over the samples j
        with the phasors e^{jwt_j}."""
        parts, at = [], 0
        for s in self.drive:
            t, size = self.times[s], self.sizes[s]
            ph = np.exp(1j * w[:, None] * t[None, :])
            parts.append(np.einsum("kt,krti->kri", ph, G[:, :, at:at + len(t) * size].reshape(len(w), -1, len(t), size)))
            at += len(t) * size
        return np.concatenate(parts, axis=2) if parts else np.zeros(G.shape[:2] + (0,), complex)


def pc_name(signal: str) -> str:
    """A YAML signal name as python-control allows it ('.' is reserved there): ctl/pid_x/u."""
    return signal.replace(".", "/")


def linearize(op: OperatingPoint, drive: list[str] = (), measure: list[str] = ()) -> Lifted:
    """The lifted model of `op`'s graph from the driven to the measured signals (block.port)."""
    drive, measure = list(drive), list(measure)
    probe = Probe(op, {**{s: "measure" for s in measure}, **{s: "drive" for s in drive}})
    P = probe.period
    dt_base = probe.graph.dt
    times = {s: np.arange(0, P, probe.every[s.rpartition(".")[0]]) * dt_base for s in drive + measure}
    sizes = {s: probe.sig[s].size for s in drive + measure}

    # nominal hyperperiod: what the driven signals would have been, and the active limits
    probe.restore()
    layout, x0 = probe.state_layout()
    probe.run(1)
    saturated = []
    for name, b in probe.blocks.items():
        if type(b).saturation is not Block.saturation:
            why = b.saturation(*probe.inputs_now(name))
            if why:
                saturated.append((name, why))
    probe.run(P - 1)
    v0 = np.concatenate([np.concatenate(probe.sig[s].seen[: len(times[s])]) for s in drive]) if drive else np.zeros(0)

    def evaluate(x, v):
        probe.restore(x, layout)
        at = 0
        for s in drive:
            m = len(times[s]) * sizes[s]
            probe.sig[s].samples = v[at:at + m].reshape(len(times[s]), sizes[s])
            at += m
        probe.run(P)
        _, xn = probe.state_layout()
        w = [np.concatenate(probe.sig[s].seen[: len(times[s])]) for s in measure]
        return xn, (np.concatenate(w) if w else np.zeros(0))

    nx_, nv = x0.size, v0.size
    nw = sum(len(times[s]) * sizes[s] for s in measure)
    A, B = np.zeros((nx_, nx_)), np.zeros((nx_, nv))
    C, D = np.zeros((nw, nx_)), np.zeros((nw, nv))
    for i in range(nx_):
        h = FD_STEP * max(1.0, abs(x0[i]))
        e = np.zeros(nx_)
        e[i] = h
        xp, wp = evaluate(x0 + e, v0)
        xm, wm = evaluate(x0 - e, v0)
        A[:, i], C[:, i] = (xp - xm) / (2 * h), (wp - wm) / (2 * h)
    for i in range(nv):
        h = FD_STEP * max(1.0, abs(v0[i]))
        e = np.zeros(nv)
        e[i] = h
        xp, wp = evaluate(x0, v0 + e)
        xm, wm = evaluate(x0, v0 - e)
        B[:, i], D[:, i] = (xp - xm) / (2 * h), (wp - wm) / (2 * h)
    for s in drive:
        probe.sig[s].samples = None
    states = [f"{b}.{s}[{i}]" for b, s, sl, _ in layout for i in range(sl.stop - sl.start)]
    return Lifted(A, B, C, D, P * dt_base, drive, measure, times, sizes, saturated, op, states)
