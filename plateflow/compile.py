"""Flat graph to a checked, scheduled graph: blocks built, ports matched, order fixed.

Every check of a load runs and reports together (runners.problems): unknown block types,
parameters, ports; unconnected or doubly driven inputs; shape and unit mismatches; algebraic
loops, found on the port-level feedthrough graph (an output depends on an input only if the
block declares it), so a loop through a block's state is never a false alarm.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import registry
from .blocks.core import Block
from .loader import MAX_SCHEDULE, Connection, Endpoint, FlatGraph, IOSpec, flatten
from .problems import Problems, Where
from .unset_state import unset_reads


@dataclass
class Signal:
    """A source of values: a top graph input or a block output, stored in slot `slot`."""

    name: str
    slot: int
    shape: tuple
    unit: tuple | None  # per element; None while a generic unit is unresolved
    block: Block | None = None


@dataclass
class Wire:
    """One resolved connection into a block input (or a top output)."""

    signal: Signal
    index: int | None
    dst: str
    where: Where


@dataclass
class Scheduled:
    """What the code generator and the runtime need."""

    flat: FlatGraph
    blocks: list[Block]  # in execution order
    every: dict[str, int]
    signals: dict[str, Signal]
    wires: dict[tuple[str, str], Wire]  # (block, input) -> wire
    outputs: dict[str, Wire]  # top output name -> wire
    ports: dict[str, Wire]  # subsystem port (ctl.X, ctl.q_target) -> the wire that feeds it
    period: int  # the schedule repeats every `period` base ticks
    params: dict[str, Any]  # resolved: block.param and shared names
    param_where: dict[str, Where]


def _units(unit, shape, where, name, problems) -> tuple | None:
    n = int(np.prod(shape)) if shape else 1
    if unit == "*":
        return None
    if isinstance(unit, str):
        return (unit,) * n
    if isinstance(unit, (list, tuple)) and len(unit) == n and all(isinstance(u, str) for u in unit):
        return tuple(unit)
    problems.add(where, name, f"bad unit {unit!r} (expected a string or one string per element, {n})")
    return None


def _show_units(u: tuple | None) -> str:
    if u is None:
        return "?"
    return u[0] if len(set(u)) == 1 else "[" + ", ".join(u) + "]"


def _instantiate(flat: FlatGraph, P: Problems, params_out, where_out) -> dict[str, Block]:
    built = {}
    for name, spec in flat.blocks.items():
        try:
            cls = registry.block_class(spec.type)
        except registry.ImportFailed as e:
            P.add(spec.type_where, name, f"block type {spec.type}: {e}")
            continue
        if cls is None:
            known = registry.known_types()
            near = difflib.get_close_matches(spec.type, known, n=1, cutoff=0.75)
            P.add(spec.type_where, name, f"unknown block type {spec.type!r}" + (f": did you mean {near[0]!r}?" if near else "")
                  + f" (known: {', '.join(known)}; a type of your own: name its module under `imports:`)")
            continue
        values, ok = {}, True
        declared = {p.name: p for p in cls.params}
        for pname, val in spec.params.items():
            if pname not in declared:
                P.add(val.where, f"{name}.{pname}",
                      f"unknown parameter of {spec.type} (parameters: {', '.join(declared) or 'none'})")
                ok = False
        ordered = sorted(cls.params, key=lambda p: p.kind != "int")  # sizes first
        sizes = {}
        for p in ordered:
            val = spec.params.get(p.name)
            raw = p.default if val is None else val.value
            try:
                raw = flat.resolve(raw)
                v = p.validate(raw, sizes)
            except ValueError as e:
                P.add(flat.origin(val) if val else spec.where, f"{name}.{p.name}", f"bad parameter: {e}")
                ok = False
                continue
            if p.kind == "int":
                sizes[p.name] = v
            values[p.name] = v
            params_out[f"{name}.{p.name}"] = v
            where_out[f"{name}.{p.name}"] = val.where if val else spec.where
        if not ok:
            continue
        try:
            built[name] = cls(name, spec.every / flat.rate, **values)
        except (ValueError, OSError, RuntimeError) as e:
            P.add(spec.where, name, f"bad parameters for {spec.type}: {e}")
            continue
        unset = unset_reads(built[name])
        if unset:
            said = ", ".join(f"{method}() reads self.{attr}" for method, attr in unset)
            P.add(spec.where, name, f"block type {spec.type}: {said}, which neither setup() nor reset() sets: a "
                  "block's state is set in reset(), each run, before its first tick (see the blocks guide)")
    for sname, val in flat.shared.items():
        try:
            params_out[sname] = flat.resolve(val.value)
            where_out[sname] = val.where
        except ValueError as e:
            P.add(val.where, sname, str(e))
    return built


def _trace(flat: FlatGraph, by_dst: dict, c: Connection, P: Problems) -> Endpoint | None:
    """Follow a connection's source through subsystem ports to a block output or top input."""
    src, index = c.src, c.src.index
    while src.port is None and src.node not in flat.inputs:
        feeding = by_dst.get((src.node, None))
        if not feeding:
            io = flat.io_nodes.get(src.node)
            P.add(io.where if io else c.where, src.node, "subsystem input is not connected")
            return None
        up = feeding[0]
        if up.src.index is not None and index is not None:
            P.add(c.where, str(c.src), "an element is selected twice")
            return None
        src, index = up.src, up.src.index if up.src.index is not None else index
    return Endpoint(src.node, src.port, index)


