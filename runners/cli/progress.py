"""A simulated run's progress on stderr: a bar on a terminal, a line every PROGRESS_LINE_S s elsewhere."""

from __future__ import annotations

import sys

PROGRESS_LINE_S = 10.0  # without a terminal, a long run's progress: a line this often


def progress_bar(k: int, ticks: int, wall: float) -> None:
    """Tick k of `ticks` after `wall` s: a bar and the time to go, redrawn in place (from 2 s on)."""
    if wall < 2.0:
        return
    frac = k / max(ticks, 1)
    bar = "#" * int(30 * frac)
    eta = wall * (1 - frac) / max(frac, 1e-9)
    print(f"\r  [{bar:<30}] {100 * frac:5.1f} %  {wall:5.1f} s, {eta:5.1f} s to go", end="", file=sys.stderr, flush=True)


def progress_lines():
    """A run's progress where stderr is no terminal (a script, a CI log): a line every
    PROGRESS_LINE_S s of wall time, from the first PROGRESS_LINE_S on."""
    due = [PROGRESS_LINE_S]

    def progress(k: int, ticks: int, wall: float) -> None:
        if wall >= due[0]:
            due[0] = wall + PROGRESS_LINE_S
            frac = k / max(ticks, 1)
            print(f"  {100 * frac:.1f} % in {wall:.0f} s, about {wall * (1 - frac) / max(frac, 1e-9):.0f} s to go",
                  file=sys.stderr, flush=True)

    return progress
