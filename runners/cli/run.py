"""`plateflow run`: a graph on the simulated clock or in real time, fed by defaults, a CSV or a
recording, logged, plotted, served live; the run's report."""

from __future__ import annotations

import sys
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from plateflow.graph import Graph

from .options import DEFAULT_SIM_S, UNTIL_STOPPED, UsageError, _every, _number, _overrides, _writable, speed_text
from .progress import progress_bar, progress_lines

SLOW_COMPILE_S = 2.0  # building a compiled graph slower than this: numba compiled its kernels (say so)


def _check_options(args) -> None:
    """The options that need no graph: numbers, log files, and the wall clock's own flags."""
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
    if getattr(args, "spin", False) and not args.realtime:
        raise UsageError("--spin goes with --realtime")


def _load_for_run(args):
    """The graph, with --set, --seed and --approach, compiled as --jit says (see _compiled)."""
    from plateflow.compile import load_scheduled
    from plateflow.graph import Graph

    overrides = _overrides(args.set)
    _check_options(args)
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
    compiled, t0 = _compiled(args), time.perf_counter()
    if compiled and args.realtime and getattr(args, "jit", "off") == "auto":  # start now, compiled or not
        from plateflow.runners.fixedrate.kernels_ahead import start_now

        graph, child = start_now(sched, lambda: load_scheduled(args.graph, {**implied, **overrides}, args.rate), args.graph,
                                 list(args.set or []), getattr(args, "cpu", None))
        if child is not None:
            print(f"plateflow: the blocks' kernels are not compiled yet (the first run after an install, or a kernel's "
                  f"file changed): this run starts now and runs every block in Python; a background process (pid "
                  f"{child.pid}, nice 19) compiles them for the next run (plateflow check GRAPH --compile does it "
                  "ahead; --jit on waits for them)", file=sys.stderr)
        return graph
    graph = Graph(sched, compiled)
    if compiled and (took := time.perf_counter() - t0) > SLOW_COMPILE_S:  # numba compiling, once after an install
        print(f"plateflow: compiled the blocks' kernels in {took:.1f} s, once: they are cached, and later runs load "
              "them in under a second (--jit off runs every block in Python)", file=sys.stderr)
    return graph

def _compiled(args) -> bool:
    """--jit: on, off, or auto: on for a real-time run (the kernels load before the first tick,
    and every tick's deadline gains from them) and for a simulated run of --duration
    COMPILE_FROM_S or more."""
    from plateflow.runners.fixedrate.run import worth_compiling

    mode = getattr(args, "jit", "off")
    if mode == "auto":
        return args.realtime or worth_compiling(args.duration if args.duration is not None else DEFAULT_SIM_S)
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

LIVE_HZ = 30.0  # the --live view's publishing rate (the nearest divisor of the base rate)


def cmd_run(args) -> int:
    """`plateflow run`: load, choose the clock, set up the logs and views, run, report. A stop
    signal after the run loop has ended is noted, not obeyed (the loop's stop_on_signals(keep=True)
    leaves its handlers in place); plateflow.runners.cli.main restores the handlers for a caller in
    the same process."""
    from plateflow.runners.recordings.signallog import start_writer

    writers = [start_writer() for _ in args.log or []]  # their imports overlap the graph's loading
    t_load = time.perf_counter()
    graph = _load_for_run(args)
    t_load = time.perf_counter() - t_load
    replay = _replay(args, graph)
    ticks = _ticks(args, graph, replay)
    sinks = _Sinks(args, graph, ticks, writers)
    clock = _clock(args, graph, sinks.live is not None)
    res, granted = _run(args, graph, ticks, clock, replay, sinks)
    _report_run(args, graph, res, replay, clock, granted, t_load)
    return _finish(args, graph, res, sinks, ticks)


def _replay(args, graph: Graph):
    """--inputs: a CSV file on the tick grid or a ROS 2 recording on its own stamps (None: the defaults)."""
    if getattr(args, "map", None) and not args.inputs:
        raise UsageError("--map goes with --inputs RECORDING (a rosbag2 folder, .mcap or .db3)")
    if not args.inputs:
        return None
    from pathlib import Path

    import numpy as np

    from plateflow.runners.recordings.bagreplay import is_recording, read_recording
    from plateflow.runners.recordings.csvfile import on_tick_grid, read_inputs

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
            replay = on_tick_grid(read_inputs(args.inputs, shapes, graph.name, tuple(graph.output_specs)), graph.dt)
    except (OSError, ValueError) as e:
        raise UsageError(str(e)) from None
    if replay.missing:
        print(f"note: {args.inputs} has no columns for {', '.join(replay.missing)}: held at their defaults", file=sys.stderr)
    for line in replay.notes:
        print(f"note: {line}", file=sys.stderr)
    return replay


