"""`plateflow check`: validate a graph file and print its execution order (or the resolved graph as JSON)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    pass

from .options import _jsonable, _overrides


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
    import json

    from plateflow.compile import load_scheduled

    sched = load_scheduled(args.graph, _overrides(args.set))
    if args.compile:
        import time

        from plateflow.graph import Graph

        t0 = time.perf_counter()
        Graph(sched, compiled=True)
        print(f"{sched.flat.file}: the blocks' kernels compiled (or found in numba's cache) in "
              f"{time.perf_counter() - t0:.1f} s")
        return 0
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
        print(f"{kind}: " + (", ".join(f"{n} {list(io.shape)}" for n, io in ios.items()) or "none"))
    faster = _faster_sources(sched)
    if faster:
        print("rate changes (a block reads the latest value of a faster one: of every N values it sees one):")
        for src, src_hz, dst, dst_hz in faster:
            print(f"  {src} ({src_hz:g} Hz) -> {dst} ({dst_hz:g} Hz): 1 in {src_hz / dst_hz:.3g}")
    return 0


def _faster_sources(sched) -> list[tuple[str, float, str, float]]:
    """(signal, its block's rate, input, the reading block's rate) for each wire whose source runs
    faster than the block reading it: a camera at 60 Hz into an estimator at 30 Hz drops every
    other frame."""
    rate, out = sched.flat.rate, []
    for (block, port), w in sched.wires.items():
        src = w.signal.block
        if src is None or block not in sched.every or src.name not in sched.every:
            continue
        if sched.every[block] > sched.every[src.name]:
            out.append((str(w.signal.name), rate / sched.every[src.name], f"{block}.{port}", rate / sched.every[block]))
    return out


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = graph_cmd("check", ["plateflow check graphs/ball_on_plate_pid.yaml",
                            "plateflow check graphs/sim_closed_loop.yaml --set ctl.kp=1.0 --json",
                            "plateflow check graphs/robot_ros2.yaml --compile"])
    p.add_argument("--json", action="store_true", help="print the resolved graph (blocks, parameters, wires) as JSON")
    p.add_argument("--compile", action="store_true",
                   help="compile the blocks' numba kernels into numba's cache, ahead of a real-time run (once after an "
                        "install: a real-time run whose kernels are not compiled yet runs its blocks in Python)")
    p.set_defaults(fn=cmd_check)