def schedule(flat: FlatGraph, P: Problems) -> Scheduled | None:
    params, param_where = {}, {}
    built = _instantiate(flat, P, params, param_where)

    signals: dict[str, Signal] = {}
    for name, io in flat.inputs.items():
        signals[name] = Signal(name, len(signals), io.shape, _units(io.unit, io.shape, io.where, name, P))
    for bname, spec in flat.blocks.items():
        b = built.get(bname)
        if b is None:
            continue
        for port in b.outputs:
            sname = f"{bname}.{port.name}"
            shape = b.shape_of(port)
            signals[sname] = Signal(sname, len(signals), shape, _units(b.unit_of(port), shape, spec.where, sname, P), b)

    by_dst: dict[tuple, list[Connection]] = {}
    for c in flat.connections:
        key = (c.dst.node, c.dst.port)
        if key in by_dst:
            first = by_dst[key][0]
            P.add(c.where, str(c.dst), f"two sources into one input: {first.src} (line {first.where.line}) and {c.src}")
            continue
        by_dst[key] = [c]

    wires: dict[tuple[str, str], Wire] = {}
    outputs: dict[str, Wire] = {}
    ports: dict[str, Wire] = {}
    failed_blocks = set(flat.blocks) - set(built)
    for (node, port), (c,) in by_dst.items():
        is_block_input = port is not None
        if is_block_input and node in failed_blocks:
            continue
        port_only = not is_block_input and node not in flat.outputs  # a subsystem port, e.g. ctl.X
        src = _trace(flat, by_dst, c, P) if not port_only else _trace(flat, by_dst, c, Problems())
        if src is None:
            continue
        if port_only:
            sig = signals.get(src.node if src.port is None else f"{src.node}.{src.port}")
            if sig is not None:
                ports[node] = Wire(sig, src.index, node, c.where)
            continue
        if src.port is not None and src.node in failed_blocks:
            continue
        sname = src.node if src.port is None else f"{src.node}.{src.port}"
        sig = signals.get(sname)
        if sig is None:
            outs = [p.name for p in built[src.node].outputs]
            P.add(c.where, sname, f"unknown port: {src.node} ({flat.blocks[src.node].type}) has outputs {', '.join(outs) or 'none'}")
            continue
        if src.index is not None and (len(sig.shape) != 1 or src.index >= sig.shape[0]):
            P.add(c.where, str(src), f"element {src.index} out of range for shape {list(sig.shape)}")
            continue
        if is_block_input:
            b = built[node]
            if port not in {p.name for p in b.inputs}:
                ins = [p.name for p in b.inputs]
                P.add(c.where, f"{node}.{port}", f"unknown port: {node} ({flat.blocks[node].type}) has inputs {', '.join(ins) or 'none'}")
                continue
            wires[(node, port)] = Wire(sig, src.index, f"{node}.{port}", c.where)
        else:
            outputs[node] = Wire(sig, src.index, node, c.where)

    for bname, b in built.items():
        for port in b.inputs:
            key = (bname, port.name)
            if key not in wires and key not in by_dst and key not in flat.orphaned:
                P.add(flat.blocks[bname].where, f"{bname}.{port.name}", "input is not connected")
    for name, io in flat.outputs.items():
        if name not in outputs and (name, None) not in by_dst and (name, None) not in flat.orphaned:
            P.add(io.where, name, "graph output is not connected")

    _check_shapes_and_units(flat, built, signals, wires, outputs, ports, P)
    order = _order(flat, built, wires, P)
    if P or order is None:
        return None
    every = {b.name: flat.blocks[b.name].every for b in order}
    period = math.lcm(*every.values()) if every else 1
    if period > MAX_SCHEDULE:
        P.add(Where(flat.file), "rate", f"the schedule would repeat every {period} base ticks (the least common multiple "
                                        f"of the blocks' periods), more than {MAX_SCHEDULE}: choose rates with a "
                                        "smaller common multiple")
        return None
    return Scheduled(flat, order, every, signals, wires, outputs, ports, period, params, param_where)


