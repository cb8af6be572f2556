"""A real-time run that starts now: its blocks' kernels from numba's cache, or, where one is not
compiled yet (the first run after an install, or after a kernel's file changed), every block in
Python for this run while a background process compiles them for the next.

Compiling takes 10-50 s (the machine's speed decides); a driver, an emulator session or a lab's
supervisor that expects the first command within seconds gives up before then. The Python path
runs the same blocks, slower a tick (the robot graph at 30 Hz: compute p50 2.6 ms of its 33 ms
period on the slow 2-core development host)."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from plateflow.compile import Scheduled
    from plateflow.graph import Graph


def compile_command(graph_file: str, sets: list[str]) -> list[str]:
    """The command that compiles `graph_file`'s kernels (with the run's overrides, --set-file's
    included: a parameter may choose a block's kernel) into numba's cache and exits."""
    cmd = [sys.executable, "-m", "plateflow", "check", graph_file, "--compile"]
    for s in sets:
        cmd += ["--set", s]
    return cmd


def _background(avoid_cpu: int | None):
    """The child's set-up: the lowest priority, and off the run's own CPU where it has one."""
    def setup():
        os.nice(19)
        if avoid_cpu is not None and hasattr(os, "sched_setaffinity"):
            others = os.sched_getaffinity(0) - {avoid_cpu}
            if others:
                os.sched_setaffinity(0, others)
    return setup


def start_now(sched: Scheduled, reload: Callable[[], Scheduled], graph_file: str, sets: list[str],
              avoid_cpu: int | None) -> tuple[Graph, subprocess.Popen | None]:
    """The graph with its kernels when numba's cache holds them all; else the graph in Python, on
    a schedule loaded again by `reload` (the blocks configured before the missing kernel hold
    theirs: a gate with its compiled arithmetic and its Python lists would not run), and the
    background process (nice 19, its own session, off `avoid_cpu`) compiling them."""
    from plateflow.blocks import jit
    from plateflow.graph import Graph

    try:
        with jit.only_cached():
            return Graph(sched, True), None
    except jit.NotCompiled:
        pass
    graph = Graph(reload(), False)
    child = subprocess.Popen(compile_command(graph_file, sets), stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                             preexec_fn=_background(avoid_cpu))
    return graph, child
