"""Cost of one tick of graphs/ball_on_plate_pid.yaml through step(), against docs/pipeline.md fused by hand.

Four ways of computing the same tick are timed interleaved, tick by tick, on the same inputs, in
another order each tick (this machine is shared and noisy; the ratios are the figures):
  graph       plateflow.load_graph(...).step({"X", "r", "q"})
  hand-fused  tests/handfused.py: the plain transcription of docs/pipeline.md (numpy + pinocchio + lstsq)
  optimised   the same maths as the fastest plain Python this author could write (Optimised below):
              scalar PIDs, one pinocchio pass for the pose and the Jacobian, LAPACK's dgelsd (what
              lstsq calls) with its work arrays sized once, the joint stages on floats; checked
              equal to hand-fused before it is timed. Target: graph <= 1.2x it.
  blocks      the graph's own block objects called one after the other by hand: step() minus
              this is the framework's overhead (input checks, schedule, slots, output dict).
Then the graph and the optimised loop cold: each tick after a pass over 64 MB, more than the
last-level cache, as a loop finds its caches after idling 33 ms between ticks on a shared
machine (the robot loop at 30 Hz: bench/robot.py). Cold, the maths' own libraries (pinocchio,
LAPACK, numpy) cost several times their warm figure, written by hand or not.
Run: python bench/tick.py [--ticks N] [--cold-ticks N]
"""

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from handfused import HandFused  # noqa: E402

import plateflow  # noqa: E402


class Optimised:
    """docs/pipeline.md's eight stages as HandFused computes them, written for speed."""

    def __init__(self, hand: HandFused):
        self.model, self.data, self.fid = hand.model, hand.model.createData(), hand.fid
        self.dt, self.kp, self.ki, self.kd = hand.dt, hand.kp, hand.ki, hand.kd
        self.i_max, self.u_max, self.dq_max, self.rcond, self.a = hand.i_max, hand.u_max, hand.dq_max, hand.rcond, hand.a
        self.free = hand.free
        self.R_ref_T = np.ascontiguousarray(hand.R_ref.T)
        self.Ix = self.Iy = 0.0
        self.f = [0.0] * 6
        work, iwork, _ = lapack.dgelsd_lwork(3, 3, 1, self.rcond)
        self.lwork, self.liwork = int(work), int(iwork)
        self.A = np.empty((3, 3), order="F")
        self.b = np.empty((3, 1), order="F")

    def step(self, X, r, q):
        x, y, xd, yd = X.tolist()
        rx, ry, rxd, ryd = r.tolist()
        ex, ey, evx, evy = x - rx, y - ry, xd - rxd, yd - ryd                 # 1
        i_max, u_max = self.i_max, self.u_max
        self.Ix = Ix = min(max(self.Ix + ex * self.dt, -i_max), i_max)       # 2
        self.Iy = Iy = min(max(self.Iy + ey * self.dt, -i_max), i_max)
        ux = min(max(self.kp * ex + self.ki * Ix + self.kd * evx, -u_max), u_max)
        uy = min(max(self.kp * ey + self.ki * Iy + self.kd * evy, -u_max), u_max)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL_WORLD_ALIGNED)  # 3: pose and J
        R = self.data.oMf[self.fid].rotation
        res = pin.log3(R @ self.R_ref_T)                                      # 4
        b = self.b
        b[0, 0] = -ux * R[0, 1] + uy * R[0, 0] - res[0]
        b[1, 0] = -ux * R[1, 1] + uy * R[1, 0] - res[1]
        b[2, 0] = -ux * R[2, 1] + uy * R[2, 0] - res[2]
        self.A[:] = J[3:, self.free]                                          # 5
        sol = lapack.dgelsd(self.A, b, self.lwork, self.liwork, self.rcond, overwrite_a=1)[0]
        dq = [0.0] * 6
        for i, j in enumerate(self.free):
            dq[j] = float(sol[i, 0])
        f, a, lim = self.f, self.a, self.dq_max
        qs = q.tolist()
        out = [0.0] * 6
        for j in range(6):
            v = min(max(dq[j], -lim), lim)                                    # 6
            f[j] += a * (v - f[j])                                            # 7
            out[j] = qs[j] + f[j]                                             # 8
        return out


def blocks_by_hand(b, X, r, q):
    e_p, e_v = b["error"].output(X, r)
    u_x = b["pid_x"].output(float(e_p[0]), float(e_v[0]))
    u_y = b["pid_y"].output(float(e_p[1]), float(e_v[1]))
    R, J, R_home = b["kin"].output(q)
    theta = b["wiring"].output(u_x, u_y, R)
    d = b["residual"].output(theta, R, R_home)
    dq = b["lowpass"].output(b["clip"].output(b["ik"].output(d, J)))
    return b["integrator"].output(q, dq)


EVICT_BYTES = 64 << 20  # more than this machine's last-level cache (32 MB)