def _ticks(args, graph: Graph, replay) -> int:
    """The run's length in base ticks: --duration (at most the replay's), the replay's, or the default
    (on the wall clock until stopped; simulated, DEFAULT_SIM_S)."""
    if args.duration is not None:
        ticks = max(1, round(args.duration * graph.rate))
        if replay is not None and ticks > replay.t.size:
            print(f"note: --duration {args.duration:g} s is longer than the replay ({replay.t.size} rows, "
                  f"{replay.t.size / graph.rate:g} s): it ends there", file=sys.stderr)
            ticks = replay.t.size
        return ticks
    if replay is not None:
        return replay.t.size
    return UNTIL_STOPPED if args.realtime else round(DEFAULT_SIM_S * graph.rate)


class _Sinks:
    """What watches the run: the --log files, the --live view and the ball-on-plate recorder, as the
    run loop's observers."""

    def __init__(self, args, graph: Graph, ticks: int, writers):
        from plateflow.runners.ballplate.scenario import BallRun

        self.rec = BallRun.find(graph, ticks, until_stopped=ticks >= UNTIL_STOPPED)
        if self.rec is None and args.plot:
            raise UsageError(f"--plot: {args.graph} is not a ball-on-plate closed loop (no ball_on_plate and reference blocks)")
        self.columns = _log_columns(graph, args.signals)
        self.observers, self.logs, self.live, self.failed = [], [], None, {}
        every = _every(graph, args.log_rate, "--log-rate") if args.log_rate else None
        for path, writer in zip(args.log or [], writers):
            self._open_log(args, graph, path, writer, every)
        if getattr(args, "live", False):
            self._serve(args, graph)
        if self.rec is not None:
            self.observers.append(self.rec.observer())

    def _open_log(self, args, graph: Graph, path: str, writer, every) -> None:
        from plateflow import __version__
        from plateflow.runners.recordings.signallog import SignalLog

        meta = {"graph": args.graph, "overrides": list(args.set or []), "seed": args.seed, "rate_hz": graph.rate,
                "signals": dict(self.columns), "clock": "wall" if args.realtime else "simulated", "plateflow": __version__}
        try:
            self.logs.append(SignalLog(path, graph, self.columns, meta, wall_clock=args.realtime, every=every, writer=writer))
        except OSError as e:
            _close_logs(self.logs)
            raise UsageError(f"cannot write {path}: {e.strerror}") from None
        self.observers.extend(self.logs[-1].observers())

    def _serve(self, args, graph: Graph) -> None:
        from plateflow.runners.recordings.live_view import LiveView

        try:
            self.live = LiveView(graph, self.columns, port=args.live_port)
        except Exception as e:  # the server's bind error (port taken), raised by the Rust extension
            raise UsageError(f"--live: cannot serve on 127.0.0.1:{args.live_port}: {e}") from None
        self.observers.append(self.live.observer(max(1, round(graph.rate / LIVE_HZ))))
        print(f"live: ws://127.0.0.1:{self.live.port} (Foxglove: open connection, Foxglove WebSocket)"
              + ("" if args.realtime else "; the simulation is paced to real time"), file=sys.stderr, flush=True)

    def close(self, ticks: int | None) -> None:
        """Close the logs (`ticks`: the run's, when it ended) and the view; self.failed: {path: what went wrong}."""
        self.failed = _close_logs(self.logs, ticks)
        if self.live is not None:
            self.live.close()


def _clock(args, graph: Graph, live: bool):
    """The wall clock for --realtime or --live (paced), else the simulated clock."""
    from plateflow.runners.fixedrate.clock import SimClock, WallClock

    spin = getattr(args, "spin", False)
    if not args.realtime and any(b.type_name.startswith("ros2_") for b in graph.sched.blocks):
        print(f"note: {args.graph} talks to ROS 2 over DDS; without --realtime it runs on the simulated clock, "
              "as fast as it can", file=sys.stderr)
    if not (args.realtime or live):
        return SimClock(graph.dt)
    catch_up = getattr(args, "catch_up", 0.0)  # emulate-robot's: the plant's time is the wall's
    return WallClock(graph.dt, spin=graph.dt if spin else 5e-4, catch_up=catch_up)


