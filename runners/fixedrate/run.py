"""The run loop: a graph on a clock, fed from defaults or a replay file, observed every N ticks.

Observers are (every, fn(k)) pairs: fn runs after base ticks k = 0, every, 2 every, ... (the CSV
log and the scenario recorder are observers). Blocks that can stop a run (`stop`, the safety
gate) end it after the tick where they set `stopped`; Ctrl-C (inside runners.fixedrate.realtime.hot_path,
also SIGTERM) ends it early. Then every block's finish() is called and the graph ticks on, on
the same clock, while a block is `finishing` (the safety gate levelling the plate), for at most
`finish_limit` s; a second Ctrl-C cuts that short. Blocks are activated before the first tick
and deactivated after the last, however the run ends. On the wall clock each tick's compute
time is kept (a ring) for the report. On the simulated clock the ticks in which no block runs,
nothing is observed and no replayed input changes are stepped over: a 500 Hz plant in a 1500 Hz
schedule costs 500 calls a simulated second, not 1500. A replayed input is set at the ticks
where its value changes (and at each that is not finite, so each is rejected and counted);
between them it holds, as setting it again would leave it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from plateflow.graph import Graph
from plateflow.problems import BlockFailed
from plateflow.runners.recordings.csvfile import Replay

from .clock import SimClock, WallClock
from .realtime import STOP

# From this many simulated seconds a run is worth compiling (`--jit auto`, the studies): numba's
# kernels cost 0.5-0.6 s to load in a new process (1-2 s to compile after an install) and save
# 4-6 ms a simulated second of the closed loops (bench/sim.py); `plateflow run --duration 60` took
# as long either way, 120 s 1.8 s against 2.2 s, 300 s 3.0 s against 3.7 s.
COMPILE_FROM_S = 100.0
MAX_STEP_TABLE = 1 << 16  # entries: above, a simulated run ticks every base tick (observers with huge periods)


def worth_compiling(sim_seconds: float) -> bool:
    """Whether `sim_seconds` of simulation in one process earn back loading the compiled kernels."""
    return sim_seconds >= COMPILE_FROM_S


@dataclass
class RunResult:
    ticks: int
    sim_time: float
    wall_time: float
    rejected: dict[str, int]
    timing: dict = field(default_factory=dict)
    interrupted: bool = False
    stopped_by: str | None = None  # the stop block that ended the run
    stop_message: str = ""
    traffic: dict = field(default_factory=dict)  # block -> messages in / out / rejected
    compute: np.ndarray | None = None  # on the wall clock: the compute of each tick but the first (s), at most 65535


def run(graph: Graph, ticks: int, clock: SimClock | WallClock, replay: Replay | None = None,
        observers: list[tuple[int, Callable[[int], None]]] = (),
        progress: Callable[[int, int, float], None] | None = None, finish_limit: float = 30.0) -> RunResult:
    """Run `ticks` base ticks, then the finishing ticks. progress(k, ticks, wall s) is called
    about every 0.2 s of wall time."""
    setters = [(graph.input_setter(name), values) for name, values in (replay.values.items() if replay else ())]
    changes, masks = _changes([values for _, values in setters], ticks)
    sets = [(setter, values, mask) for (setter, values), mask in zip(setters, masks)]
    n_changes, e = len(changes), 0
    next_change = int(changes[0]) if n_changes else ticks
    realtime = clock.realtime
    compute = np.zeros(1 << 16) if realtime else None  # s per tick, a ring
    n_compute = 0
    stops = [b for b in graph.blocks.values() if b.can_stop]
    phases, period, k0 = graph.phases, len(graph.phases), graph.k
    wait = clock.wait
    perf = time.perf_counter
    # One table over L ticks (the schedule and every observer's and stop block's period): tick
    # k runs at[k % L], then the observers fire[k % L] (one call per function, however many of
    # its periods fall on k), looks at the stop blocks if look[k % L], and goes on to tick
    # k + step[k % L]: a simulated run without replayed inputs steps over the ticks where no
    # block runs and nothing is looked at.
    periods = [e for e, _ in observers] + [graph.sched.every[b.name] for b in stops]
    L = math.lcm(period, *periods)
    by_modulo = L > MAX_STEP_TABLE  # observers with huge periods: every base tick, the observers by modulo
    L = period if by_modulo else L
    at = [phases[(k0 + i) % period] for i in range(L)]
    fire = [() if by_modulo else _fired(observers, i) for i in range(L)]
    look = [by_modulo or any(i % graph.sched.every[b.name] == 0 for b in stops) for i in range(L)]
    step = [1] * L
    if not (realtime or by_modulo):
        runs = {graph.sched.every[b.name] for b in graph.sched.blocks}
        wanted = [i for i in range(L) if i == 0 or fire[i] or look[i] or any((k0 + i) % period % e == 0 for e in runs)]
        for a, b in zip(wanted, wanted[1:] + [L]):
            step[a:b] = range(b - a, 0, -1)
    k = n = 0
    interrupted = False
    stopped = None
    t_wall = time.perf_counter()
    next_progress = 0.2
    graph.activate()
    clock.start()
    try:
        while k < ticks:
            if k and realtime:
                wait()
                t_tick = perf()
            if k == next_change:  # a replayed input's value changes at this tick (or is not finite)
                for setter, values, mask in sets:
                    if mask[k]:
                        setter(values[k])
                e += 1
                next_change = int(changes[e]) if e < n_changes else ticks
            i = k % L
            at[i]()
            if realtime:
                compute[n_compute & 0xFFFF] = perf() - t_tick if k else 0.0
                n_compute += 1
            for fn in (_fired(observers, k) if by_modulo else fire[i]):
                fn(k)
            if look[i]:
                for b in stops:
                    if b.stopped:
                        stopped = b
                        break
                if stopped is not None:
                    k += 1
                    break
            if STOP:  # SIGINT or SIGTERM inside realtime.hot_path: end after this tick
                interrupted = True
                k += 1
                break
            n += 1
            if progress is not None and (n & 1023) == 0:
                elapsed = time.perf_counter() - t_wall
                if elapsed >= next_progress:
                    progress(k, ticks, elapsed)
                    next_progress = elapsed + 0.2
            k += step[i]
            if k > next_change:  # not past a tick where an input changes
                k = next_change
        else:
            k = ticks
        k = _finish(graph, k, k0, clock, observers, int(finish_limit * graph.rate))
    except KeyboardInterrupt:
        interrupted = True
    except Exception as e:  # a block's own code: one line naming it (the logs close in the caller's finally)
        failed = _failure(e, graph, k)
        if failed is None:
            raise
        raise failed from e
    finally:
        graph.deactivate()
    graph.k = k0 + k
    wall = time.perf_counter() - t_wall
    timing = clock.report()
    c = None
    if realtime and n_compute > 1:
        c = compute[1:min(n_compute, compute.size)]
        timing.update(compute_p50_us=float(np.percentile(c, 50) * 1e6), compute_p99_us=float(np.percentile(c, 99) * 1e6),
                      compute_max_us=float(c.max() * 1e6))
    return RunResult(k, k * graph.dt, wall, dict(graph.rejected), timing, interrupted,
                     stopped.name if stopped is not None else None, stopped.message if stopped is not None else "",
                     graph.traffic(), c)


def _changes(columns: list[np.ndarray], ticks: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """The ticks below `ticks` at which some replayed input must be set (sorted), and per input a
    mask of its own: the first row, each row that differs from the one before, and each row that
    is not finite (so each is rejected and counted, as a live sample would be). Between them an
    input holds its value, which setting it again would not change."""
    masks = []
    for v in columns:
        v = v[:ticks].reshape(min(ticks, len(v)), -1)
        m = np.ones(len(v), bool)
        m[1:] = np.any(v[1:] != v[:-1], axis=1)
        m |= ~np.isfinite(v).all(axis=1)
        masks.append(m)
    if not masks:
        return np.zeros(0, np.int64), masks
    return np.flatnonzero(np.logical_or.reduce(masks)), masks


def _failure(e: Exception, graph: Graph, k: int) -> BlockFailed | None:
    """The block whose output() or update() raised e, from e's traceback: the outermost frame
    whose `self` is one of the graph's blocks; the line is the innermost frame in its class's
    file. None when no block of the graph is on the traceback (an observer, a log writer)."""
    import inspect

    blocks = {id(b): b for b in graph.blocks.values()}
    block, where, tb = None, None, e.__traceback__
    while tb is not None:
        me = tb.tb_frame.f_locals.get("self")
        if block is None and id(me) in blocks:
            block = blocks[id(me)]
            try:
                source = inspect.getsourcefile(type(block))
            except TypeError:
                source = None
        if block is not None and tb.tb_frame.f_code.co_filename == source:
            where = f"{source}:{tb.tb_lineno}"
        tb = tb.tb_next
    if block is None:
        return None
    return BlockFailed(f"block {block.name} ({block.type_name}{', ' + where if where else ''}) raised "
                       f"{type(e).__name__}: {e} at tick {k} (t = {k * graph.dt:.6g} s)")


def _finish(graph: Graph, k: int, k0: int, clock, observers, limit: int) -> int:
    """finish() every block, then tick while any is finishing (at most `limit` ticks, or until a
    second stop signal); returns the tick count after them."""
    for b in graph.sched.blocks:
        b.finish()
    finishing = [b for b in graph.sched.blocks if b.finishing]
    phases, period = graph.phases, len(graph.phases)
    end = k + limit
    while finishing and k < end and len(STOP) < 2:
        if k and clock.realtime:
            clock.wait()
        phases[(k0 + k) % period]()
        for fn in _fired(observers, k):
            fn(k)
        k += 1
        finishing = [b for b in finishing if b.finishing]
    return k


def _fired(observers, k: int) -> tuple:
    """The observer functions due after tick k, each once (a log registers one function at each
    of its signals' periods)."""
    return tuple(dict.fromkeys(fn for every, fn in observers if k % every == 0))
