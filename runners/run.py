"""The run loop: a graph on a clock, fed from defaults or a replay file, logged to CSV."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from .clock import SimClock, WallClock
from .csvio import CsvLog, Replay
from .graph import Graph


@dataclass
class RunResult:
    ticks: int
    sim_time: float
    wall_time: float
    rejected: dict[str, int]
    timing: dict = field(default_factory=dict)
    interrupted: bool = False


def run(graph: Graph, ticks: int, clock: SimClock | WallClock, replay: Replay | None = None,
        log: CsvLog | None = None, log_names: list[str] = ()) -> RunResult:
    """Run `ticks` base ticks; Ctrl-C ends the run early and cleanly (log flushed)."""
    readers = [graph.reader(n) for n in log_names]
    setters = [(graph.input_setter(name), values) for name, values in (replay.values.items() if replay else ())]
    dt = graph.dt
    k = 0
    interrupted = False
    t_wall = time.perf_counter()
    clock.start()
    try:
        for k in range(ticks):
            if k:
                clock.wait()
            for setter, values in setters:
                setter(values[k])
            graph.tick()
            if log is not None:
                log.write(k * dt, [read() for read in readers])
        k = ticks
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if log is not None:
            log.close()
    return RunResult(k, k * dt, time.perf_counter() - t_wall, dict(graph.rejected), clock.report(), interrupted)
