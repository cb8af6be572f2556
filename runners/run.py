"""The run loop: a graph on a clock, fed from defaults or a replay file, observed every N ticks.

Observers are (every, fn(k)) pairs: fn runs after base ticks k = 0, every, 2 every, ... (the CSV
log and the scenario recorder are observers). `stop` blocks end the run after the tick where
their condition holds; Ctrl-C ends it early. Either way the observers have seen every tick that
ran and the log is closed (flushed).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from blocks.stop import Stop

from .clock import SimClock, WallClock
from .csvio import Replay
from .graph import Graph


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


def run(graph: Graph, ticks: int, clock: SimClock | WallClock, replay: Replay | None = None,
        observers: list[tuple[int, Callable[[int], None]]] = (),
        progress: Callable[[int, int, float], None] | None = None) -> RunResult:
    """Run `ticks` base ticks. progress(k, ticks, wall s) is called about every 0.2 s of wall time."""
    setters = [(graph.input_setter(name), values) for name, values in (replay.values.items() if replay else ())]
    stops = [b for b in graph.blocks.values() if isinstance(b, Stop)]
    phases, period, k0 = graph.phases, len(graph.phases), graph.k
    wait = clock.wait
    realtime = clock.realtime
    # observers and stop blocks only need looking at on multiples of their periods' gcd
    check = math.gcd(*[e for e, _ in observers], *[graph.sched.every[b.name] for b in stops]) or ticks + 1
    k = 0
    interrupted = False
    stopped = None
    t_wall = time.perf_counter()
    next_progress = 0.2
    clock.start()
    try:
        for k in range(ticks):
            if k and realtime:
                wait()
            for setter, values in setters:
                setter(values[k])
            phases[(k0 + k) % period]()
            if k % check == 0:
                for every, fn in observers:
                    if k % every == 0:
                        fn(k)
                stopped = next((b for b in stops if b.stopped), None)
                if stopped is not None:
                    k += 1
                    break
            if progress is not None and (k & 1023) == 0:
                elapsed = time.perf_counter() - t_wall
                if elapsed >= next_progress:
                    progress(k, ticks, elapsed)
                    next_progress = elapsed + 0.2
        else:
            k = ticks
    except KeyboardInterrupt:
        interrupted = True
    graph.k = k0 + k
    wall = time.perf_counter() - t_wall
    return RunResult(k, k * graph.dt, wall, dict(graph.rejected), clock.report(), interrupted,
                     stopped.name if stopped is not None else None, stopped.message if stopped is not None else "")
