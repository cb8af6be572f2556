"""The block contract: typed ports, validated parameters, declared state, a registry.

Discrete-time semantics. A block runs every `every` base ticks, with period dt = every / rate.
In a tick in which it runs, the compiled graph calls, in this order:

    y[n]   = output(u_ft[n])   in execution order; u_ft are the inputs named in `feedthrough`.
                               It reads the state x[n]; a block whose outputs are its updated
                               state (docs/pipeline.md's controller stages) commits x[n+1] here.
    x[n+1] = update(u[n])      after every output of the tick, with all inputs; only for blocks
                               that define it (plants, delays: outputs that depend on state only).

So x[n+1] = f(x[n], u[n]) and y[n] = g(x[n], u[n]) are whatever output() and update() do, and a
block's state is the attributes named in `state`: the framework reads, sets, snapshots and
restores them, which is all a numerical linearisation needs. Scalar ports (shape ()) carry Python
floats, vector and matrix ports numpy arrays. `output` returns the value of its single output,
a tuple for several, None for none. A value, once returned, is never mutated afterwards (blocks
return fresh arrays), so a consumer or a log may keep it.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

REGISTRY: dict[str, type[Block]] = {}  # YAML type name -> class, for every type imported so far
ORIGIN: dict[str, str] = {}  # YAML type name -> where it came from ("plateflow", "module x", ...)
TYPE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_origins: list[str] = []  # pushed by plateflow.registry while it imports a module of a known origin
MAX_ELEMENTS = 100_000  # the most elements a port, a state or a buffer may have (a limit, enforced at load)
# keys a graph file gives a block entry itself: no parameter may take one of these names
RESERVED_PARAMS = ("type", "include", "set", "every", "rate", "doc")


class RegistrationError(ValueError):
    """A block type that cannot be registered: a bad name, or a name another module already took."""


def register(type_name: str):
    """Class decorator: make a block available in YAML as `type: <type_name>`.

    A type name is taken once: a second class under the same name, from any module, is a
    RegistrationError that names both origins (importing the same module again is not), but
    for a new version of the same local file (the same `imports:` entry, edited: its module is
    named by its content), whose class replaces the old one's."""

    def deco(cls):
        from . import (
            BUILTIN,  # the built-in types' table, known before their modules are imported
        )

        if not TYPE_NAME.match(type_name):
            raise RegistrationError(f"block type name {type_name!r} is not an identifier")
        origin = _origins[-1] if _origins else f"module {cls.__module__}"
        taken = [p.name for p in cls.params if p.name in RESERVED_PARAMS]
        if taken:
            raise RegistrationError(f"block type {type_name!r} ({origin}): parameter name {taken[0]!r} is reserved "
                                    f"for the graph file ({', '.join(RESERVED_PARAMS)})")
        builtin = BUILTIN.get(type_name)
        if builtin is not None and cls.__module__ != f"{__package__}.{builtin}":
            raise RegistrationError(f"block type {type_name!r} registered twice: by plateflow "
                                    f"({__package__}.{builtin}) and by {origin}")
        old = REGISTRY.get(type_name)
        new_version = origin.startswith("file ") and ORIGIN.get(type_name) == origin
        if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__) \
                and not new_version:
            raise RegistrationError(f"block type {type_name!r} registered twice: by {ORIGIN[type_name]} "
                                    f"and by {origin}")
        cls.type_name = type_name
        REGISTRY[type_name] = cls
        ORIGIN[type_name] = "plateflow" if builtin is not None else origin
        return cls

    return deco


def shown(value, width: int = 60) -> str:
    """repr(value) cut to `width` characters, with the element count of a long list."""
    text = repr(value.tolist() if isinstance(value, np.ndarray) else value)
    if len(text) <= width:
        return text
    n = f" ({len(value)} elements)" if hasattr(value, "__len__") else ""
    return text[:width] + "..." + n


@dataclass(frozen=True)
class Port:
    """A port: name, shape (ints or names of int parameters, or the name of a shape parameter) and unit.

    unit is one string for every element, a tuple of per-element strings, or "*" for a generic
    port that takes the unit of what is connected to it (outputs "*" take the inputs' unit).
    """

    name: str
    shape: tuple = ()
    unit: Any = "1"
    doc: str = ""


