"""What a fixed-rate run on the wall clock needs from the process: CPU affinity, real-time
priority where the OS allows it, garbage collection kept off the hot path, and SIGINT/SIGTERM
turned into a clean stop at the end of the tick."""

from __future__ import annotations

import contextlib
import gc
import os
import signal

STOP: list[str] = []  # names of the signals received inside hot_path(); the run loop polls it


def start_dds_threads(graph, cpu: int | None = None) -> None:
    """Start the DDS participant of a graph with ROS 2 blocks (any graph: None) now, before
    tune_process: Cyclone's threads (receive, timed events, delivery, collector) are created
    with it and take the creating thread's CPU affinity and scheduling. Made after tuning they
    would share the pinned CPU at the loop's SCHED_FIFO priority, and a loop that spins (--spin)
    would starve them: no sample would ever arrive. Made first, only the loop's own thread is
    pinned and real-time. With `cpu`, the loop's CPU, they are made on the other CPUs: a rig
    keeps the loop's core for the loop, and Cyclone's threads, run there while the loop sleeps,
    took its caches (its first blocks then ran cold)."""
    if graph is None or any(b.type_name.startswith("ros2_") for b in graph.sched.blocks):
        from plateflow.blocks.ros2 import dds

        mine = os.sched_getaffinity(0)
        others = mine - {cpu}
        if cpu is None or not others:
            dds.participant()
            return
        os.sched_setaffinity(0, others)
        try:
            dds.participant()
        finally:
            os.sched_setaffinity(0, mine)


def tune_process(cpu: int | None = None, priority: int | None = None) -> tuple[list[str], list[str]]:
    """Pin the calling thread (and the threads it starts later) to `cpu` and ask for SCHED_FIFO
    `priority`. Returns (granted, warnings): a line for each setting as the run has it (for the
    report), and a warning for each request refused."""
    granted, warnings = [], []
    if cpu is None:
        granted.append("CPU affinity: any CPU (no --cpu)")
    else:
        try:
            os.sched_setaffinity(0, {cpu})
            granted.append(f"CPU affinity: CPU {cpu} (granted)")
        except (OSError, AttributeError, ValueError) as e:
            warnings.append(f"CPU affinity {cpu} refused ({e}); running unpinned")
            granted.append(f"CPU affinity: any CPU (CPU {cpu} refused)")
    if priority is None:
        granted.append("scheduling: normal priority (no --priority)")
    else:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            granted.append(f"scheduling: SCHED_FIFO priority {priority} (granted)")
        except (OSError, AttributeError, ValueError) as e:
            warnings.append(f"real-time priority SCHED_FIFO {priority} refused ({e}: needs CAP_SYS_NICE or "
                            "an rtprio limit); running at normal priority")
            granted.append(f"scheduling: normal priority (SCHED_FIFO {priority} refused)")
    return granted, warnings


def _noted(signum, frame):
    STOP.append(signal.Signals(signum).name)


@contextlib.contextmanager
def stop_on_signals(keep: bool = False):
    """SIGINT and SIGTERM only record themselves in STOP, which the run loop checks after every
    tick (an exception raised from a handler could land inside a library call, half-way through
    writing a message): a simulated run and a wall-clock one end alike, with their report and
    their log complete. The handlers are restored after; with `keep` they stay (the caller has
    more to finish before a signal may act, and restores them itself)."""
    STOP.clear()
    old = {s: signal.signal(s, _noted) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        if not keep:
            for s, h in old.items():
                signal.signal(s, h)


@contextlib.contextmanager
def hot_path(keep: bool = False):
    """stop_on_signals(keep), and garbage collected now, what survives frozen, the collector off
    during the run (a wall-clock run must not stall in a collection). Restored after."""
    gc.collect()
    gc.freeze()
    was = gc.isenabled()
    gc.disable()
    try:
        with stop_on_signals(keep):
            yield
    finally:
        if was:
            gc.enable()
        gc.unfreeze()
