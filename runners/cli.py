"""The `plateflow` command: check, run, analyze, sweep, draw a graph; list block types.

Exit status: 0 done, 1 the run was ended by a `stop` block (the ball left the plate), 2 bad input
(graph file, overrides, CSV), with the problems on stderr and no traceback, 3 the safety gate
refused to start (the arm is not at home) or stopped the commands (a fault).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from plateflow import __version__
from plateflow.problems import GraphError

if TYPE_CHECKING:
    from plateflow.graph import Graph

UNTIL_STOPPED = 10**12  # ticks: a wall-clock run without --duration goes on until Ctrl-C or SIGTERM
DEFAULT_SIM_S = 10.0  # s: a simulated run without --duration (or a replay) runs this long


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def speed_text(sim_s: float, wall_s: float) -> str:
    """How much faster than real time, to two significant figures: 212x, 3.4x, 0.4x."""
    return f"{sim_s / wall_s:.2g}x" if sim_s / wall_s < 100 else f"{sim_s / wall_s:.0f}x"


def change_text(before: float, after: float) -> str:
    """' (-27.5 %)': after's change relative to before (negative: lower); '' when before is 0."""
    return f" ({100 * (after - before) / abs(before):+.1f} %)" if before != 0 else ""


def _overrides(sets: list[str]) -> dict:
    from plateflow.loader import parse_override

    out = {}
    for text in sets or ():
        try:
            name, value = parse_override(text)
        except ValueError as e:
            raise UsageError(str(e)) from None
        out[name] = value
    return out


