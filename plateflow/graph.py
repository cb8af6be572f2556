"""A compiled graph: step(inputs) -> outputs at the base rate, reset(), resolved parameters.

Graph inputs. step() takes a dict of some or all graph inputs (numpy arrays or lists of the
declared shape, floats for scalars). An input that is absent holds its last value (at first its
declared default, else zeros). A value with a NaN or inf (a vector: or whose sum passes 1e308)
is rejected: the input holds its last finite value and `rejected[name]` counts it, so one bad
sample never poisons the state of a PID or a filter. A value of the wrong shape raises ValueError (a programming error).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from .codegen import generate
from .compile import Scheduled, load_scheduled


def _outputs_of(outs: list, S: list):
    """A function returning the graph outputs {name: value} from the slots S, generated once:
    a dict display, cheaper a tick than a comprehension over `outs` (name, slot, index)."""
    items = ", ".join(f"{name!r}: S[{j}]" + ("" if i is None else f"[{i}]") for name, j, i in outs)
    env = {"S": S}
    exec(f"def outputs(S=S):\n    return {{{items}}}\n", env)
    return env["outputs"]


class Graph:
    def __init__(self, sched: Scheduled, compiled: bool = False):
        self.sched = sched
        self.file = sched.flat.file
        self.name = sched.flat.name
        self.rate = sched.flat.rate
        self.dt = 1.0 / self.rate
        self.blocks = {b.name: b for b in sched.blocks}
        self.order = [b.name for b in sched.blocks]
        self.params: dict[str, Any] = dict(sched.params)
        self.input_specs = sched.flat.inputs
        self.output_specs = sched.flat.outputs
        for b in sched.blocks:
            b.compiled = compiled
            b.configure()
        self._S: list = [None] * len(sched.signals)
        self.phases, self.source = generate(sched, self._S)  # phases[k % period]() is base tick k
        self._tick0 = self.phases[0] if sched.period == 1 else None
        self._outs = [(name, w.signal.slot, w.index) for name, w in sched.outputs.items()]
        self._outputs = _outputs_of(self._outs, self._S)
        self.rejected = {name: 0 for name in self.input_specs}
        self._setters = {name: self._setter(name) for name in self.input_specs}
        self.reset()

    # --- running --------------------------------------------------------------------------
    def reset(self) -> None:
        """Every block to its initial state, inputs to their defaults, the tick count to 0."""
        for b in self.sched.blocks:
            b.reset()
        for name, io in self.input_specs.items():
            default = np.zeros(io.shape) if io.default is None else np.array(io.default, dtype=float)
            self._S[self.sched.signals[name].slot] = float(default) if io.shape == () else default
        for name in self.rejected:
            self.rejected[name] = 0
        self.k = 0

    def step(self, inputs: dict | None = None) -> dict:
        """One base tick: set the given inputs, run this tick's phase, return the graph outputs."""
        if inputs:
            setters = self._setters
            try:
                for name, value in inputs.items():
                    setters[name](value)
            except KeyError:
                if name not in setters:
                    raise KeyError(f"{name!r} is not an input of {self.name} (inputs: {', '.join(setters)})") from None
                raise
        self.tick()
        return self._outputs()

    def tick(self) -> None:
        """One base tick on the inputs as they are (the runner's hot path)."""
        if self._tick0 is not None:
            self._tick0()
        else:
            self.phases[self.k % self.sched.period]()
        self.k += 1

    def _setter(self, name):
        io = self.input_specs[name]
        slot = self.sched.signals[name].slot
        S, shape, rejected = self._S, io.shape, self.rejected
        isfinite = math.isfinite

        if shape == ():
            def set_scalar(value):
                v = float(value)
                if isfinite(v):
                    S[slot] = v
                else:
                    rejected[name] += 1
            return set_scalar

        ndarray, float64 = np.ndarray, np.dtype(np.float64)
        one_d = len(shape) == 1

        def set_array(value):
            if type(value) is ndarray and value.dtype is float64 and value.shape == shape:  # the usual case
                v = value.copy()
            else:
                v = np.array(value, dtype=float)
                if v.shape != shape:
                    raise ValueError(f"input {name}: shape {list(v.shape)}, expected {list(shape)}")
            # a NaN or an inf makes the sum one (so does a sum past 1e308): on a vector cheaper than isfinite()
            if isfinite(sum(v.tolist())) if one_d else bool(np.isfinite(v).all()):
                S[slot] = v
            else:
                rejected[name] += 1
        return set_array

    def input_setter(self, name: str):
        """The setter step() uses for input `name` (for loops that feed inputs every tick)."""
        return self._setters[name]

    # --- reading ------------------------------------------------------------------------------
    def reader(self, name: str):
        """A callable returning the current value of a signal or graph output by dotted name."""
        S = self._S
        for out, j, i in self._outs:
            if out == name:
                return (lambda: S[j]) if i is None else (lambda: S[j][i])
        port = self.sched.ports.get(name)
        if port is not None:  # a subsystem port reads the signal that feeds it
            j, i = port.signal.slot, port.index
            return (lambda: S[j]) if i is None else (lambda: S[j][i])
        sig = self.sched.signals.get(name)
        if sig is None:
            raise KeyError(f"no signal {name!r} in {self.name} (signals: {', '.join(self.sched.signals)})")
        j = sig.slot
        return lambda: S[j]

    def slot(self, name: str) -> tuple[list, int, int | None]:
        """(the signal store, the slot, the element or None) where a signal's value lives:
        store[slot] (its element `index`) is the current value, for code that reads it every tick."""
        w = self.sched.outputs.get(name) or self.sched.ports.get(name)
        if w is not None:
            return self._S, w.signal.slot, w.index
        sig = self.sched.signals.get(name)
        if sig is None:
            raise KeyError(f"no signal {name!r} in {self.name} (signals: {', '.join(self.sched.signals)})")
        return self._S, sig.slot, None

    def shape(self, name: str) -> tuple:
        """Shape of a signal or graph output."""
        w = self.sched.outputs.get(name) or self.sched.ports.get(name)
        if w is not None:
            return w.signal.shape if w.index is None else ()
        return self.sched.signals[name].shape

    def unit(self, name: str) -> tuple | None:
        """Units of a signal or graph output, one per element (None where unresolved)."""
        w = self.sched.outputs.get(name) or self.sched.ports.get(name)
        sig = w.signal if w is not None else self.sched.signals[name]
        if w is not None and w.index is not None:
            return (sig.unit[w.index],) if sig.unit else None
        return sig.unit

    @property
    def signal_names(self) -> list[str]:
        return list(self.sched.signals)

    def read(self, name: str):
        """The current value of a signal by its dotted name (`pid_x.u`, or a graph input)."""
        sig = self.sched.signals.get(name)
        if sig is None:
            raise KeyError(f"no signal {name!r} in {self.name}")
        return self._S[sig.slot]

    def activate(self) -> None:
        """Every block's activate(), in execution order (opens devices and connections)."""
        for b in self.sched.blocks:
            b.activate()

    def deactivate(self) -> None:
        """Every block's deactivate(), in execution order; one failing does not stop the others."""
        for b in self.sched.blocks:
            try:
                b.deactivate()
            except Exception as e:  # a device that is gone must not keep the others from going safe
                logging.getLogger("plateflow").error("%s: deactivate failed: %s", b.name, e)

    def traffic(self) -> dict[str, dict]:
        """Messages in and out of the blocks that talk to the outside."""
        return {b.name: t for b in self.sched.blocks if (t := b.traffic())}

    def state(self) -> dict[str, dict]:
        """Snapshot of every block's declared state."""
        return {b.name: b.get_state() for b in self.sched.blocks if b.state}

    def set_state(self, snapshot: dict[str, dict]) -> None:
        for name, values in snapshot.items():
            self.blocks[name].set_state(values)


def load_graph(path: str | Path, overrides: dict[str, Any] | None = None, rate: float | None = None,
               compiled: bool = False) -> Graph:
    """Load, check and compile a YAML graph. overrides: {dotted parameter name: value}; rate: run
    the schedule at this base rate (every block's rate scales with it); compiled: blocks that
    have numba kernels run them (worth it for long runs: see blocks/jit.py).

    Raises plateflow.GraphError listing every problem (file:line: name: what is wrong).
    """
    return Graph(load_scheduled(path, overrides, rate), compiled)