def _elem(sig: Signal, index):
    if index is None:
        return sig.shape, sig.unit
    return (), (sig.unit[index],) if sig.unit else None


def _src(w: Wire) -> str:
    return w.signal.name + ("" if w.index is None else f"[{w.index}]")


def _check_shapes_and_units(flat, built, signals, wires, outputs, ports, P: Problems):
    # a generic ("*") output takes the unit of the block's generic inputs; propagate to a fixed point
    changed = True
    while changed:
        changed = False
        for bname, b in built.items():
            generic = [wires[(bname, p.name)] for p in b.inputs if b.unit_of(p) == "*" and (bname, p.name) in wires]
            units = {_elem(w.signal, w.index)[1] for w in generic}
            if not units or None in units:
                continue
            if len(units) > 1:  # every generic input of a block carries one unit: m + m/s is an error
                first = generic[0]
                for w in generic[1:]:
                    u = _elem(w.signal, w.index)[1]
                    if u != _elem(first.signal, first.index)[1]:
                        P.add(w.where, w.dst, f"unit mismatch: {_src(w)} is {_show_units(u)}, expected "
                                              f"{_show_units(_elem(first.signal, first.index)[1])} (the unit of {first.dst})")
                continue
            (u,) = units
            for port in b.outputs:
                sig = signals[f"{bname}.{port.name}"]
                if b.unit_of(port) == "*" and sig.unit is None:
                    n = int(np.prod(sig.shape)) if sig.shape else 1
                    sig.unit = u if len(u) == n else (u[0],) * n
                    changed = True
    for (bname, pname), w in wires.items():
        b = built[bname]
        port = next(p for p in b.inputs if p.name == pname)
        shape, unit = _elem(w.signal, w.index)
        want_shape = b.shape_of(port)
        if shape != want_shape:
            P.add(w.where, w.dst, f"shape mismatch: {w.signal.name}{'' if w.index is None else f'[{w.index}]'} "
                                  f"is {list(shape)}, expected {list(want_shape)}")
            continue
        want_unit = _units(b.unit_of(port), want_shape, w.where, w.dst, Problems())
        if want_unit is not None and unit is not None and unit != want_unit:
            P.add(w.where, w.dst, f"unit mismatch: {w.signal.name} is {_show_units(unit)}, expected {_show_units(want_unit)}")
    for name, w in ports.items():  # a subsystem's own ports carry the shape and unit its file declares
        io = flat.io_nodes[name]
        shape, unit = _elem(w.signal, w.index)
        kind = "input" if any(c.dst.node == name for c in flat.connections if c.where == w.where) else "output"
        if shape != io.shape:
            P.add(w.where, name, f"shape mismatch: {_src(w)} is {list(shape)}, the subsystem's {kind} {name} is {list(io.shape)}")
            continue
        want = _units(io.unit, io.shape, io.where, name, Problems())
        if want is not None and unit is not None and unit != want:
            P.add(w.where, name, f"unit mismatch: {_src(w)} is {_show_units(unit)}, the subsystem's {kind} {name} "
                                 f"is {_show_units(want)}")
    for name, w in outputs.items():
        io: IOSpec = flat.outputs[name]
        shape, unit = _elem(w.signal, w.index)
        if shape != io.shape:
            P.add(w.where, name, f"shape mismatch: {w.signal.name} is {list(shape)}, graph output {name} is {list(io.shape)}")
            continue
        want = _units(io.unit, io.shape, io.where, name, Problems())
        if want is not None and unit is not None and unit != want:
            P.add(w.where, name, f"unit mismatch: {w.signal.name} is {_show_units(unit)}, graph output {name} is {_show_units(want)}")