def _run(args, graph: Graph, ticks: int, clock, replay, sinks: _Sinks):
    """The run loop, with the process tuned for the wall clock; (result, what the OS granted). The logs
    and the view are closed whatever happens; the logs that failed are in sinks.failed."""
    import logging

    from plateflow.runners.fixedrate import realtime
    from plateflow.runners.fixedrate.run import run

    progress = None if clock.realtime else progress_bar if sys.stderr.isatty() else progress_lines()
    logging.basicConfig(format="%(asctime)s %(name)s: %(message)s", level=logging.INFO if args.realtime else logging.WARNING)
    granted, res = [], None
    try:
        if args.realtime:
            if not getattr(args, "dds_at_priority", False):  # emulate-robot's threads all play the driver
                realtime.start_dds_threads(graph, args.cpu)
            granted, warnings = realtime.tune_process(args.cpu, args.priority)
            for warning in warnings:
                print(f"warning: {warning}", file=sys.stderr)
            until = "until Ctrl-C or SIGTERM" if ticks >= UNTIL_STOPPED else f"for {ticks / graph.rate:g} s"
            print(f"plateflow: running {graph.name} at {graph.rate:g} Hz on the wall clock {until}", file=sys.stderr, flush=True)
            with realtime.hot_path(keep=True):  # the signal handlers stay: the report is still to come
                res = run(graph, ticks, clock, replay, sinks.observers, progress)
        else:
            with realtime.stop_on_signals(keep=True):
                res = run(graph, ticks, clock, replay, sinks.observers, progress)
    finally:
        sinks.close(res.ticks if res is not None else None)
    if progress is progress_bar and res.wall_time >= 2.0:
        print(file=sys.stderr)
    return res, granted


def _report_run(args, graph: Graph, res, replay, clock, granted: list[str], t_load: float) -> None:
    """The run's lines: ticks and speed, what stopped it, rejected inputs, timing on the wall clock, traffic."""
    print(f"{graph.name}: {res.ticks} ticks, {res.sim_time:.3f} s simulated in {res.wall_time:.3f} s wall"
          + (f" ({speed_text(res.sim_time, res.wall_time)} real time: the run loop alone; loading and compiling the graph "
             f"took {t_load:.2f} s before it)" if not args.realtime and res.wall_time > 0 else "")
          + (" (interrupted)" if res.interrupted else ""))
    if res.stopped_by:
        print(f"stopped at t = {res.sim_time:.3f} s by {res.stopped_by}: {res.stop_message}")
    rejected = {k: v for k, v in res.rejected.items() if v}
    bad_cells = replay.bad_cells if replay is not None else 0
    if rejected or bad_cells:  # the cells were located in the notes above
        print("rejected non-finite inputs (held at the last finite value): "
              + ", ".join(f"{k} {v}" for k, v in rejected.items()) + (f"; {bad_cells} unreadable cells" if bad_cells else ""))
    if clock.realtime:
        _report_timing(res.timing, getattr(args, "spin", False))
        print("; ".join(granted))
    if res.traffic:
        print("messages: " + "; ".join(f"{b} " + ", ".join(f"{k} {v}" for k, v in tr.items())
                                     for b, tr in res.traffic.items()))


def _report_timing(t: dict, spin: bool) -> None:
    print(f"timing at {t['rate_hz']:g} Hz: lateness p50 {t['lateness_p50_us']:.1f} us, "
          f"p99 {t['lateness_p99_us']:.1f} us, max {t['lateness_max_us']:.1f} us; "
          f"late ticks {t['late']}, missed {t['missed']}")
    if "compute_p50_us" in t:
        print(f"compute per tick: p50 {t['compute_p50_us']:.1f} us, p99 {t['compute_p99_us']:.1f} us, "
              f"max {t['compute_max_us']:.1f} us ("
              + ("busy-waiting between ticks: a warm core" if spin else
                 "each tick starts after a sleep, with the caches and the core gone cold; --spin busy-waits "
                 "the whole period to keep them warm, on a core of its own") + ")")


