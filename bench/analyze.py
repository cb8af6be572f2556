"""Time to linearise the default closed loop and compute its margins, after imports.

Each repeat: the operating point (home: 3 s of simulation to settle the filters), the lifted
linearisation of the loop opened at ctl.pid_x.u, its margins, and the closed-loop poles; the
median and best of --repeats are printed. Target: <= 1 s.
Run: python bench/analyze.py [--repeats 5]
"""

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from plateflow.runners.analysis import loop as analysis  # noqa: E402
from plateflow.runners.analysis.linearize import operating_point  # noqa: E402

GRAPH = ROOT / "graphs" / "sim_closed_loop.yaml"


def once() -> tuple[float, dict]:
    t0 = time.perf_counter()
    op = operating_point(GRAPH, "home")
    t1 = time.perf_counter()
    loop = analysis.loop_at(op, "ctl.pid_x.u")
    t2 = time.perf_counter()
    cl = analysis.closed_loop(op, cut=loop.lifted)  # as plateflow analyze: the loop model closed again
    t3 = time.perf_counter()
    return t3 - t0, {"operating point": t1 - t0, "loop and margins": t2 - t1, "closed-loop poles": t3 - t2,
                     "pm": loop.pm_deg, "gm": loop.gm_db, "stable": cl.stable, "states": loop.lifted.A.shape[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    runs = [once() for _ in range(args.repeats)]
    total = [t for t, _ in runs]
    d = runs[-1][1]
    print(f"linearise {GRAPH.relative_to(ROOT)} at home and compute its margins (target <= 1 s):")
    print(f"  {'total':<18} median {statistics.median(total):.3f} s   best {min(total):.3f} s")
    for k in ("operating point", "loop and margins", "closed-loop poles"):
        print(f"  {k:<18} median {statistics.median(r[k] for _, r in runs):.3f} s")
    print(f"  {d['states']} states; PM {d['pm']:.1f} deg, GM {d['gm']:.2f} dB, closed loop "
          f"{'stable' if d['stable'] else 'UNSTABLE'}")


if __name__ == "__main__":
    main()