def _order(flat, built, wires, P: Problems) -> list[Block] | None:
    """Execution order over feedthrough edges; algebraic loops reported as their cycle."""
    import networkx as nx  # here, not at the top: its 0.7 s of imports are not paid by a graph refused before

    G = nx.DiGraph()
    for (bname, pname), w in wires.items():
        src = ("sig", w.signal.name)
        G.add_edge(src, ("in", bname, pname), where=w.where)
    for bname, b in built.items():
        for port in b.outputs:
            for dep in b.depends(port.name):
                G.add_edge(("in", bname, dep), ("sig", f"{bname}.{port.name}"))
    for scc in nx.strongly_connected_components(G):
        if len(scc) < 2:
            continue
        cycle = nx.find_cycle(G.subgraph(scc))
        names = [n[1] for n, _ in cycle if n[0] == "sig"]
        lines = [G.edges[e]["where"] for e in cycle if "where" in G.edges[e]]
        first = min(lines)
        P.add(first, names[0].rsplit(".", 1)[0],
              "algebraic loop: " + " -> ".join(names + names[:1])
              + " (every block on it feeds through; break it with a block whose output depends on state only)")
    if P:
        return None
    B = nx.DiGraph()
    rank = {name: i for i, name in enumerate(flat.blocks)}
    B.add_nodes_from(built)
    for (bname, pname), w in wires.items():
        src_block = w.signal.block
        if src_block is not None and pname in built[bname].feedthrough_inputs():
            B.add_edge(src_block.name, bname)
    try:
        names = list(nx.lexicographical_topological_sort(B, key=rank.__getitem__))
    except nx.NetworkXUnfeasible:
        cycle = " -> ".join(a for a, _ in nx.find_cycle(B))
        P.add(Where(flat.file), cycle.split(" ")[0],
              f"blocks {cycle} form a loop through outputs that do not feed through, but each block runs "
              "its outputs in one call: split a block so that its state-only outputs are a block of their own")
        return None
    return [built[n] for n in names]


def load_scheduled(path: str | Path, overrides: dict[str, Any] | None = None, rate: float | None = None) -> Scheduled:
    """Load, flatten, check and schedule (at base `rate` if given, see loader.flatten); raises
    GraphError with every problem found."""
    P = Problems()
    flat = flatten(path, overrides, P, rate)
    sched = schedule(flat, P) if flat is not None else None
    P.raise_if_any()
    return sched
