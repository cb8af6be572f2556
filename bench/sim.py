"""Simulated seconds per wall second of the closed loops, as `plateflow run` runs them.

Each graph runs --duration simulated seconds through plateflow.runners.fixedrate.run.run with the scenario
recorder attached (what the CLI does without --log), built twice: with the compiled kernels
(`plateflow run --jit on`, what `--jit auto` picks for runs of 100 s or more and what the
studies use) and with the Python blocks (`--jit off`, the default for short runs). --repeats
rounds alternate the four so that all see the same machine load; the median and the best run
are printed, then the compiled/Python ratio per graph (the medians of the per-round ratios).
Targets, compiled: 200x (30 Hz loop) and 120x (100 Hz / 60 Hz loop). Also printed: what loading
the compiled kernels costs this process once (numba's import and its cache).
Run: python bench/sim.py [--duration 10] [--repeats 7]
"""

import argparse
import gc
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import plateflow  # noqa: E402
from plateflow.runners.ballplate.scenario import BallRun  # noqa: E402
from plateflow.runners.fixedrate.clock import SimClock  # noqa: E402
from plateflow.runners.fixedrate.run import run  # noqa: E402

GRAPHS = {"graphs/sim_closed_loop.yaml": 200.0, "graphs/sim_closed_loop_100hz.yaml": 120.0}


def once(path: str, seconds: float, compiled: bool) -> float:
    g = plateflow.load_graph(ROOT / path, compiled=compiled)
    ticks = round(seconds * g.rate)
    rec = BallRun.find(g, ticks)
    gc.collect()
    t0 = time.perf_counter()
    res = run(g, ticks, SimClock(g.dt), observers=[rec.observer()])
    wall = time.perf_counter() - t0
    assert res.ticks == ticks and rec.scores()["on_plate"]
    return seconds / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    t0 = time.perf_counter()
    import plateflow.blocks.jit  # noqa: F401  (numba)

    load = time.perf_counter() - t0
    for p in GRAPHS:  # warm: the first run of each builds its caches
        once(p, 0.5, True)
        once(p, 0.5, False)
    speed = {(p, c): [] for p in GRAPHS for c in (True, False)}
    for _ in range(args.repeats):
        for key in speed:
            speed[key].append(once(*key[:1], args.duration, key[1]))
    print(f"simulated s per wall s, {args.duration:g} s runs x {args.repeats}, scenario recorder on")
    for (p, compiled), s in speed.items():
        target = f"   target {GRAPHS[p]:g}x" if compiled else ""
        print(f"  {p:<36} {'compiled' if compiled else 'python  '}  median {statistics.median(s):6.1f}x   "
              f"best {max(s):6.1f}x{target}")
    for p in GRAPHS:
        ratios = [a / b for a, b in zip(speed[(p, True)], speed[(p, False)])]
        print(f"  {p:<36} compiled / python  {statistics.median(ratios):.2f}")
    print(f"importing numba: {load:.2f} s, once a process (each kernel then loads from its cache on first use)")


if __name__ == "__main__":
    main()
