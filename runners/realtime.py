"""What a fixed-rate run on the wall clock needs from the process: CPU affinity, real-time
priority where the OS allows it, garbage collection kept off the hot path, and SIGINT/SIGTERM
turned into a clean stop."""

from __future__ import annotations

import contextlib
import gc
import os
import signal


class StopRequested(Exception):
    """Raised in the run loop by SIGINT or SIGTERM: the run ends cleanly."""


def tune_process(cpu: int | None = None, priority: int | None = None) -> list[str]:
    """Pin to `cpu` and ask for SCHED_FIFO `priority`; returns a warning per request refused."""
    warnings = []
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except (OSError, AttributeError, ValueError) as e:
            warnings.append(f"CPU affinity {cpu} refused ({e}); running unpinned")
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError, ValueError) as e:
            warnings.append(f"real-time priority SCHED_FIFO {priority} refused ({e}: needs CAP_SYS_NICE or "
                            "an rtprio limit); running at normal priority")
    return warnings


@contextlib.contextmanager
def hot_path():
    """Collect garbage now, freeze what survives and keep the collector off during the run;
    SIGINT and SIGTERM raise StopRequested in the loop. Everything is restored after."""
    def stop(signum, frame):
        raise StopRequested(signal.Signals(signum).name)

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    gc.collect()
    gc.freeze()
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
        gc.unfreeze()
        for s, h in old.items():
            signal.signal(s, h)
