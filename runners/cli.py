"""The `plateflow` command: check, run, draw a graph; list block types.

Exit status: 0 done, 2 bad input (graph file, overrides, CSV), with the problems on stderr and
no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from blocks.core import REGISTRY

from . import draw
from .clock import SimClock, WallClock
from .compile import load_scheduled
from .csvio import CsvLog, read_inputs
from .graph import Graph
from .loader import parse_override
from .problems import GraphError
from .run import run


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def _overrides(sets: list[str]) -> dict:
    out = {}
    for text in sets or ():
        try:
            name, value = parse_override(text)
        except ValueError as e:
            raise UsageError(str(e)) from None
        out[name] = value
    return out


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _resolved(sched) -> dict:
    flat = sched.flat
    return {
        "file": flat.file, "name": flat.name, "rate_hz": flat.rate, "schedule_period_ticks": sched.period,
        "inputs": {n: {"shape": list(io.shape), "unit": io.unit, "default": io.default} for n, io in flat.inputs.items()},
        "outputs": {n: {"shape": list(io.shape), "unit": io.unit, "source": str(sched.outputs[n].signal.name)
                        + ("" if sched.outputs[n].index is None else f"[{sched.outputs[n].index}]")}
                    for n, io in flat.outputs.items()},
        "shared_params": {n: _jsonable(sched.params[n]) for n in flat.shared},
        "blocks": [{"name": b.name, "type": b.type_name, "every": sched.every[b.name],
                    "rate_hz": flat.rate / sched.every[b.name],
                    "params": {p.name: _jsonable(sched.params[f"{b.name}.{p.name}"]) for p in b.params}}
                   for b in sched.blocks],
        "connections": [{"src": str(w.signal.name) + ("" if w.index is None else f"[{w.index}]"), "dst": w.dst}
                        for w in sched.wires.values()],
        "order": [b.name for b in sched.blocks],
    }


def cmd_check(args) -> int:
    sched = load_scheduled(args.graph, _overrides(args.set))
    if args.json:
        print(json.dumps(_resolved(sched), indent=2))
        return 0
    flat = sched.flat
    print(f"{flat.file}: graph {flat.name} OK: {len(sched.blocks)} blocks, base rate {flat.rate:g} Hz "
          f"({1e3 / flat.rate:.3f} ms), schedule repeats every {sched.period} tick{'s' * (sched.period > 1)}")
    print("execution order:")
    width = max(len(b.name) for b in sched.blocks)
    for i, b in enumerate(sched.blocks, 1):
        e = sched.every[b.name]
        print(f"  {i:3d}  {b.name:<{width}}  {b.type_name:<18} every {e:<4d} {flat.rate / e:g} Hz")
    for kind, ios in (("inputs", flat.inputs), ("outputs", flat.outputs)):
        print(f"{kind}: " + ", ".join(f"{n} {list(io.shape)}" for n, io in ios.items()))
    return 0


def cmd_run(args) -> int:
    graph = Graph(load_scheduled(args.graph, _overrides(args.set)))
    replay = None
    if args.inputs:
        try:
            replay = read_inputs(args.inputs, {n: io.shape for n, io in graph.input_specs.items()})
        except (OSError, ValueError) as e:
            raise UsageError(str(e)) from None
        if replay.missing:
            print(f"note: {args.inputs} has no columns for {', '.join(replay.missing)}: held at their defaults",
                  file=sys.stderr)
        if replay.t.size > 1 and not np.allclose(np.diff(replay.t), graph.dt, rtol=1e-3, atol=0):
            print(f"note: {args.inputs}: t is not spaced by the graph period {graph.dt:g} s; "
                  "rows are fed one per tick", file=sys.stderr)
    ticks = replay.t.size if replay is not None else round(args.duration * graph.rate)
    if replay is not None and args.duration is not None:
        ticks = min(ticks, round(args.duration * graph.rate))
    names = args.signals.split(",") if args.signals else list(graph.output_specs)
    try:
        for n in names:
            graph.reader(n)
    except KeyError as e:
        raise UsageError(e.args[0]) from None
    log = None
    if args.log:
        try:
            log = CsvLog(args.log, names, [graph.shape(n) for n in names])
        except OSError as e:
            raise UsageError(f"cannot write {args.log}: {e.strerror}") from None
    clock = WallClock(graph.dt) if args.realtime else SimClock(graph.dt)
    res = run(graph, ticks, clock, replay, log, names)
    print(f"{graph.name}: {res.ticks} ticks, {res.sim_time:.3f} s simulated in {res.wall_time:.3f} s wall"
          + (" (interrupted)" if res.interrupted else ""))
    rejected = {k: v for k, v in res.rejected.items() if v}
    if rejected or (replay is not None and replay.bad_cells):
        print("rejected non-finite inputs (held at the last finite value): "
              + ", ".join(f"{k} {v}" for k, v in rejected.items())
              + (f"; {replay.bad_cells} unreadable cells" if replay is not None and replay.bad_cells else ""))
    if clock.realtime:
        t = res.timing
        print(f"timing at {t['rate_hz']:g} Hz: lateness p50 {t['lateness_p50_us']:.1f} us, "
              f"p99 {t['lateness_p99_us']:.1f} us, max {t['lateness_max_us']:.1f} us; "
              f"late ticks {t['late']}, missed {t['missed']}")
    if args.log:
        print(f"log: {args.log} ({', '.join(names)})")
    return 0


def cmd_draw(args) -> int:
    sched = load_scheduled(args.graph, _overrides(args.set))
    print(draw.to_mermaid(sched) if args.mermaid else draw.to_dot(sched), end="")
    return 0


def cmd_blocks(args) -> int:
    for name in sorted(REGISTRY):
        cls = REGISTRY[name]
        if args.type and name != args.type:
            continue
        doc = (cls.__doc__ or "").strip().splitlines()
        print(f"{name}: {doc[0] if doc else ''}")
        for kind, ports in (("in", cls.inputs), ("out", cls.outputs)):
            for p in ports:
                print(f"    {kind:3s} {p.name} {list(p.shape)} {p.unit}  {p.doc}")
        for p in cls.params:
            print(f"    par {p.describe()}")
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="plateflow", description="Block-diagram dataflow for real-time robot control.")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def graph_cmd(name, help_):
        p = sub.add_parser(name, help=help_)
        p.add_argument("graph", help="YAML graph file")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="override a parameter (pid_x.kp=1.5, or a shared one: kp=1.5); repeatable")
        return p

    p = graph_cmd("check", "validate a graph and print its execution order")
    p.add_argument("--json", action="store_true", help="print the resolved graph as JSON")
    p.set_defaults(fn=cmd_check)
    p = graph_cmd("run", "run a graph on the simulated or the wall clock")
    p.add_argument("--duration", type=float, default=None, help="seconds (default 10, or the replay file's length)")
    p.add_argument("--realtime", action="store_true", help="wall clock at the base rate (default: simulated)")
    p.add_argument("--inputs", metavar="IN.csv", help="replay: one row per tick into the graph inputs")
    p.add_argument("--log", metavar="OUT.csv", help="write t and the logged signals, one row per tick")
    p.add_argument("--signals", metavar="A,B", help="signals to log by dotted name (default: the graph outputs)")
    p.set_defaults(fn=cmd_run)
    p = graph_cmd("draw", "print the diagram as Graphviz DOT (or --mermaid)")
    p.add_argument("--mermaid", action="store_true")
    p.set_defaults(fn=cmd_draw)
    p = sub.add_parser("blocks", help="list the block types with their ports and parameters")
    p.add_argument("type", nargs="?")
    p.set_defaults(fn=cmd_blocks)
    return ap


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if getattr(args, "duration", 0) is None and not getattr(args, "inputs", None):
        args.duration = 10.0
    try:
        return args.fn(args)
    except GraphError as e:
        print(str(e), file=sys.stderr)
        return 2
    except UsageError as e:
        print(f"plateflow: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