def _finish(args, graph: Graph, res, sinks: _Sinks, ticks: int) -> int:
    """The ball-on-plate scores and plot, the logs written; the exit status."""
    from plateflow.runners.ballplate.scenario import table

    rec = sinks.rec
    if rec is not None:
        rec.finish(res.ticks)
    if rec is not None and rec.n:
        print(table(rec.scores()))
        if args.plot:
            from plateflow.runners.ballplate.plot import plot_run  # matplotlib only when a plot is asked for

            plot_run(rec, args.plot, f"{graph.name}: {rec.kind} ({args.graph})", graph.params.get(f"{rec.ball}.size"))
            print(f"plot: {args.plot}")
    for log in sinks.logs:
        if log.path not in sinks.failed:
            print(f"log: {log.path} ({', '.join(c for c, _ in sinks.columns)}; {log.rows} rows)")
    for line in sinks.failed.values():
        print(f"error: {line}", file=sys.stderr)
    if sinks.failed:
        return 1
    if res.stopped_by:
        return graph.blocks[res.stopped_by].exit_status
    # a run cut short by a signal is 130, as a shell reports SIGINT, so that a script can tell;
    # a wall-clock run without --duration runs until stopped: its signal is its normal end
    return 130 if res.interrupted and ticks < UNTIL_STOPPED else 0


def _close_logs(logs, ticks: int | None = None) -> dict[str, str]:
    """Close every log (`ticks`: the run's, when it ended); {path: what went wrong} for those whose writer failed."""
    failed = {}
    for log in logs:
        try:
            log.close(ticks)
        except OSError as e:
            failed[log.path] = str(e)
    return failed


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = graph_cmd("run", ["plateflow run graphs/sim_closed_loop.yaml --plot step.png",
                          "plateflow run graphs/sim_closed_loop.yaml --set reference.kind=circle --duration 20",
                          "plateflow run graphs/ball_on_plate_pid.yaml --inputs graphs/examples/step_replay.csv --log out.csv",
                          "plateflow run graphs/robot_ros2.yaml --realtime --priority 50 --cpu 1"])
    p.add_argument("--duration", type=float, default=None,
                   help="seconds to run (default: 10 s simulated, the replay file's length, or with --realtime "
                        "until Ctrl-C or SIGTERM)")
    p.add_argument("--realtime", action="store_true", help="tick on the wall clock at the base rate (default: simulated, as fast as it goes)")
    p.add_argument("--inputs", metavar="IN.csv|REC",
                   help="replay a CSV file (its rows into the graph inputs on their t: one a tick, or the latest at "
                        "or before each tick) or a ROS 2 recording (a rosbag2 folder, .mcap or .db3; on its own time "
                        "stamps, see --map)")
    p.add_argument("--map", metavar="TOPIC=INPUT,...",
                   help="with --inputs RECORDING: the topic (TOPIC.FIELD, TOPIC:age, TOPIC:seq) each graph input comes "
                        "from (default: /NAME for input NAME)")
    p.add_argument("--replay", choices=("causal", "nearest"), default="causal",
                   help="with --inputs RECORDING: each tick takes the latest sample stamped at or before it "
                        "(causal, default), or the one nearest it (up to half a tick ahead)")
    p.add_argument("--log", metavar="OUT.csv|OUT.mcap", action="append",
                   help="write t and the logged signals, one row per logged tick (CSV), or as ROS 2 messages in an MCAP "
                        "file (.mcap: Foxglove, PlotJuggler, ros2 bag; with /tf and the 3D scene); repeatable (both "
                        "formats from one run). Written by a second process, so the run loop only copies numbers")
    p.add_argument("--signals", metavar="A,B",
                   help="signals to log by dotted name, or COLUMN=signal (default: the graph outputs)")
    p.add_argument("--log-rate", type=float, metavar="HZ",
                   help="log every signal at this rate, a divisor of the base rate (default: each signal on the ticks its block runs)")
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
                   help="run the blocks' numba kernels: the rig's, the estimator's, the wrist IK's and the safety gate's "
                        "(same results, about 2x the simulated speed; 0.55 s to load, more the first time); auto: on "
                        "for --realtime (where numba's cache lacks them, that run goes in Python while a background "
                        "process compiles them) and for simulated runs of 100 s or more")
    p.set_defaults(fn=cmd_run)
