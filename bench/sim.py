"""Simulated seconds per wall second of the closed loops, as `plateflow run` runs them.

Each graph runs --duration simulated seconds through plateflow.runners.run.run with the scenario recorder
attached (what the CLI does without --log), --repeats times, alternating the graphs so that both
see the same machine load; the median and the best run are printed. Targets: 200x (30 Hz loop)
and 120x (100 Hz / 60 Hz loop).
Run: python bench/sim.py [--duration 10] [--repeats 5]
"""

import argparse
import gc
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import plateflow  # noqa: E402
from plateflow.runners.ballplate.scenario import BallRun  # noqa: E402
from plateflow.runners.clock import SimClock  # noqa: E402
from plateflow.runners.run import run  # noqa: E402

GRAPHS = ("graphs/sim_closed_loop.yaml", "graphs/sim_closed_loop_100hz.yaml")


def once(path: str, seconds: float) -> float:
    g = plateflow.load_graph(ROOT / path)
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
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    speed = {p: [] for p in GRAPHS}
    for _ in range(args.repeats):
        for p in GRAPHS:
            speed[p].append(once(p, args.duration))
    print(f"simulated s per wall s, {args.duration:g} s runs x {args.repeats} (targets 200x and 120x real time)")
    for p, s in speed.items():
        print(f"  {p:<38} median {statistics.median(s):6.1f}x   best {max(s):6.1f}x")


if __name__ == "__main__":
    main()
