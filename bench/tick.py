"""Cost of one tick of graphs/ball_on_plate_pid.yaml through step(), against docs/pipeline.md fused by hand.

Three ways of computing the same tick are timed interleaved, tick by tick, on the same inputs
(this machine is shared and noisy; the ratios are the figures):
  graph       plateflow.load_graph(...).step({"X", "r", "q"})
  hand-fused  tests/handfused.py: the plain transcription of docs/pipeline.md (numpy + pinocchio + lstsq)
  blocks      the graph's own block objects called one after the other by hand: step() minus
              this is the framework's overhead (input checks, schedule, slots, output dict).
Run: python bench/tick.py [--ticks N]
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

import plateflow  # noqa: E402


def blocks_by_hand(b, X, r, q):
    e_p, e_v = b["error"].output(X, r)
    u_x = b["pid_x"].output(float(e_p[0]), float(e_v[0]))
    u_y = b["pid_y"].output(float(e_p[1]), float(e_v[1]))
    R, J, R_home = b["kin"].output(q)
    theta = b["wiring"].output(u_x, u_y, R)
    d = b["residual"].output(theta, R, R_home)
    dq = b["lowpass"].output(b["clip"].output(b["ik"].output(d, J)))
    return b["integrator"].output(q, dq)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    args = ap.parse_args(argv)
    graph = plateflow.load_graph(ROOT / "graphs/ball_on_plate_pid.yaml")
    p = graph.params
    hand = HandFused(graph.dt, p["kp"], p["ki"], p["kd"], p["i_max"], p["u_max"], p["clip.limit"], p["lowpass.tau"])
    rng = np.random.default_rng(0)
    q0 = np.array(graph.input_specs["q"].default, float)
    n = args.ticks
    Xs = rng.normal(0, 0.05, (n, 4))
    qs = q0 + rng.normal(0, 0.05, (n, 6))
    r = np.zeros(4)
    t_graph, t_hand, t_blocks = np.empty(n), np.empty(n), np.empty(n)
    twin = plateflow.load_graph(ROOT / "graphs/ball_on_plate_pid.yaml").blocks  # separate state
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
        blocks_by_hand(twin, X, r, q)
        t3 = clock()
        t_graph[i], t_hand[i], t_blocks[i] = t1 - t0, t2 - t1, t3 - t2
    gc.enable()
    w = n // 10  # warm-up
    g, h, b = t_graph[w:] / 1e3, t_hand[w:] / 1e3, t_blocks[w:] / 1e3
    print(f"ticks timed: {n - w} (after {w} warm-up), interleaved")
    print(f"{'':12s} {'median us':>10s} {'p99 us':>10s}")
    print(f"{'graph':12s} {np.median(g):10.2f} {np.percentile(g, 99):10.2f}")
    print(f"{'hand-fused':12s} {np.median(h):10.2f} {np.percentile(h, 99):10.2f}")
    print(f"{'blocks':12s} {np.median(b):10.2f} {np.percentile(b, 99):10.2f}")
    print(f"ratio graph/hand-fused: median {np.median(g) / np.median(h):.3f}, "
          f"p99 {np.percentile(g, 99) / np.percentile(h, 99):.3f} (target <= 1.0)")
    print(f"framework overhead (graph - blocks): {np.median(g) - np.median(b):.2f} us median, "
          f"{(np.median(g) - np.median(b)) / np.median(g):.0%} of a tick")


if __name__ == "__main__":
    main()