@dataclass(frozen=True)
class Param:
    """A parameter with its type, default, allowed range and one-line doc.

    kind: "float", "int", "bool", "str", "unit" (a string, or one per element), "ints" (a list of
    integers), "vector" (floats, length `size`, or a scalar when `scalar_ok`) or "matrix". lo/hi bound every element; choices restricts a "str".
    """

    name: str
    kind: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    size: int | str | None = None
    scalar_ok: bool = False
    choices: tuple = ()
    open_lo: bool = False

    def validate(self, value, sizes: dict[str, int]):
        """The value converted to its type, or ValueError saying what was expected."""
        k = self.kind
        if k == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"expected true or false, got {shown(value)}")
            return value
        if k == "str":
            if not isinstance(value, str):
                raise ValueError(f"expected a string, got {shown(value)}")
            if self.choices and value not in self.choices:
                raise ValueError(f"expected one of {', '.join(self.choices)}, got {shown(value)}")
            return value
        if k == "unit":
            if isinstance(value, str) or (isinstance(value, list) and value and all(isinstance(u, str) for u in value)):
                return value if isinstance(value, str) else list(value)
            raise ValueError(f"expected a unit, or a list of one unit per element, got {shown(value)}")
        if k == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"expected an integer, got {shown(value)}")
            self._check_range(value)
            return value
        if k == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"expected a number, got {shown(value)}")
            value = float(value)
            self._check_range(value)
            return value
        if k == "ints":
            if not isinstance(value, list) or any(isinstance(x, bool) or not isinstance(x, int) for x in value):
                raise ValueError(f"expected a list of integers, got {shown(value)}")
            for x in value:
                self._check_range(x)
            return list(value)
        if k in ("vector", "matrix"):
            if self.scalar_ok and isinstance(value, (int, float)) and not isinstance(value, bool):
                value = float(value)
                self._check_range(value)
                return value
            try:
                arr = np.array(value, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"expected a list of numbers, got {shown(value)}") from None
            want = sizes.get(self.size, self.size) if isinstance(self.size, str) else self.size
            if k == "vector":
                if arr.ndim != 1 or (want is not None and arr.shape[0] != want):
                    raise ValueError(f"expected {want if want is not None else 'a list of'} numbers"
                                     f"{' or one number' if self.scalar_ok else ''}, got {shown(value)}")
            elif arr.ndim != 2:
                raise ValueError(f"expected a matrix (list of rows), got {shown(value)}")
            for x in arr.ravel():
                self._check_range(float(x))
            return arr
        raise AssertionError(f"unknown parameter kind {k}")

    def _check_range(self, x: float):
        if not math.isfinite(x):
            raise ValueError(f"expected a finite number, got {x!r}")
        if self.lo is not None and (x < self.lo or (self.open_lo and x == self.lo)):
            raise ValueError(f"expected {'>' if self.open_lo else '>='} {self.lo}, got {x!r}")
        if self.hi is not None and x > self.hi:
            raise ValueError(f"expected <= {self.hi}, got {x!r}")

    def describe(self) -> str:
        rng = ""
        if self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else self.lo
            hi = "inf" if self.hi is None else self.hi
            rng = f" in {'(' if self.open_lo else '['}{lo}, {hi}]"
        kind = f"one of {', '.join(self.choices)}" if self.choices else self.kind
        default = self.default.tolist() if isinstance(self.default, np.ndarray) else self.default
        if isinstance(default, str):
            default = default or '""'
        return f"{self.name}: {kind}{rng}, default {default}: {self.doc}"


@dataclass(frozen=True)
class State:
    """A state variable: attribute name, shape (as for ports) and unit.

    `abstract` marks clocks, counters, ring indices, flags and the like (Drake's abstract state):
    the linearisation holds them at their operating-point value instead of perturbing them.
    """

    name: str
    shape: tuple = ()
    unit: str = "1"
    abstract: bool = False


