"""Graph files to one flat graph: includes expanded into dotted names, parameters resolved.

A graph file:

    name: ball_on_plate_pid
    rate: 30                        # base rate, Hz
    imports: [my_lab.blocks, ./local_blocks.py]   # modules that register block types of your own
    params: {kp: 0.5}               # shared parameters, used as $kp
    inputs:  {X: {shape: [4], unit: [m, m, m/s, m/s], default: [0, 0, 0, 0]}}
    outputs: {q_target: {shape: [6], unit: rad}}
    blocks:
      pid_x: {type: pid, kp: $kp}               # a block: its type and parameters
      ctl: {include: other.yaml, set: {kp: 1}}  # a subsystem: a graph file, its ports ctl.<io>
      fast: {include: other.yaml, rate: 100}    # the same subsystem at another rate (default: its file's)
      plant: {type: ..., rate: 1000}            # or every: N base ticks
    connections:
      - X -> error.X
      - error.e_p[0] -> pid_x.e_p               # [i] selects element i of a vector output

Names are dotted after flattening (`ctl.pid_x.u`); the same names serve overrides
(`ctl.pid_x.kp=2`, `ctl.kp=2` for a shared one), logs, errors and drawings.
"""

from __future__ import annotations

import math
import os
import re
import stat
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from . import registry, yaml_marks
from .blocks.core import MAX_ELEMENTS, RESERVED_PARAMS, shown
from .problems import Problems, Where

ENDPOINT = re.compile(r"^\s*([A-Za-z_]\w*)(?:\.([A-Za-z_]\w*))?(?:\[(\d+)\])?\s*$")
IDENT = re.compile(r"^[A-Za-z_]\w*$")
GRAPH_KEYS = {"name", "doc", "rate", "imports", "params", "inputs", "outputs", "blocks", "connections"}
IO_KEYS = {"shape", "unit", "default", "doc"}
RESERVED_BLOCK_KEYS = set(RESERVED_PARAMS)
MAX_FILE_BYTES = 1 << 20  # a graph file: at most 1 MiB
MAX_INCLUDE_DEPTH = 16  # files, the top one included
RATE_MIN, RATE_MAX = 1e-3, 1e6  # Hz, any rate in a graph file or on the command line
MAX_SCHEDULE = 10_000  # base ticks: a block's `every`, and the period after which the schedule repeats


@dataclass(frozen=True)
class Ref:
    """A parameter value that refers to a shared parameter (full dotted name)."""

    name: str


@dataclass
class Value:
    """A parameter value with where it was last set."""

    value: Any
    where: Where


@dataclass
class BlockSpec:
    name: str
    type: str
    every: int
    params: dict[str, Value]
    where: Where
    type_where: Where


@dataclass
class IOSpec:
    """A graph input or output: a port of the graph (or subsystem) itself."""

    name: str
    shape: tuple
    unit: Any
    default: Any
    where: Where
    doc: str = ""


@dataclass(frozen=True)
class Endpoint:
    """node is a leaf block's dotted name with its port, or an IO node (port None)."""

    node: str
    port: str | None
    index: int | None = None

    def __str__(self):
        s = self.node if self.port is None else f"{self.node}.{self.port}"
        return s if self.index is None else f"{s}[{self.index}]"


@dataclass
class Connection:
    src: Endpoint
    dst: Endpoint
    where: Where


@dataclass
class FlatGraph:
    file: str
    name: str
    rate: float
    doc: str = ""
    blocks: dict[str, BlockSpec] = field(default_factory=dict)
    shared: dict[str, Value] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)
    io_nodes: dict[str, IOSpec] = field(default_factory=dict)  # every level's inputs and outputs
    inputs: dict[str, IOSpec] = field(default_factory=dict)  # the top graph's
    outputs: dict[str, IOSpec] = field(default_factory=dict)
    # inputs and outputs wired to a subsystem that failed to load: not reported again as unconnected
    orphaned: set = field(default_factory=set)
    files: list[str] = field(default_factory=list)  # every graph file read and local .py file imported, absolute

    def resolve(self, v: Any) -> Any:
        """Follow shared-parameter references to a value (ValueError on a cycle)."""
        seen = []
        while isinstance(v, Ref):
            if v.name in seen:
                raise ValueError("shared parameters refer to each other: " + " -> ".join(seen + [v.name]))
            seen.append(v.name)
            v = self.shared[v.name].value
        return v

    def origin(self, value: Value) -> Where:
        """Where the value a parameter resolves to was written: the shared parameter's own line,
        or the --set that overrode it, rather than the line that says `$name`."""
        where, v, hops = value.where, value.value, 0
        while isinstance(v, Ref) and v.name in self.shared and hops < len(self.shared):
            where, v, hops = self.shared[v.name].where, self.shared[v.name].value, hops + 1
        return where