def cold_ticks(graph, fast, Xs, r, qs, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Seconds a tick of the graph and of the optimised loop take, interleaved, each after a
    pass over EVICT_BYTES of memory."""
    evict = np.ones(EVICT_BYTES // 8)
    t_graph, t_fast = np.empty(n), np.empty(n)
    clock = time.perf_counter
    for i in range(n):
        X, q = Xs[i], qs[i]
        inputs = {"X": X, "r": r, "q": q}
        evict.sum()
        t0 = clock()
        graph.step(inputs)
        t_graph[i] = clock() - t0
        evict.sum()
        t0 = clock()
        fast.step(X, r, q)
        t_fast[i] = clock() - t0
    return t_graph, t_fast


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--cold-ticks", type=int, default=400)
    args = ap.parse_args(argv)
    graph = plateflow.load_graph(ROOT / "graphs/ball_on_plate_pid.yaml")
    p = graph.params
    def hand_fused():
        return HandFused(graph.dt, p["kp"], p["ki"], p["kd"], p["i_max"], p["u_max"], p["clip.limit"], p["lowpass.tau"])

    hand = hand_fused()
    rng = np.random.default_rng(0)
    q0 = np.array(graph.input_specs["q"].default, float)
    n = args.ticks
    Xs = rng.normal(0, 0.05, (n, 4))
    qs = q0 + rng.normal(0, 0.05, (n, 6))
    r = np.zeros(4)
    check, fast = hand_fused(), Optimised(hand_fused())
    for i in range(200):  # the optimised loop computes what hand-fused does, to round-off
        want, got = check.step(Xs[i], r, qs[i]), fast.step(Xs[i], r, qs[i])
        assert np.abs(np.array(got) - want).max() < 1e-12, "the optimised loop is not the pipeline"
    fast = Optimised(hand_fused())
    t_graph, t_hand, t_fast, t_blocks = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    twin = plateflow.load_graph(ROOT / "graphs/ball_on_plate_pid.yaml").blocks  # separate state
    loops = ((lambda X, q, inputs: graph.step(inputs), t_graph), (lambda X, q, inputs: hand.step(X, r, q), t_hand),
             (lambda X, q, inputs: blocks_by_hand(twin, X, r, q), t_blocks), (lambda X, q, inputs: fast.step(X, r, q), t_fast))
    clock = time.perf_counter_ns
    gc.disable()
    for i in range(n):
        X, q = Xs[i], qs[i]
        inputs = {"X": X, "r": r, "q": q}
        for j in range(4):  # each tick the four in another order: none always runs after the same one
            tick, times = loops[(i + j) % 4]
            t0 = clock()
            tick(X, q, inputs)
            times[i] = clock() - t0
    cold_g, cold_o = cold_ticks(graph, fast, Xs, r, qs, min(args.cold_ticks, n))
    gc.enable()
    w = n // 10  # warm-up
    g, h, b, o = t_graph[w:] / 1e3, t_hand[w:] / 1e3, t_blocks[w:] / 1e3, t_fast[w:] / 1e3
    print(f"ticks timed: {n - w} (after {w} warm-up), interleaved")
    print(f"{'':12s} {'median us':>10s} {'p99 us':>10s}")
    print(f"{'graph':12s} {np.median(g):10.2f} {np.percentile(g, 99):10.2f}")
    print(f"{'hand-fused':12s} {np.median(h):10.2f} {np.percentile(h, 99):10.2f}")
    print(f"{'optimised':12s} {np.median(o):10.2f} {np.percentile(o, 99):10.2f}")
    print(f"{'blocks':12s} {np.median(b):10.2f} {np.percentile(b, 99):10.2f}")
    print(f"ratio graph/hand-fused: median {np.median(g) / np.median(h):.3f}, "
          f"p99 {np.percentile(g, 99) / np.percentile(h, 99):.3f} (target <= 1.0)")
    ratio = np.median(g) / np.median(o)
    print(f"ratio graph/optimised: median {ratio:.3f}, p99 {np.percentile(g, 99) / np.percentile(o, 99):.3f} "
          f"(target <= 1.2: {'within' if ratio <= 1.2 else 'NOT met'})")
    print(f"framework overhead (graph - blocks): {np.median(g) - np.median(b):.2f} us median, "
          f"{(np.median(g) - np.median(b)) / np.median(g):.0%} of a tick")
    cg, co = np.median(cold_g) * 1e6, np.median(cold_o) * 1e6
    print(f"cold ({cold_g.size} ticks, each after a pass over {EVICT_BYTES >> 20} MB): graph {cg:.1f} us, "
          f"optimised {co:.1f} us, ratio {cg / co:.3f}; {cg / np.median(g):.1f}x and {co / np.median(o):.1f}x "
          "their warm medians")


if __name__ == "__main__":
    main()