class Block:
    """Base of every block; see the module docstring for the tick semantics.

    A subclass declares `inputs`, `outputs`, `params`, `state`, optionally `feedthrough`
    ({output: (inputs it reads in the same tick)}; None means every output reads every input),
    and implements `setup` (derived constants; params are attributes), `reset` (initial state)
    and `output` (and `update` for state-only outputs). Where a parameter decides the ports, the
    state or the feedthrough (a delay of 0 ticks feeds through, a PID that differences its
    position error has no velocity input), `setup` sets them on the instance, with `output`
    and `update` to match; the framework reads them from the instance.
    """

    type_name: ClassVar[str] = ""
    inputs: ClassVar[tuple[Port, ...]] = ()
    outputs: ClassVar[tuple[Port, ...]] = ()
    params: ClassVar[tuple[Param, ...]] = ()
    state: ClassVar[tuple[State, ...]] = ()
    feedthrough: ClassVar[dict[str, tuple[str, ...]] | None] = None
    stochastic: ClassVar[tuple[str, ...]] = ()  # parameters that add randomness: zero for analysis
    # output() is a function of the parameters and this tick's inputs alone (no state, no device,
    # no randomness): the generated tick computes two such blocks of one type, parameters and
    # inputs once (plateflow.codegen)
    pure: ClassVar[bool] = False
    can_stop: ClassVar[bool] = False  # may end the run: sets `stopped` (nonzero) and `message`
    exit_status: ClassVar[int] = 1  # the command's exit status when this block ended the run
    compiled: bool = False  # the graph runs compiled kernels where a block has them (set before configure)
    finishing: bool = False  # after finish(): True while the block still needs ticks to leave things safe

    def __init__(self, name: str, dt: float, **params):
        self.name = name
        self.dt = dt
        for p in self.params:
            setattr(self, p.name, params[p.name] if p.name in params else copy.deepcopy(p.default))
        self.setup()
        for spec in (*self.inputs, *self.outputs, *self.state):
            size = math.prod(self.shape_of(spec))
            if size > MAX_ELEMENTS:
                raise ValueError(f"{spec.name} would have {size} elements, more than the {MAX_ELEMENTS} a signal "
                                 "or a state may have")
        self.reset()
        unset = [s.name for s in self.state if not hasattr(self, s.name)]
        if unset:
            raise ValueError(f"state {', '.join(unset)} declared but not set by reset() (a block sets its initial "
                             "state there, each run)")

    # --- what a subclass writes -------------------------------------------------------
    def setup(self) -> None:
        """Derived constants from the parameters and dt, and their validation; called once at
        load, also when a graph is only checked, so it stays cheap."""

    def configure(self) -> None:
        """What running needs and checking does not (a solver's work arrays, a heavy library):
        called once when the graph is compiled to run (ros2_control's configure). A block made by
        hand calls it before its first output()."""

    def reset(self) -> None:
        """Put the state to its initial value."""

    def output(self, *u):
        raise NotImplementedError

    update = None  # a subclass with state-only outputs defines update(self, *u)
    # optionally over_firings(self, *u) -> outputs, on a compiled block from its reset state: each
    # input over n firings (an array, a row a firing; a number's a float array), each output over
    # them likewise, the state left as after the last update: what output() then update() at each
    # firing in turn give, bit for bit, in one call (a compiled loop, or a library's calls in a
    # loop of their own; runners.identify.reuse runs a model a block at a time over a recording)
    over_firings = None

    def activate(self) -> None:
        """Before the first tick of a run: open devices and connections (e.g. DDS readers)."""

    def finish(self) -> None:
        """The run is ending (its duration is up, or a stop was asked for): a block that needs
        ticks to leave a device safe (the safety gate levelling the plate) starts doing so and
        sets `finishing`; the runner ticks on while any block is finishing, then deactivates."""

    def deactivate(self) -> None:
        """After the last tick of a run, also when it is interrupted: leave the device safe."""

    def traffic(self) -> dict[str, int]:
        """Messages this block received or sent so far, for the run report ({} if none)."""
        return {}

    def saturation(self, *u) -> str | None:
        """The limit that is active after a tick on inputs u (all inputs, declared order), or None.

        Blocks with clips or clamps say; the linearisation lists them (they linearise as
        pass-through inside their limits and as zero gain on them)."""
        return None

    # --- what the framework uses --------------------------------------------------------
    def feedthrough_inputs(self) -> tuple[str, ...]:
        """The inputs output() takes, in declaration order."""
        if self.feedthrough is None:
            return tuple(p.name for p in self.inputs)
        used = {i for ins in self.feedthrough.values() for i in ins}
        return tuple(p.name for p in self.inputs if p.name in used)

    def depends(self, out: str) -> tuple[str, ...]:
        """The inputs that output `out` reads in the same tick."""
        if self.feedthrough is None:
            return tuple(p.name for p in self.inputs)
        declared = {p.name for p in self.inputs}
        return tuple(i for i in self.feedthrough.get(out, ()) if i in declared)

    def shape_of(self, port: Port | State) -> tuple[int, ...]:
        """The port's shape with parameter names replaced by their values; a shape given as one
        name is a whole-shape parameter (a list of ints)."""
        if isinstance(port.shape, str):
            return tuple(getattr(self, port.shape))
        return tuple(getattr(self, s) if isinstance(s, str) else s for s in port.shape)

    def unit_of(self, port: Port) -> Any:
        """The port's unit; a unit written "$name" is the value of parameter `name`."""
        u = port.unit
        return getattr(self, u[1:]) if isinstance(u, str) and u.startswith("$") else u

    def get_state(self) -> dict[str, Any]:
        """A deep copy of the declared state."""
        return {s.name: copy.deepcopy(getattr(self, s.name)) for s in self.state}

    def set_state(self, values: dict[str, Any]) -> None:
        for s in self.state:
            if s.name in values:
                v = values[s.name]
                setattr(self, s.name, float(v) if self.shape_of(s) == () else np.array(v, dtype=float))

    @classmethod
    def param(cls, name: str) -> Param | None:
        return next((p for p in cls.params if p.name == name), None)