@dataclass(frozen=True)
class Override:
    """A parameter value given on the command line, with its text for messages (`kp=fast`)."""

    value: Any
    text: str


def parse_override(text: str) -> tuple[str, Override]:
    """`name=value` with a YAML value (`kp=1.5`, `clip.limit=[0.1, 0.2]`, `camera.latency=1e-2`)."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected NAME=VALUE")
    name, raw = text.split("=", 1)
    try:
        value = yaml_marks.load(raw)
    except yaml.YAMLError:
        value = raw
    return name.strip(), Override(value, text)


def _line_col(text: str, position: int | None) -> tuple[int, int]:
    """1-based line and column of `position` in text (of its end when None)."""
    before = text if position is None else text[:position]
    return before.count("\n") + 1, len(before) - (before.rfind("\n") + 1) + 1


def _rate_ok(r) -> bool:
    return isinstance(r, (int, float)) and not isinstance(r, bool) and math.isfinite(r) and RATE_MIN <= r <= RATE_MAX


def _default(raw, shape: tuple, where, name, problems):
    """A port's `default:` as a list of the port's shape of finite numbers, or None (reported)."""
    n = math.prod(shape)
    want = "a number" if shape == () else f"{n} numbers (shape {list(shape)})"
    try:
        value = np.array(raw, dtype=float)
        ok = value.shape == shape and bool(np.all(np.isfinite(value)))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        problems.add(where, name, f"default: expected {want}, got {shown(raw)}")
        return None
    return value.tolist()


def _shape(raw, where, name, problems) -> tuple | None:
    if raw is None or raw == [] or raw == "scalar":
        return ()
    if isinstance(raw, int) and not isinstance(raw, bool) and 0 < raw <= MAX_ELEMENTS:
        return (raw,)
    if isinstance(raw, list) and all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in raw):
        if math.prod(raw) > MAX_ELEMENTS:
            problems.add(where, name, f"shape {raw}: more than the {MAX_ELEMENTS} elements a signal may have")
            return None
        return tuple(raw)
    problems.add(where, name, f"bad shape {raw!r} (expected a list of positive integers, [] for a scalar)")
    return None


class _Loader:
    def __init__(self, problems: Problems):
        self.problems = problems
        self.files: list[str] = []  # what it read, in order, absolute

    def read(self, path: Path, stack: tuple[Path, ...], where: Where, who: str = ""):
        """The parsed top mapping of a file, or None (problem recorded). Only a regular file of
        at most MAX_FILE_BYTES of UTF-8 text, at most MAX_INCLUDE_DEPTH includes deep."""
        fname = str(path)
        P = self.problems
        name = who or ("include" if stack else "")
        resolved = [p.resolve() for p in stack]
        if path.resolve() in resolved:
            cycle = " -> ".join(str(p) for p in stack[resolved.index(path.resolve()):] + (path,))
            P.add(where, "include", f"cyclic include: {cycle}")
            return None
        if len(stack) >= MAX_INCLUDE_DEPTH:
            P.add(where, "include", f"includes nested deeper than {MAX_INCLUDE_DEPTH} files ({stack[0]} -> ... -> {fname})")
            return None
        try:
            st = path.stat()
            if not stat.S_ISREG(st.st_mode):
                P.add(where, name, f"{fname + ': ' if stack else ''}not a regular file (a graph file is a file of YAML text)")
                return None
            if st.st_size > MAX_FILE_BYTES:
                P.add(Where(fname), "", f"larger than the {MAX_FILE_BYTES >> 20} MiB a graph file may be "
                                        f"({st.st_size} bytes)")
                return None
            with open(path, "rb") as fh:
                data = fh.read(MAX_FILE_BYTES + 1)
        except OSError as e:
            P.add(where, name, f"cannot read{' ' + fname if stack else ''}: {e.strerror or e}")
            return None
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError as e:
            line, col = _line_col(data[: e.start].decode("utf-8", "replace"), None)
            P.add(Where(fname, line), "", f"not UTF-8 text (byte 0x{data[e.start]:02x} at line {line}, column {col})")
            return None
        try:
            doc = yaml_marks.load(text)
        except yaml_marks.DuplicateKey as e:
            P.add(Where(fname, e.problem_mark.line + 1), str(e.key),
                  f"duplicate key: {e.key} is defined twice (first on line {e.first_line})")
            return None
        except yaml.reader.ReaderError as e:  # a character YAML does not allow: located by position
            line, col = _line_col(text, e.position)
            char = chr(e.character) if isinstance(e.character, int) else e.character
            P.add(Where(fname, line), "", f"malformed YAML: control character {char!r} at line {line}, "
                                          f"column {col} is not allowed")
            return None
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            line = mark.line + 1 if mark else 0
            what = " ".join(filter(None, [getattr(e, "context", None), getattr(e, "problem", None)])) or str(e)
            P.add(Where(fname, line), "", what if isinstance(e, yaml_marks.TooLarge) else f"malformed YAML: {what}")
            return None
        if not isinstance(doc, dict):
            P.add(Where(fname, 1), "", "a graph file is a mapping (name, rate, blocks, connections, ...)")
            return None
        if str(path.resolve()) not in self.files:
            self.files.append(str(path.resolve()))
        return doc

    def flatten(self, path: Path, prefix: str, into: FlatGraph, every_scale: Fraction | None,
                stack: tuple[Path, ...], where: Where, rate_override: float | None = None) -> dict | None:
        """Add the graph at `path` to `into` under `prefix`; returns its IO names (inputs, outputs).

        `rate_override` (an include's `rate:`) runs the subsystem at that rate instead of its file's.
        """
        doc = self.read(path, stack, where, prefix.rstrip("."))
        if doc is None:
            return None
        f = str(path)
        P = self.problems

        def at(d, key):
            return Where(f, d.line_of(key) if hasattr(d, "line_of") else getattr(d, "line", 0))

        for key in doc:
            if key not in GRAPH_KEYS:
                P.add(at(doc, key), str(key), f"unknown graph key (expected one of {', '.join(sorted(GRAPH_KEYS))})")
        rate = doc.get("rate") if rate_override is None else rate_override
        if not _rate_ok(rate):
            if rate_override is not None:
                P.add(where, prefix.rstrip("."), f"rate: expected a rate in Hz, from {RATE_MIN:g} to {RATE_MAX:g}, "
                                                 f"got {shown(rate)}")
            else:
                P.add(at(doc, "rate") if "rate" in doc else Where(f, 1), "rate",
                      f"expected the base rate in Hz, from {RATE_MIN:g} to {RATE_MAX:g}, got {shown(rate)}"
                      + ("" if "rate" in doc else " (the file has no `rate:`)"))
            rate = None
        if not stack:  # the top graph fixes the base rate
            into.rate = float(rate or 1.0)
            into.name = str(doc.get("name", path.stem))
            into.doc = str(doc.get("doc", ""))
            every_scale = Fraction(1)
        elif rate is None:
            every_scale = Fraction(1)  # reported above; its blocks are still checked
        else:
            ratio = Fraction(into.rate).limit_denominator(10**6) / Fraction(rate).limit_denominator(10**6)
            if ratio.denominator != 1:
                P.add(where, prefix.rstrip("."),
                      f"subsystem rate {rate} Hz does not divide the base rate {into.rate:g} Hz "
                      "(expected the base rate to be a whole multiple of every included rate)")
            every_scale = Fraction(max(1, round(ratio)))

        self._imports(doc, path, at)

        # shared parameters
        params = doc.get("params") or {}
        if not isinstance(params, dict):
            P.add(at(doc, "params"), "params", "expected a mapping of name: value")
            params = {}
        for name, value in params.items():
            if not IDENT.match(str(name)):
                P.add(at(params, name), str(name), "a parameter name is a plain identifier")
                continue
            into.shared[prefix + name] = Value(self._value(value, prefix, params, name, f, into), at(params, name))

        # graph inputs and outputs
        io: dict[str, str] = {}
        for kind in ("inputs", "outputs"):
            section = doc.get(kind) or {}
            if not isinstance(section, dict):
                P.add(at(doc, kind), kind, "expected a mapping of name: {shape, unit}")
                continue
            for name, spec in section.items():
                w = at(section, name)
                if not IDENT.match(str(name)):
                    P.add(w, str(name), "a port name is a plain identifier")
                    continue
                if name in io:
                    P.add(w, name, f"{name} is both a graph input and a graph output")
                    continue
                spec = spec if isinstance(spec, dict) else {}
                for k in spec:
                    if k not in IO_KEYS:
                        P.add(Where(f, spec.line_of(k)), f"{prefix}{name}",
                              f"unknown key {k!r} (expected {', '.join(sorted(IO_KEYS))})")
                shape = _shape(spec.get("shape"), w, prefix + name, P)
                default = spec.get("default")
                if default is not None and shape is not None:
                    default = _default(default, shape, w, prefix + name, P)
                ios = IOSpec(prefix + name, shape if shape is not None else (), spec.get("unit", "1"),
                             default, w, str(spec.get("doc", "")))
                into.io_nodes[prefix + name] = ios
                if not stack:
                    (into.inputs if kind == "inputs" else into.outputs)[name] = ios
                io[name] = kind

        # blocks and subsystems
        blocks = doc.get("blocks") or {}
        if not isinstance(blocks, dict):
            P.add(at(doc, "blocks"), "blocks", "expected a mapping of id: {type, parameters}")
            blocks = {}
        kinds: dict[str, Any] = {}
        for bid, spec in blocks.items():
            w = at(blocks, bid)
            name = prefix + str(bid)
            if not IDENT.match(str(bid)):
                P.add(w, name, "a block id is a plain identifier (letters, digits, _)")
                continue
            if bid in io:
                P.add(w, name, f"block id {bid} is also a graph {io[bid][:-1]}")
                continue
            if not isinstance(spec, dict):
                P.add(w, name, "expected a mapping with `type:` (or `include:`) and parameters")
                continue
            if "include" in spec:
                kinds[bid] = self._include(spec, bid, name, path, into, stack, f)
                continue
            every = self._every(spec, name, into.rate, every_scale, f)
            if "type" not in spec:
                P.add(w, name, "missing `type:` (or `include:`)")
                continue
            bparams = {}
            for k, v in spec.items():
                if k in RESERVED_BLOCK_KEYS:
                    continue
                bparams[str(k)] = Value(self._value(v, prefix, params, k, f, into, spec), Where(f, spec.line_of(k)))
            if "set" in spec:
                P.add(Where(f, spec.line_of("set")), name, "`set:` goes with `include:`; give parameters directly")
            into.blocks[name] = BlockSpec(name, str(spec["type"]), every or 1, bparams, w,
                                          Where(f, spec.line_of("type")))
            kinds[bid] = "block"

        # connections
        conns = doc.get("connections") or []
        if not isinstance(conns, list):
            P.add(at(doc, "connections"), "connections", "expected a list of `source -> destination`")
            conns = []
        for i, text in enumerate(conns):
            w = Where(f, conns.line_of(i))
            if not isinstance(text, str) or text.count("->") != 1:
                P.add(w, "", f"expected `block.port -> block.port`, got {text!r}")
                continue
            a, b = (s.strip() for s in text.split("->"))
            src = self._endpoint(a, prefix, io, kinds, "source", w)
            dst = self._endpoint(b, prefix, io, kinds, "destination", w)
            if src is None and dst is not None and self._failed_subsystem(a, kinds):
                into.orphaned.add((dst.node, dst.port))
            if src and dst:
                if dst.index is not None:
                    P.add(w, str(dst), "an element can be selected on a source only")
                    continue
                into.connections.append(Connection(src, dst, w))
        return io

    def _imports(self, doc, path: Path, at) -> None:
        """Import the modules a graph file names, before any of its blocks is resolved."""
        if "imports" not in doc:
            return
        items = doc["imports"]
        if not isinstance(items, list) or not all(isinstance(i, str) and i.strip() for i in items):
            self.problems.add(at(doc, "imports"), "imports",
                              f"expected a list of modules (my_lab.blocks) or .py files relative to the graph, got {items!r}")
            return
        for i, item in enumerate(items):
            try:
                registry.import_module(item.strip(), path.parent)
                local = registry.local_file(item.strip(), path.parent)
                if local is not None and str(local) not in self.files:
                    self.files.append(str(local))
            except registry.ImportFailed as e:
                self.problems.add(Where(str(path), items.line_of(i)), "imports", f"cannot import {item}: {e}")

    @staticmethod
    def _failed_subsystem(text, kinds) -> bool:
        m = ENDPOINT.match(text)
        return bool(m) and m.group(2) is not None and m.group(1) in kinds and kinds[m.group(1)] is None

    def _every(self, spec, name, base_rate, scale, f) -> int | None:
        P = self.problems
        if "every" in spec and "rate" in spec:
            P.add(Where(f, spec.line_of("rate")), name, "give `every` or `rate`, not both")
        if "every" in spec:
            e = spec["every"]
            if isinstance(e, bool) or not isinstance(e, int) or not 1 <= e <= MAX_SCHEDULE:
                P.add(Where(f, spec.line_of("every")), name,
                      f"every: expected a whole number of base ticks from 1 to {MAX_SCHEDULE}, got {shown(e)}")
                return None
            return int(e * scale)
        if "rate" in spec:
            r = spec["rate"]
            ok = _rate_ok(r)
            ratio = Fraction(base_rate).limit_denominator(10**6) / Fraction(r).limit_denominator(10**6) if ok else None
            if not ok or ratio.denominator != 1:
                P.add(Where(f, spec.line_of("rate")), name,
                      f"rate: expected a rate in Hz that divides the base rate {base_rate:g} Hz, got {shown(r)}")
                return None
            return int(ratio)
        return int(scale)

    def _include(self, spec, bid, name, path, into, stack, f):
        P = self.problems
        inc = spec["include"]
        w = Where(f, spec.line_of("include"))
        for k in spec:
            if k not in ("include", "set", "every", "rate", "doc"):
                P.add(Where(f, spec.line_of(k)), name, f"unknown key {k!r} for a subsystem (parameters go under `set:`)")
        if "every" in spec:
            P.add(Where(f, spec.line_of("every")), name, "a subsystem takes `rate:` (Hz), not `every:`")
        if not isinstance(inc, str):
            P.add(w, name, f"include: expected a graph file path, got {inc!r}")
            return None
        child = _include_path(path, inc)
        rate = spec.get("rate")
        child_io = self.flatten(child, name + ".", into, None, stack + (path,),
                                Where(f, spec.line_of("rate")) if rate is not None else w, rate)
        if child_io is None:
            return None
        sets = spec.get("set") or {}
        if not isinstance(sets, dict):
            P.add(Where(f, spec.line_of("set")), name, "set: expected a mapping of parameter: value")
            return child_io
        parent_prefix = name[: len(name) - len(bid)]
        for k, v in sets.items():
            value = self._value(v, parent_prefix, {}, k, f, into, sets)
            apply_override(into, f"{name}.{k}", value, Where(f, sets.line_of(k)), P)
        return child_io

    def _value(self, v, prefix, local_params, key, f, into, spec=None):
        """A literal, or Ref for `$name` (a shared parameter of the graph at `prefix`)."""
        if isinstance(v, str) and v.startswith("$"):
            full = prefix + v[1:]
            if full not in into.shared and v[1:] not in local_params:
                where = Where(f, spec.line_of(key) if spec is not None else 0)
                known = sorted(k[len(prefix):] for k in into.shared if k.startswith(prefix) and "." not in k[len(prefix):])
                self.problems.add(where, str(key), f"unknown shared parameter {v} (shared: {', '.join(known) or 'none'})")
                return None
            return Ref(full)
        return v

    def _endpoint(self, text, prefix, io, kinds, side, w) -> Endpoint | None:
        m = ENDPOINT.match(text)
        P = self.problems
        if not m:
            P.add(w, text, f"bad {side} (expected `block.port`, `block.port[i]` or a graph port name)")
            return None
        head, port, index = m.group(1), m.group(2), m.group(3)
        index = int(index) if index is not None else None
        if port is None:
            if head not in io:
                P.add(w, text, f"unknown graph port {head} (graph ports: {', '.join(io) or 'none'})")
                return None
            want = "inputs" if side == "source" else "outputs"
            if io[head] != want:
                P.add(w, text, f"graph {io[head][:-1]} {head} cannot be a {side}")
                return None
            return Endpoint(prefix + head, None, index)
        if head not in kinds:
            P.add(w, f"{prefix}{head}.{port}", f"unknown block {head}")
            return None
        kind = kinds[head]
        if kind is None:  # a subsystem that failed to load: already reported
            return None
        if kind == "block":
            return Endpoint(prefix + head, port, index)
        want = "outputs" if side == "source" else "inputs"
        if kind.get(port) != want:
            ports = [n for n, k in kind.items() if k == want]
            P.add(w, f"{prefix}{head}.{port}",
                  f"unknown port: subsystem {prefix}{head} has {want} {', '.join(ports) or 'none'}")
            return None
        return Endpoint(f"{prefix}{head}.{port}", None, index)


def apply_override(g: FlatGraph, name: str, value: Any, where: Where, problems: Problems) -> None:
    """Set a shared parameter (`ctl.kp`) or a block parameter (`ctl.pid_x.kp`) by dotted name."""
    if name in g.shared:
        g.shared[name] = Value(value, where)
        return
    block, _, param = name.rpartition(".")
    if block in g.blocks:
        g.blocks[block].params[param] = Value(value, where)
        return
    near = sorted(n for n in list(g.shared) + list(g.blocks) if n.split(".")[-1] == name.split(".")[-1]
                  or n == block)
    hint = f" (did you mean {', '.join(near[:4])}?)" if near else ""
    problems.add(where, name, f"unknown parameter{hint}")


def _include_path(including: Path, inc: str) -> Path:
    """Where an `include:` points: relative to the including file (or absolute); failing that, a
    shipped graph (`graphs/NAME.yaml` or `NAME.yaml` in the installed plateflow.graphs), so that a
    user's own graph in any folder can include the package's controller."""
    local = Path(os.path.normpath(including.parent / inc))
    if local.exists() or Path(inc).is_absolute():
        return local
    return _package_copy(Path(inc)) or local


def _package_copy(p: Path) -> Path | None:
    """The installed package's own copy of `graphs/NAME.yaml` (or `NAME.yaml`) or
    `studies/NAME.yaml`, if it has one."""
    from importlib import resources

    package, parts = ("plateflow.studies", p.parts[1:]) if p.parts[:1] == ("studies",) else \
        ("plateflow.graphs", p.parts[1:] if p.parts[:1] == ("graphs",) else p.parts)
    if not parts or ".." in parts:
        return None
    candidate = Path(str(resources.files(package).joinpath(*parts)))
    return candidate if candidate.is_file() else None


def shipped(path: str | Path) -> Path:
    """`path`, or the shipped file it names when it does not exist here: `graphs/NAME.yaml`
    (or `NAME.yaml`) and `studies/NAME.yaml` find the package's own copy from any working directory."""
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    return _package_copy(p) or p


def flatten(path: str | Path, overrides: dict[str, Any] | None, problems: Problems,
            rate: float | None = None) -> FlatGraph | None:
    """The flat graph of a file with `--set` overrides applied, or None if the file is unusable.

    `rate` runs the whole schedule at that base rate instead of the file's: every block keeps
    its `every`, so all rates scale by the same factor (a 30 Hz controller file run at 500 Hz)."""
    p = shipped(path)
    g = FlatGraph(file=str(p), name=p.stem, rate=1.0)
    loader = _Loader(problems)
    io = loader.flatten(p, "", g, None, (), Where(str(p), 0))
    g.files = loader.files
    if io is None:
        return None
    if rate is not None:
        g.rate = float(rate)
    for name, value in (overrides or {}).items():
        if isinstance(value, Override):
            apply_override(g, name, value.value, Where(f"--set {value.text}"), problems)
        else:
            apply_override(g, name, value, Where("overrides"), problems)
    return g
