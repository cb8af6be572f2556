"""Cost of one tick of graphs/ball_on_plate_pid.yaml through step(), against SPEC.md fused by hand.

The two are timed interleaved, tick by tick, on the same inputs (this machine is shared and
noisy): the ratio of medians is the figure. Run: python bench/tick.py [--ticks N]
"""

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from handfused import HandFused  # noqa: E402

import runners  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    args = ap.parse_args(argv)
    graph = runners.load_graph(ROOT / "graphs/ball_on_plate_pid.yaml")
    p = graph.params
    hand = HandFused(graph.dt, p["kp"], p["ki"], p["kd"], p["i_max"], p["u_max"], p["clip.limit"], p["lowpass.tau"])
    rng = np.random.default_rng(0)
    q0 = np.array(graph.input_specs["q"].default, float)
    n = args.ticks
    Xs = rng.normal(0, 0.05, (n, 4))
    qs = q0 + rng.normal(0, 0.05, (n, 6))
    r = np.zeros(4)
    t_graph, t_hand = np.empty(n), np.empty(n)
    clock = time.perf_counter_ns
    gc.disable()
    for i in range(n):
        X, q = Xs[i], qs[i]
        inputs = {"X": X, "r": r, "q": q}
        t0 = clock()
        graph.step(inputs)
        t1 = clock()
        hand.step(X, r, q)
        t2 = clock()
        t_graph[i], t_hand[i] = t1 - t0, t2 - t1
    gc.enable()
    w = n // 10  # warm-up
    g, h = t_graph[w:] / 1e3, t_hand[w:] / 1e3
    print(f"ticks timed: {n - w} (after {w} warm-up), interleaved")
    print(f"{'':12s} {'median us':>10s} {'p99 us':>10s}")
    print(f"{'graph':12s} {np.median(g):10.2f} {np.percentile(g, 99):10.2f}")
    print(f"{'hand-fused':12s} {np.median(h):10.2f} {np.percentile(h, 99):10.2f}")
    print(f"ratio graph/hand-fused: median {np.median(g) / np.median(h):.3f}, "
          f"p99 {np.percentile(g, 99) / np.percentile(h, 99):.3f} (target <= 1.0)")


if __name__ == "__main__":
    main()