def _set_file(path: str) -> list[str]:
    """NAME=VALUE texts from a YAML mapping of overrides."""
    import yaml

    try:
        doc = yaml.safe_load(open(path))
    except OSError as e:
        raise UsageError(f"--set-file {path}: cannot read: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise UsageError(f"--set-file {path}: not YAML: {e}") from None
    if not isinstance(doc, dict) or not all(isinstance(k, str) for k in doc):
        raise UsageError(f"--set-file {path}: expected a mapping of parameter names to values")
    return [f"{k}={yaml.safe_dump(v, default_flow_style=True).strip().removesuffix('...').strip()}" for k, v in doc.items()]


def _jsonable(v):
    import numpy as np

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
    import json

    from plateflow.compile import load_scheduled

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
        print(f"{kind}: " + (", ".join(f"{n} {list(io.shape)}" for n, io in ios.items()) or "none"))
    return 0


def _load_for_run(args):
    from plateflow.compile import load_scheduled
    from plateflow.graph import Graph

    overrides = _overrides(args.set)
    _number(args.rate, "--rate", "rate in Hz")
    _number(args.duration, "--duration", "number of seconds")
    _number(args.log_rate, "--log-rate", "rate in Hz")
    for path in args.log or []:
        if not path.endswith((".csv", ".mcap")):
            raise UsageError(f"--log {path}: expected a file name ending in .csv or .mcap (the log's format)")
        _writable(path, "--log")
    if len(set(args.log or [])) < len(args.log or []):
        raise UsageError("--log: the same file twice")
    if args.plot:
        _writable(args.plot, "--plot")
    for flag in ("cpu", "priority"):
        if getattr(args, flag) is not None and not args.realtime:
            raise UsageError(f"--{flag} goes with --realtime (a simulated run has no wall-clock deadlines)")
    sched = load_scheduled(args.graph, overrides, args.rate)
    implied = {}
    if args.seed is not None:
        seeded = [b.name for b in sched.blocks if b.param("seed") is not None]
        if not seeded:
            raise UsageError(f"--seed: no block of {args.graph} has a seed parameter")
        implied.update({f"{n}.seed": args.seed for n in seeded})
    if getattr(args, "approach", False):
        gates = [b.name for b in sched.blocks if b.type_name == "safety_gate"]
        if not gates:
            raise UsageError(f"--approach: {args.graph} has no safety_gate block")
        implied.update({f"{n}.approach": True for n in gates})
    if implied:
        sched = load_scheduled(args.graph, {**implied, **overrides}, args.rate)
    return Graph(sched, _compiled(args))


def _compiled(args) -> bool:
    """--jit: on, off, or auto (on for a simulated run of --duration COMPILE_FROM_S or more)."""
    from .run import worth_compiling

    mode = getattr(args, "jit", "off")
    if mode == "auto":
        return not args.realtime and worth_compiling(args.duration if args.duration is not None else DEFAULT_SIM_S)
    return mode == "on"


def _log_columns(graph: Graph, spec: str | None) -> list[tuple[str, str]]:
    """(column name, signal) pairs from `A,B` or `NAME=signal,...`; default the graph outputs."""
    if not spec:
        return [(n, n) for n in graph.output_specs]
    pairs = []
    for item in spec.split(","):
        col, _, sig = item.strip().rpartition("=")
        pairs.append((col or sig, sig))
    for _, sig in pairs:
        try:
            graph.reader(sig)
        except KeyError as e:
            raise UsageError(f"--signals {sig}: {e.args[0]}") from None
    return pairs


def _number(value, flag: str, what: str, positive: bool = True):
    """A command-line number that must be finite (and positive): UsageError naming the flag otherwise."""
    import math

    if value is not None and not (math.isfinite(value) and (value > 0 or not positive)):
        raise UsageError(f"{flag} {value:g}: expected a positive, finite {what}")
    return value


def _writable(path, flag: str) -> None:
    """Fail before a run, not after it, on an output file that cannot be written."""
    import os

    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise UsageError(f"{flag} {path}: cannot write there (No such file or directory: {folder})")
    if os.path.isdir(path) or not os.access(folder, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise UsageError(f"{flag} {path}: cannot write there (permission denied, or a folder)")


def _every(graph: Graph, hz: float | None, what: str) -> int:
    if hz is None:
        return 1
    every = max(1, round(graph.rate / hz))
    if hz <= 0 or abs(graph.rate / every - hz) > 1e-9 * hz:
        raise UsageError(f"{what} {hz:g} Hz: expected a rate that divides the base rate {graph.rate:g} Hz")
    return every


def _progress_bar(k: int, ticks: int, wall: float) -> None:
    if wall < 2.0:
        return
    frac = k / max(ticks, 1)
    bar = "#" * int(30 * frac)
    eta = wall * (1 - frac) / max(frac, 1e-9)
    print(f"\r  [{bar:<30}] {100 * frac:5.1f} %  {wall:5.1f} s, {eta:5.1f} s to go", end="", file=sys.stderr, flush=True)


LIVE_HZ = 30.0  # the --live view's publishing rate (the nearest divisor of the base rate)


def cmd_run(args) -> int:
    import logging
    import time

    import numpy as np

    from . import realtime
    from .ballplate.scenario import BallRun, table
    from .clock import SimClock, WallClock
    from .csvio import CsvLog, read_inputs
    from .run import run

    t_load = time.perf_counter()
    graph = _load_for_run(args)
    t_load = time.perf_counter() - t_load
    replay = None
    if getattr(args, "map", None) and not args.inputs:
        raise UsageError("--map goes with --inputs RECORDING (a rosbag2 folder, .mcap or .db3)")
    if args.inputs:
        from pathlib import Path

        from .bagreplay import is_recording, read_recording

        if not Path(args.inputs).exists():
            raise UsageError(f"--inputs {args.inputs}: no such file or folder")

        shapes = {n: io.shape for n, io in graph.input_specs.items()}
        try:
            if is_recording(args.inputs):
                defaults = {n: np.zeros(io.shape) if io.default is None else np.array(io.default, float)
                            for n, io in graph.input_specs.items()}
                replay = read_recording(args.inputs, args.map, shapes, defaults, graph.dt, args.replay)
            elif args.map:
                raise UsageError(f"--map: {args.inputs} is a CSV file, whose columns name the inputs")
            else:
                replay = read_inputs(args.inputs, shapes, graph.name)
        except (OSError, ValueError) as e:
            raise UsageError(str(e)) from None
        if replay.missing:
            print(f"note: {args.inputs} has no columns for {', '.join(replay.missing)}: held at their defaults",
                  file=sys.stderr)
        if replay.t.size > 1 and not np.allclose(np.diff(replay.t), graph.dt, rtol=1e-3, atol=0):
            print(f"note: {args.inputs}: t is not spaced by the graph period {graph.dt:g} s; "
                  "rows are fed one per tick", file=sys.stderr)
        for line in replay.notes:
            print(f"note: {line}", file=sys.stderr)
    if args.duration is not None:
        ticks = max(1, round(args.duration * graph.rate))
        if replay is not None and ticks > replay.t.size:
            print(f"note: --duration {args.duration:g} s is longer than the replay ({replay.t.size} rows, "
                  f"{replay.t.size / graph.rate:g} s): it ends there", file=sys.stderr)
            ticks = replay.t.size
    elif replay is not None:
        ticks = replay.t.size
    else:  # on the wall clock: until stopped; simulated: 10 s
        ticks = UNTIL_STOPPED if args.realtime else round(DEFAULT_SIM_S * graph.rate)
    columns = _log_columns(graph, args.signals)
    observers = []
    logs = []
    for path in args.log or []:
        try:
            if path.endswith(".mcap"):
                from plateflow import __version__

                from .mcaplog import McapLog

                meta = {"graph": args.graph, "overrides": list(args.set or []), "seed": args.seed, "rate_hz": graph.rate,
                        "signals": dict(columns), "clock": "wall" if args.realtime else "simulated",
                        "plateflow": __version__}
                logs.append(McapLog.of_graph(path, graph, columns, meta, wall_clock=args.realtime))
            else:
                logs.append(CsvLog(path, [c for c, _ in columns], [graph.shape(s) for _, s in columns]))
        except OSError as e:
            for log in logs:
                log.close()
            raise UsageError(f"cannot write {path}: {e.strerror}") from None
    if logs:
        readers = [graph.reader(s) for _, s in columns]
        dt = graph.dt

        def write_logs(k):
            values = [read() for read in readers]
            for log in logs:
                log.write(k * dt, values)

        observers.append((_every(graph, args.log_rate, "--log-rate"), write_logs))
    live = None
    if getattr(args, "live", False):
        from .live import LiveView

        try:
            live = LiveView(graph, columns, port=args.live_port)
        except Exception as e:  # the server's bind error (port taken), raised by the Rust extension
            raise UsageError(f"--live: cannot serve on 127.0.0.1:{args.live_port}: {e}") from None
        observers.append(live.observer(max(1, round(graph.rate / LIVE_HZ))))
        print(f"live: ws://127.0.0.1:{live.port} (Foxglove: open connection, Foxglove WebSocket)"
              + ("" if args.realtime else "; the simulation is paced to real time"), file=sys.stderr, flush=True)
    rec = BallRun.find(graph, ticks)
    if rec is not None:
        observers.append(rec.observer())
    elif args.plot:
        raise UsageError(f"--plot: {args.graph} is not a ball-on-plate closed loop (no ball_on_plate and reference blocks)")
    spin = getattr(args, "spin", False)
    if spin and not args.realtime:
        raise UsageError("--spin goes with --realtime")
    paced = args.realtime or live is not None
    clock = WallClock(graph.dt, spin=graph.dt if spin else 5e-4) if paced else SimClock(graph.dt)
    if not args.realtime and any(b.type_name.startswith("ros2_") for b in graph.sched.blocks):
        print(f"note: {args.graph} talks to ROS 2 over DDS; without --realtime it runs on the simulated clock, "
              "as fast as it can", file=sys.stderr)
    progress = _progress_bar if sys.stderr.isatty() and not paced else None
    logging.basicConfig(format="%(asctime)s %(name)s: %(message)s", level=logging.INFO if args.realtime else logging.WARNING)
    granted = []
    try:
        if args.realtime:
            granted, warnings = realtime.tune_process(args.cpu, args.priority)
            for warning in warnings:
                print(f"warning: {warning}", file=sys.stderr)
            until = "until Ctrl-C or SIGTERM" if ticks >= UNTIL_STOPPED else f"for {ticks / graph.rate:g} s"
            print(f"plateflow: running {graph.name} at {graph.rate:g} Hz on the wall clock {until}",
                  file=sys.stderr, flush=True)
            with realtime.hot_path():
                res = run(graph, ticks, clock, replay, observers, progress)
        else:
            with realtime.stop_on_signals():
                res = run(graph, ticks, clock, replay, observers, progress)
    finally:
        for log in logs:
            log.close()
        if live is not None:
            live.close()
    if progress is not None and res.wall_time >= 2.0:
        print(file=sys.stderr)
    print(f"{graph.name}: {res.ticks} ticks, {res.sim_time:.3f} s simulated in {res.wall_time:.3f} s wall"
          + (f" ({speed_text(res.sim_time, res.wall_time)} real time: the run loop alone; loading and compiling the graph "
             f"took {t_load:.2f} s before it)" if not args.realtime and res.wall_time > 0 else "")
          + (" (interrupted)" if res.interrupted else ""))
    if res.stopped_by:
        print(f"stopped at t = {res.sim_time:.3f} s by {res.stopped_by}: {res.stop_message}")
    rejected = {k: v for k, v in res.rejected.items() if v}
    if rejected or (replay is not None and replay.bad_cells):  # the cells were located in the notes above
        print("rejected non-finite inputs (held at the last finite value): "
              + ", ".join(f"{k} {v}" for k, v in rejected.items())
              + (f"; {replay.bad_cells} unreadable cells" if replay is not None and replay.bad_cells else ""))
    if clock.realtime:
        t = res.timing
        print(f"timing at {t['rate_hz']:g} Hz: lateness p50 {t['lateness_p50_us']:.1f} us, "
              f"p99 {t['lateness_p99_us']:.1f} us, max {t['lateness_max_us']:.1f} us; "
              f"late ticks {t['late']}, missed {t['missed']}")
        if "compute_p50_us" in t:
            print(f"compute per tick: p50 {t['compute_p50_us']:.1f} us, p99 {t['compute_p99_us']:.1f} us, "
                  f"max {t['compute_max_us']:.1f} us ("
                  + ("busy-waiting between ticks: a warm core" if spin else
                     "each tick starts after a sleep, with the caches and the core gone cold; --spin busy-waits "
                     "the whole period to keep them warm, on a core of its own") + ")")
        print("; ".join(granted))
    if res.traffic:
        print("messages: " + "; ".join(f"{b} " + ", ".join(f"{k} {v}" for k, v in tr.items())
                                     for b, tr in res.traffic.items()))
    if rec is not None:
        rec.finish(res.ticks)
    if rec is not None and rec.n:
        print(table(rec.scores()))
        if args.plot:
            from .ballplate.plot import (
                plot_run,  # matplotlib only when a plot is asked for
            )

            size = graph.params.get(f"{rec.ball}.size")
            plot_run(rec, args.plot, f"{graph.name}: {rec.kind} ({args.graph})", size)
            print(f"plot: {args.plot}")
    for path in args.log or []:
        print(f"log: {path} ({', '.join(c for c, _ in columns)})")
    return graph.blocks[res.stopped_by].exit_status if res.stopped_by else 0


def _op(args):
    from .analysis.linearize import operating_point

    try:
        return operating_point(args.graph, args.op, _overrides(args.set))
    except ValueError as e:
        text = str(e)
        raise UsageError(f"--op {args.op}: {text.removeprefix('operating point: ')}"
                         if text.startswith("operating point: ") else text) from None


def _pole_rows(s, n: int = 6) -> list[dict]:
    import numpy as np

    rows = []
    for p in s:
        if p.imag < -1e-9 or len(rows) == n:
            continue
        wn = abs(p)
        rows.append({"s": [float(p.real), float(p.imag)], "wn_hz": wn / (2 * np.pi),
                     "zeta": float(-p.real / wn) if wn else 1.0})
    return rows


def cmd_analyze(args) -> int:
    import json

    import numpy as np

    from .analysis import loop as analysis

    op = _op(args)
    signals = [x.strip() for x in args.open_at.split(",") if x.strip()]
    try:
        loops = [analysis.loop_at(op, sig) for sig in signals]
    except ValueError as e:
        raise UsageError(str(e)) from None
    cl = analysis.closed_loop(op, cut=loops[0].lifted)  # the loop model closed again: no second linearisation
    z, H, saturated = cl.z, cl.H, cl.saturated
    poles = _pole_rows(analysis.continuous_poles(z, H))
    coupling = {}
    if len(signals) > 1:
        for j, lp in enumerate(loops):
            M = analysis.mimo_loop(op, signals, [lp.w_gc])[:, :, 0]
            for i, other in enumerate(signals):
                if i != j:
                    coupling[f"{other} <- {signals[j]}"] = float(abs(M[i, j]) / abs(M[j, j]))
    out = {"graph": str(args.graph), "operating_point": op.label, "loops": [lp.as_dict() for lp in loops],
           "closed_loop_stable": cl.stable, "max_abs_z": float(np.max(np.abs(z))) if z.size else 0.0,
           "hyperperiod_s": H, "closed_loop_poles": poles, "neutral_modes": cl.neutral,
           "cross_coupling_at_crossover": coupling,
           "saturated": [{"block": b, "limit": why} for b, why in saturated]}
    if args.json:
        print(json.dumps(out, indent=2, default=float))
    else:
        kind = "single-rate model" if loops[0].lifted.single_rate else \
            f"periodic model over H = {H:g} s, fundamental response"
        print(f"{args.graph}: operating point {op.label} ({kind})")
        for lp in loops:
            print(f"  loop at {lp.signal} ({lp.rate_hz:g} Hz samples)")
            if np.max(np.abs(lp.response)) < 1e-12:
                print("    no feedback: nothing that the signal drives comes back to it (L = 0)")
                continue
            gm = "infinite" if not np.isfinite(lp.gm_db) else f"{lp.gm_db:.2f} dB at {lp.w_pc / (2 * np.pi):.3g} Hz"
            print(f"    gain margin            {gm}")
            print(f"    phase margin           {lp.pm_deg:.1f} deg at {lp.w_gc / (2 * np.pi):.3g} Hz")
            print(f"    delay margin           {lp.delay_margin_s * 1e3:.0f} ms")
            print(f"    peak sensitivity Ms    {lp.ms:.2f}")
            print(f"    closed-loop bandwidth  {lp.bandwidth_hz:.3g} Hz")
        for k, v in coupling.items():
            print(f"  cross-coupling |L {k}| / |L| at crossover: {v:.3g}")
        stable = "stable" if out["closed_loop_stable"] else "UNSTABLE"
        print(f"  closed loop {stable} (max |z| = {out['max_abs_z']:.6f} over H = {H:g} s); slowest poles:")
        for p in poles:
            print(f"    s = {p['s'][0]:8.3f} {'+' if p['s'][1] >= 0 else '-'} {abs(p['s'][1]):7.3f}j rad/s"
                  f"   (wn {p['wn_hz']:.3f} Hz, zeta {p['zeta']:.2f})")
        if cl.neutral:
            print(f"  neutral modes (|z| = 1, neither moved nor seen by the loop): {', '.join(cl.neutral)}")
        print("  limits active at the operating point: "
              + ("; ".join(f"{b}: {why}" for b, why in saturated) or "none"))
    if args.bode or args.nyquist:
        from .analysis.plots import plot_bode, plot_nyquist

        lp = loops[0]
        title = f"{args.graph}: loop at {lp.signal}, operating point {op.label}"
        if args.bode:
            plot_bode(lp, args.bode, title)
            print(f"bode: {args.bode}", file=sys.stderr if args.json else sys.stdout)
        if args.nyquist:
            plot_nyquist(lp, args.nyquist, title)
            print(f"nyquist: {args.nyquist}", file=sys.stderr if args.json else sys.stdout)
    return 0


def cmd_sweep(args) -> int:
    import json

    import numpy as np

    from .analysis import loop as analysis

    op = _op(args)
    try:
        freqs = [float(f) for f in args.freqs.split(",")]
    except ValueError:
        raise UsageError(f"--freqs {args.freqs!r}: expected comma-separated frequencies in Hz") from None
    import math

    if not freqs or not all(math.isfinite(f) and f > 0 for f in freqs):
        raise UsageError("--freqs: expected positive, finite frequencies in Hz")
    _number(args.amplitude, "--amplitude", "amplitude")
    if not 1 <= args.periods <= 1000:
        raise UsageError(f"--periods {args.periods}: expected 1 to 1000 periods")
    try:
        points = analysis.sweep(op, args.inject, freqs, args.amplitude, args.periods)
        loop = analysis.loop_at(op, args.inject)
    except analysis.FrequencyError as e:
        raise UsageError(f"--freqs {e}") from None
    except ValueError as e:
        raise UsageError(str(e)) from None
    rows = []
    for p in points:
        rows.append({"f_hz": p.f_hz, "requested_hz": p.requested_hz, "measured_db": 20 * np.log10(abs(p.measured)),
                     "measured_deg": float(np.degrees(np.angle(p.measured))),
                     "predicted_db": 20 * np.log10(abs(p.predicted)),
                     "predicted_deg": float(np.degrees(np.angle(p.predicted))),
                     "error_db": 20 * np.log10(abs(p.measured) / abs(p.predicted)),
                     "error_deg": float(np.degrees(np.angle(p.measured / p.predicted)))})
    if args.json:
        print(json.dumps({"graph": str(args.graph), "inject": args.inject, "amplitude": args.amplitude,
                          "operating_point": op.label, "points": rows}, indent=2, default=float))
    else:
        print(f"{args.graph}: sine sweep at {args.inject}, amplitude {args.amplitude:g}, from {op.label}")
        print("     f (Hz)   measured |L| (dB), phase (deg)   predicted        error")
        for r in rows:
            print(f"  {r['f_hz']:9.4f}   {r['measured_db']:8.2f} {r['measured_deg']:8.1f}"
                  f"          {r['predicted_db']:8.2f} {r['predicted_deg']:8.1f}   {r['error_db']:+.2f} dB {r['error_deg']:+.1f} deg")
        moved = [(r["requested_hz"], r["f_hz"]) for r in rows if abs(r["f_hz"] - r["requested_hz"]) > 1e-9 * r["f_hz"]]
        if moved:
            print("  moved to fit a whole number of samples in the measured periods: "
                  + ", ".join(f"{a:g} -> {b:.4f} Hz" for a, b in moved))
    if args.bode:
        from .analysis.plots import plot_bode

        plot_bode(loop, args.bode, f"{args.graph}: loop at {args.inject}, operating point {op.label}", points)
        print(f"bode: {args.bode}", file=sys.stderr if args.json else sys.stdout)
    return 0


FAULT_AFTER = 2.0  # s into the emulation: the runner is balancing by then
FAULTS = {
    "none": [],
    "joint-jump": [("states.fault", "jump"), ("states.fault_after", FAULT_AFTER)],
    "joint-offset": [("states.fault", "offset"), ("states.fault_after", FAULT_AFTER)],
    "duplicate-names": [("states.fault", "duplicate"), ("states.fault_after", FAULT_AFTER)],
    "joint-bias": [("states.fault", "bias"), ("states.fault_after", FAULT_AFTER), ("states.fault_value", 0.1)],
    "joint-drift": [("states.fault", "drift"), ("states.fault_after", FAULT_AFTER), ("states.fault_value", 0.05)],
    "freeze": [("states.fault", "freeze"), ("states.fault_after", FAULT_AFTER)],
    "protective-stop": [("status.fault", "protective_stop"), ("status.fault_after", FAULT_AFTER),
                        ("status.fault_for", 2.0)],
    "no-status": [("status.fault", "silent")],
    "future-stamp": [("states.fault", "future_stamp"), ("states.fault_after", FAULT_AFTER)],
    "ball-outlier": [("tracker.fault", "outlier"), ("tracker.fault_after", FAULT_AFTER)],
    "silence": [("states.fault", "silent")],
    "wrong-ball-frame": [("tracker.frame", "base")],
    "upside-down": [(f"{block}.q0", "[0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, "
                                    "-1.5707963267948966, 0]") for block in ("firmware", "command")],
}
FAULT_DOCS = {
    "none": "a healthy driver and tracker",
    "joint-jump": f"from {FAULT_AFTER:g} s, wrist_1 1 rad off for 20 ms every 0.53 s",
    "joint-offset": f"from {FAULT_AFTER:g} s, wrist_1 reported 1 rad off for good",
    "duplicate-names": f"from {FAULT_AFTER:g} s, wrist_1 named twice in every joint state",
    "joint-bias": f"from {FAULT_AFTER:g} s, wrist_1 reported 0.1 rad off (states.fault_value, states.fault_joint)",
    "joint-drift": f"from {FAULT_AFTER:g} s, wrist_1's reading drifts at 0.05 rad/s (states.fault_value)",
    "freeze": f"from {FAULT_AFTER:g} s, the joint states report a frozen arm",
    "protective-stop": f"from {FAULT_AFTER:g} s for 2 s, the safety mode is PROTECTIVE_STOP, the program stopped",
    "no-status": "no robot mode, safety mode or program state topics (an older driver)",
    "future-stamp": f"at {FAULT_AFTER:g} s, 50 ms of joint states stamped 1000 s ahead, wrist_1 0.2 rad off",
    "ball-outlier": f"at {FAULT_AFTER:g} s, one ball sample at x = 5 m",
    "silence": "no joint states at all",
    "wrong-ball-frame": "the tracker stamps its points frame_id 'base'",
    "upside-down": "the arm starts with wrist_2 at -pi/2: the plate faces down",
}


def cmd_emulate(args) -> int:
    """`plateflow run EMULATOR --realtime`, for as long as it is let run."""
    sets = [f"{k}={v}" for k, v in FAULTS[args.fault]] + list(args.set or [])  # the user's --set win
    ns = argparse.Namespace(graph=args.graph, set=sets, duration=args.duration, realtime=True, inputs=None, spin=False,
                            replay="causal",
                            log=args.log, signals=None, log_rate=args.log_rate, map=None, live=False, seed=None, plot=None, rate=None,
                            cpu=None, priority=None)
    return cmd_run(ns)


def cmd_plot(args) -> int:
    from .logs import plot_log, read_log

    _writable(args.output, "--output")
    names = [n.strip() for n in args.signals.split(",")] if args.signals else None
    try:
        log = read_log(args.log)
        if "recovered" in log.meta:
            print(f"note: {log.meta['recovered']}", file=sys.stderr)
        drawn = plot_log(log, args.output, names, f"{args.log}" + (f" ({log.meta['graph']})" if "graph" in log.meta else ""))
    except (OSError, ValueError) as e:
        raise UsageError(str(e)) from None
    print(f"plot: {args.output} ({', '.join(drawn)}; {log.t.size} samples, t {log.t[0]:g} to {log.t[-1]:g} s)")
    return 0


def _study_client(args, study):
    from .study.engine import client_for

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected 1 or more")
    scheduler = args.scheduler or study.scheduler
    try:
        client = client_for(scheduler, args.workers, dashboard=not args.no_dashboard)
    except (OSError, TimeoutError, ValueError) as e:
        raise UsageError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: "
                         + "; ".join(str(e).splitlines())[:200] + ")") from None
    if client.dashboard_link and not args.no_dashboard:
        print(f"dashboard: {client.dashboard_link}", file=sys.stderr)
    return client


def cmd_study(args) -> int:
    from .study import report
    from .study.engine import close, run_study
    from .study.spec import StudyError, load_study

    try:
        study = load_study(args.study)
    except StudyError as e:
        raise UsageError(str(e)) from None
    out = args.out or f"{Path(args.study).stem}.results"
    if not args.summary:
        print(f"study {study.path}: {len(study.cells)} parameter sets x {len(study.scenarios)} scenarios x "
              f"{study.seeds} seeds = {study.runs} runs" + (" (and the margins of each set)" if study.margins else "")
              + f", into {out}", file=sys.stderr)
        client = _study_client(args, study)
        try:
            res = run_study(study, out, client, progress=sys.stderr.isatty() or args.progress)
        finally:
            close(client)
        print(f"{res.runs} runs in {res.wall_s:.1f} s ({res.runs / max(res.wall_s, 1e-9):.1f} runs/s)"
              + (f", {res.skipped} already in {out}" if res.skipped else "") + (f", {res.analysed} analyses" if res.analysed else ""))
        for reason, n in res.why.items():
            print(f"  {n} runs again: {reason}")
        if res.interrupted:
            print(f"interrupted: rerun the same command to do the rest ({out} keeps every finished batch)")
            return 130
    if args.plot:
        for path in report.plot(study, out, args.plot):
            print(f"plot: {path}")
    print(report.summary(study, out))
    failed = report.failed_rows(study, out)
    if failed:
        print(f"plateflow study: {failed} runs failed (the reasons above); a rerun tries them again", file=sys.stderr)
        return 1
    return 0


def cmd_tune(args) -> int:
    import yaml

    from .study.engine import close
    from .study.spec import StudyError, load_study
    from .study.tune import load_tuning, robustness_table, shown, tune

    try:
        study = load_study(args.study)
        if study.tune is None:
            raise StudyError(f"{args.study}: no tune: section (params:, objective:, constraints:, trials:)")
        tuning = load_tuning(study, study.tune)
    except StudyError as e:
        raise UsageError(str(e)) from None
    if args.trials is not None:
        if args.trials < 1:
            raise UsageError(f"--trials {args.trials}: expected 1 or more")
        tuning.trials = args.trials
    _writable(args.out, "--out")
    per_trial = len(study.cells) * len(study.scenarios) * study.seeds
    print(f"tune {study.path}: {', '.join(tuning.params)} over {len(study.cells)} cells x {len(study.scenarios)} scenarios "
          f"x {study.seeds} seeds = {per_trial} runs a trial" + (" and the margins of each cell" if study.margins else "")
          + f"; {tuning.trials} trials", file=sys.stderr)
    client = _study_client(args, study)
    try:
        _, best = tune(study, tuning, client, seed=study.seed, log=lambda line: print(line, flush=True))
        if best is None:
            print("no trial met every constraint: nothing written")
            return 1
        values = {k: float(v) for k, v in best.params.items()}
        print(f"best trial {best.number}: " + ", ".join(f"{k}={v:.4g}" for k, v in values.items())
              + "; its whole robustness set again, from scratch, beside the defaults:")
        table, figures = robustness_table(study, tuning, client, {"defaults": {}, "tuned": values})
    finally:
        close(client)
    print(table)
    d, t = figures["defaults"]["objective"], figures["tuned"]["objective"]
    if math.isfinite(d) and math.isfinite(t):
        show = lambda v: shown(v, tuning.metric)  # noqa: E731
        verdict = "beats" if t < d else "matches" if t == d else "does not beat"
        print(f"tuned {verdict} the defaults: worst {tuning.metric} {show(t)} against {show(d)}{change_text(d, t)}")
    with open(args.out, "w") as f:
        f.write(f"# plateflow tune {args.study}: trial {best.number}; use with plateflow run GRAPH --set-file {args.out}\n")
        yaml.safe_dump(values, f, sort_keys=False)
    print(f"overrides: {args.out}")
    return 0


def cmd_draw(args) -> int:
    from plateflow.compile import load_scheduled

    from . import draw

    sched = load_scheduled(args.graph, _overrides(args.set))
    print(draw.to_mermaid(sched) if args.mermaid else draw.to_dot(sched), end="")
    return 0


def _units_text(unit) -> str:
    if isinstance(unit, (list, tuple)):
        return "[" + ", ".join(unit) + "]" if len(set(unit)) > 1 else unit[0]
    return "generic (the unit of what feeds it)" if unit == "*" else unit


def _shape_text(cls, shape) -> str:
    if isinstance(shape, str):
        return f"shape from parameter {shape}" if cls.param(shape) else "shape set by the parameters"
    if shape == ():
        return "scalar"
    return "[" + ", ".join(str(n) for n in shape) + "]"


def _first_paragraph(doc: str | None) -> str:
    lines = []
    for line in (doc or "").strip().splitlines():
        if not line.strip():
            break
        lines.append(line.strip())
    return " ".join(lines)


def cmd_blocks(args) -> int:
    from pathlib import Path

    from plateflow import registry

    for item in args.imports or ():
        try:
            registry.import_module(item, Path.cwd())
        except registry.ImportFailed as e:
            raise UsageError(f"--import {item}: {e}") from None
    if args.type:
        try:
            cls = registry.block_class(args.type)
        except registry.ImportFailed as e:
            raise UsageError(f"blocks {args.type}: {e}") from None
        if cls is None:
            raise UsageError(f"blocks {args.type}: no such block type (known: {', '.join(registry.known_types())})")
        types, problems = {args.type: cls}, []
    else:
        types, problems = registry.all_types()
    for name in sorted(types):
        cls = types[name]
        print(f"{name}  [{registry.origin(name)}]")
        print(f"    {_first_paragraph(cls.__doc__)}")
        for kind, ports in (("in", cls.inputs), ("out", cls.outputs)):
            for p in ports:
                unit = p.unit
                if isinstance(unit, str) and unit.startswith("$"):
                    unit = f"unit from parameter {unit[1:]}"
                else:
                    unit = _units_text(unit)
                print(f"    {kind:3s} {p.name}: {_shape_text(cls, p.shape)}, {unit}" + (f". {p.doc}" if p.doc else ""))
        for p in cls.params:
            print(f"    par {p.describe()}")
    for line in problems:
        print(f"plateflow: {line}", file=sys.stderr)
    return 2 if problems else 0


def cmd_schema(args) -> int:
    import json

    from plateflow.schema import graph_schema

    text = json.dumps(graph_schema(), indent=1)
    if args.output:
        try:
            with open(args.output, "w") as f:
                f.write(text + "\n")
        except OSError as e:
            raise UsageError(f"--output {args.output}: {e.strerror}") from None
    else:
        print(text)
    return 0


COMMANDS = (
    ("check", "validate a graph file and print its execution order"),
    ("run", "run a graph on the simulated clock or in real time (sim, replay or robot)"),
    ("analyze", "linearise a graph: margins, poles, Bode and Nyquist of the loop opened at a signal"),
    ("sweep", "measure the loop's frequency response with sines injected in the simulation"),
    ("emulate-robot", "play the UR driver and the ball tracker over DDS, driven by the simulator"),
    ("plot", "redraw a run's plots from its log (CSV or MCAP), or the signals named"),
    ("study", "many runs over parameters, seeds and scenarios on a Dask cluster, into Parquet; summary and plots"),
    ("tune", "search gains with Optuna over a robustness set on the Dask cluster, under margin and run constraints"),
    ("draw", "print the block diagram as Graphviz DOT or Mermaid"),
    ("blocks", "list the block types with their ports, parameters and origin"),
    ("schema", "print the JSON Schema of graph files (for an editor's YAML language server)"),
)
EXAMPLES = """examples:
  plateflow run graphs/sim_closed_loop.yaml --plot step.png       the closed loop, simulated
  plateflow check graphs/ball_on_plate_pid.yaml                   is the graph well formed?
  plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u
  python -m pytest -q                                             the tests (from a clone)
"""


def _overview() -> str:
    width = max(len(c) for c, _ in COMMANDS)
    rows = "\n".join(f"  {c:<{width}}  {d}" for c, d in COMMANDS)
    return (f"usage: plateflow COMMAND [options]   (plateflow COMMAND --help for its options)\n\n"
            f"Block-diagram dataflow for real-time robot control.\n\ncommands:\n{rows}\n\n{EXAMPLES}")


def parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(prog="plateflow", description="Block-diagram dataflow for real-time robot control.",
                                 epilog=EXAMPLES, formatter_class=fmt)
    ap.add_argument("--version", action="version", version=f"plateflow {__version__}")
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND")
    helps = dict(COMMANDS)

    def command(name, examples):
        return sub.add_parser(name, help=helps[name], description=helps[name], formatter_class=fmt,
                              epilog="examples:\n" + "\n".join(f"  {e}" for e in examples))

    def graph_cmd(name, examples):
        p = command(name, examples)
        p.add_argument("graph", help="YAML graph file (graphs/NAME.yaml also finds a shipped graph from any folder)")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="override a parameter (pid_x.kp=1.5, or a shared one: kp=1.5); repeatable")
        p.add_argument("--set-file", metavar="FILE.yaml",
                       help="overrides from a YAML mapping NAME: VALUE (as plateflow tune writes); --set wins")
        return p

    p = graph_cmd("check", ["plateflow check graphs/ball_on_plate_pid.yaml",
                            "plateflow check graphs/sim_closed_loop.yaml --set ctl.kp=1.0 --json"])
    p.add_argument("--json", action="store_true", help="print the resolved graph (blocks, parameters, wires) as JSON")
    p.set_defaults(fn=cmd_check)

    p = graph_cmd("run", ["plateflow run graphs/sim_closed_loop.yaml --plot step.png",
                          "plateflow run graphs/sim_closed_loop.yaml --set reference.kind=circle --duration 20",
                          "plateflow run graphs/ball_on_plate_pid.yaml --inputs graphs/examples/step_replay.csv --log out.csv",
                          "plateflow run graphs/robot_ros2.yaml --realtime --priority 50 --cpu 1"])
    p.add_argument("--duration", type=float, default=None,
                   help="seconds to run (default: 10 s simulated, the replay file's length, or with --realtime "
                        "until Ctrl-C or SIGTERM)")
    p.add_argument("--realtime", action="store_true", help="tick on the wall clock at the base rate (default: simulated, as fast as it goes)")
    p.add_argument("--inputs", metavar="IN.csv|REC",
                   help="replay a CSV file (one row per tick into the graph inputs) or a ROS 2 recording (a rosbag2 "
                        "folder, .mcap or .db3; on its own time stamps, see --map)")
    p.add_argument("--map", metavar="TOPIC=INPUT,...",
                   help="with --inputs RECORDING: the topic (TOPIC.FIELD, TOPIC:age, TOPIC:seq) each graph input comes "
                        "from (default: /NAME for input NAME)")
    p.add_argument("--replay", choices=("causal", "nearest"), default="causal",
                   help="with --inputs RECORDING: each tick takes the latest sample stamped at or before it "
                        "(causal, default), or the one nearest it (up to half a tick ahead)")
    p.add_argument("--log", metavar="OUT.csv|OUT.mcap", action="append",
                   help="write t and the logged signals, one row per logged tick (CSV), or as ROS 2 messages in an MCAP "
                        "file (.mcap: Foxglove, PlotJuggler, ros2 bag); repeatable (both formats from one run)")
    p.add_argument("--signals", metavar="A,B",
                   help="signals to log by dotted name, or COLUMN=signal (default: the graph outputs)")
    p.add_argument("--log-rate", type=float, metavar="HZ", help="log at this rate, a divisor of the base rate (default: every tick)")
    p.add_argument("--seed", type=int, help="seed of every block with a `seed` parameter (camera noise, dropouts)")
    p.add_argument("--plot", metavar="FILE.png", help="plot a ball-on-plate run: path, x and y, tilts, wrist joints")
    p.add_argument("--live", action="store_true",
                   help=f"serve the run to Foxglove while it runs (WebSocket on 127.0.0.1, the logged signals and a 3D "
                        f"scene at {LIVE_HZ:g} Hz); a simulation is then paced to real time")
    p.add_argument("--live-port", type=int, default=8765, metavar="PORT", help="the --live server's port (default 8765; 0: any free one)")
    p.add_argument("--rate", type=float, metavar="HZ",
                   help="run the schedule at this base rate (every block's rate scales with it)")
    p.add_argument("--cpu", type=int, help="with --realtime: pin the process to this CPU (Linux)")
    p.add_argument("--priority", type=int, help="with --realtime: SCHED_FIFO priority 1-99, where the OS allows (Linux)")
    p.add_argument("--spin", action="store_true",
                   help="with --realtime: busy-wait the whole period instead of sleeping (a warm core; give it a CPU of its own)")
    p.add_argument("--approach", action="store_true",
                   help="on the robot: if the arm is away from home, move it there slowly first instead of refusing "
                        "(sets approach: true on the safety gate)")
    p.add_argument("--jit", choices=("auto", "on", "off"), default="auto",
                   help="run the rig blocks' and the wrist IK's numba kernels (same results, about 2x the simulated speed; "
                        "0.55 s to load, more the first time); auto: on for simulated runs of 100 s or more")
    p.set_defaults(fn=cmd_run)

    emulator = "graphs/robot_emulator.yaml"
    p = command("emulate-robot", ["plateflow emulate-robot", "plateflow emulate-robot --set ball.x0=[0.05,0,0,0] --log emu.csv"])
    p.add_argument("graph", nargs="?", default=emulator, help=f"emulator graph (default {emulator})")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="override a parameter; repeatable")
    p.add_argument("--duration", type=float, default=None, help="seconds (default: until SIGINT or SIGTERM)")
    p.add_argument("--log", metavar="OUT.csv|OUT.mcap", action="append",
                   help="log the emulator's outputs (true ball state, joints), as CSV or MCAP; repeatable")
    p.add_argument("--log-rate", type=float, metavar="HZ", help="log at this rate, a divisor of the base rate")
    p.add_argument("--fault", choices=list(FAULTS), default="none",
                   help="play a fault for the runner's safety checks: " + "; ".join(f"{k}: {d}" for k, d in FAULT_DOCS.items()))
    p.set_defaults(fn=cmd_emulate)

    p = graph_cmd("analyze", ["plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u --bode bode.png",
                              "plateflow analyze graphs/sim_closed_loop.yaml --open-at ctl.pid_x.u,ctl.pid_y.u --op sim:5 --json"])
    p.add_argument("--open-at", required=True, metavar="BLOCK.PORT[,BLOCK.PORT]",
                   help="scalar signal(s) where the loop is opened (several: each in turn, and their coupling)")
    p.add_argument("--op", default="home", help="operating point: home, or sim:T (the state after T s of simulation)")
    p.add_argument("--bode", metavar="FILE.png", help="write the Bode plot of the loop, margins marked")
    p.add_argument("--nyquist", metavar="FILE.png", help="write the Nyquist plot of the loop, with 1/Ms around -1")
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    p.set_defaults(fn=cmd_analyze)

    p = graph_cmd("sweep", ["plateflow sweep graphs/sim_closed_loop.yaml --inject ctl.pid_x.u --freqs 0.3,0.5,1,2 --bode sweep.png"])
    p.add_argument("--inject", required=True, metavar="BLOCK.PORT", help="scalar signal the sine is added to")
    p.add_argument("--freqs", required=True, metavar="F1,F2,...", help="frequencies (Hz)")
    p.add_argument("--amplitude", type=float, default=0.005, help="sine amplitude, in the signal's unit (default 0.005)")
    p.add_argument("--periods", type=int, default=4, help="periods measured at each frequency (default 4)")
    p.add_argument("--op", default="home", help="operating point the sweep starts from: home, or sim:T")
    p.add_argument("--bode", metavar="FILE.png", help="predicted Bode plot with the measured points")
    p.add_argument("--json", action="store_true", help="print the points as JSON")
    p.set_defaults(fn=cmd_sweep)

    p = command("plot", ["plateflow plot run.mcap", "plateflow plot out.csv --signals q_target,X_est -o targets.png"])
    p.add_argument("log", help="a run log written by plateflow run --log (OUT.csv or OUT.mcap)")
    p.add_argument("--signals", metavar="A,B", help="the signals to draw (default: all; a ball run's path first)")
    p.add_argument("--output", "-o", metavar="FILE.png", default="run.png", help="the PNG to write (default: run.png)")
    p.set_defaults(fn=cmd_plot)

    p = command("study", ["plateflow study studies/robustness.yaml", "plateflow study studies/gains.yaml --plot plots/",
                          "plateflow study studies/gains.yaml --summary",
                          "plateflow study studies/robustness.yaml --scheduler tcp://10.0.0.5:8786"])
    p.add_argument("study", help="a study file (studies/*.yaml: graph, scenarios, vary, seeds, metrics)")
    p.add_argument("--out", metavar="DIR", help="the results folder of Parquet files (default: STUDY.results); a rerun "
                                                "does only the runs not yet there")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster (tcp://host:8786; default: the study "
                                                          "file's, else a LocalCluster with a worker per core)")
    p.add_argument("--workers", type=int, metavar="N", help="the LocalCluster's worker processes (default: one per core)")
    p.add_argument("--summary", action="store_true", help="no runs: the summary (and with --plot the plots) of what the "
                                                          "results folder holds")
    p.add_argument("--plot", metavar="DIR", help="also draw each metric against each varied parameter into DIR")
    p.add_argument("--progress", action="store_true", help="show the progress bar even when stderr is not a terminal")
    p.add_argument("--no-dashboard", action="store_true", help="start the LocalCluster without its dashboard")
    p.set_defaults(fn=cmd_study)

    p = command("tune", ["plateflow tune studies/tune_gains.yaml",
                         "plateflow run graphs/sim_closed_loop.yaml --set-file tuned.yaml --set reference.kind=circle"])
    p.add_argument("study", help="a study file with a tune: section (the robustness set is its vary:)")
    p.add_argument("--out", metavar="FILE.yaml", default="tuned.yaml", help="the overrides file of the best trial "
                                                                             "(default tuned.yaml)")
    p.add_argument("--trials", type=int, metavar="N", help="trials (default: the file's)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask cluster (default: a LocalCluster)")
    p.add_argument("--workers", type=int, metavar="N", help="the LocalCluster's worker processes (default: one per core)")
    p.add_argument("--no-dashboard", action="store_true", help="start the LocalCluster without its dashboard")
    p.set_defaults(fn=cmd_tune)

    p = graph_cmd("draw", ["plateflow draw graphs/ball_on_plate_pid.yaml | dot -Tpng -o controller.png",
                           "plateflow draw graphs/sim_closed_loop.yaml --mermaid"])
    p.add_argument("--mermaid", action="store_true", help="print Mermaid (for Markdown) instead of DOT")
    p.set_defaults(fn=cmd_draw)

    p = command("blocks", ["plateflow blocks", "plateflow blocks pid",
                           "plateflow blocks --import examples/custom_block/slew_limiter.py slew_limiter"])
    p.add_argument("type", nargs="?", help="one block type (default: all)")
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE|FILE.py",
                   help="also list the types a module of your own registers (as a graph's imports:); repeatable")
    p.set_defaults(fn=cmd_blocks)

    p = command("schema", ["plateflow schema > graph.schema.json",
                           "# first line of a graph file: # yaml-language-server: $schema=graph.schema.json"])
    p.add_argument("--output", "-o", metavar="FILE.json", help="write to a file instead of standard output")
    p.set_defaults(fn=cmd_schema)
    return ap


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(_overview(), end="")
        return 2
    args, extra = parser().parse_known_args(argv)
    if extra:
        loose = [a for a in (getattr(args, "set", None) or []) if "=" not in a]
        hint = f" (--set takes NAME=VALUE in one word: --set {loose[0]}={extra[0]})" if loose else ""
        print(f"plateflow {args.cmd or ''}: unexpected argument{'s' if len(extra) > 1 else ''} "
              f"{' '.join(extra)}{hint}", file=sys.stderr)
        return 2
    if args.cmd is None:
        print(_overview(), end="")
        return 2
    try:
        if getattr(args, "set_file", None):
            args.set = _set_file(args.set_file) + list(args.set or [])
        if getattr(args, "graph", None):
            from plateflow.loader import shipped

            args.graph = str(shipped(args.graph))
        return args.fn(args)
    except GraphError as e:
        print(str(e), file=sys.stderr)
        return 2
    except UsageError as e:
        print(f"plateflow: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C outside a run's own handling (loading, a summary): stop quietly
        print("plateflow: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
