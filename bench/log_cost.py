"""What `--log` adds to the run loop: the default closed loop with no log, a CSV log and an MCAP log.

Each round runs graphs/sim_closed_loop.yaml for --duration simulated seconds through
plateflow.runners.run.run with the scenario recorder (what `plateflow run` does), three ways
in turn: no log, `--log run.csv`, `--log run.mcap`, the default signals (the graph outputs) on
the ticks their blocks ran, the order of the three rotated from round to round (the third run of a
round was measured 5-9 % slower than the second whatever its log). Printed per way: the run loop's wall time (median and best over
--repeats rounds), its ratio to the run without a log (the median of the per-round ratios), the
wait at close for the writer to finish the file, and the writer process's CPU time (it runs on
the other core). Target: the run loop with a log <= 1.10x the run without, for either format,
in the loop's own CPU time (time.thread_time: what the log adds to the loop's work; the wall
time of identical runs on this shared machine varies by half, so it is printed beside it). As the
ratio of two loops of a few hundred ms moves by +-10 % between invocations, the log's own work is
also timed alone: its observers called on the ticks they fire on, on a graph ticked that far.
Run: python bench/log_cost.py [--duration 10] [--repeats 7]
"""

import argparse
import gc
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

import plateflow  # noqa: E402
from plateflow.runners.ballplate.scenario import BallRun  # noqa: E402
from plateflow.runners.clock import SimClock  # noqa: E402
from plateflow.runners.run import run  # noqa: E402
from plateflow.runners.signallog import SignalLog, start_writer  # noqa: E402

GRAPH = ROOT / "graphs" / "sim_closed_loop.yaml"
TARGET = 1.10


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def once(seconds: float, fmt: str | None, folder: str) -> tuple[float, float, float, float, int]:
    """(run loop CPU s, run loop wall s, close wait s, writer CPU s, bytes written) of one run."""
    writer = start_writer() if fmt else None  # as `plateflow run` does: before loading the graph
    g = plateflow.load_graph(GRAPH)
    ticks = round(seconds * g.rate)
    rec = BallRun.find(g, ticks)
    observers = [rec.observer()]
    log = None
    if fmt:
        path = os.path.join(folder, f"run.{fmt}")
        log = SignalLog(path, g, [(n, n) for n in g.output_specs], {"graph": str(GRAPH)}, writer=writer)
        observers += log.observers()
    gc.collect()
    cpu0, own0 = children_cpu(), time.thread_time()
    res = run(g, ticks, SimClock(g.dt), observers=observers)
    own = time.thread_time() - own0
    t0 = time.perf_counter()
    size = 0
    if log is not None:
        log.close()
        size = os.path.getsize(path)
    wait = time.perf_counter() - t0
    assert res.ticks == ticks
    return own, res.wall_time, wait, children_cpu() - cpu0, size


def own_work(seconds: float, fmt: str, folder: str) -> tuple[float, float]:
    """(s, s): the log's observers called on the ticks they fire on in a run of `seconds`, on a
    graph ticked that far, timed alone (their rows go to a writer that discards them), and the
    same calls to a function that does nothing: the log's own work in the loop, without the
    loop's and the machine's noise."""
    import subprocess

    g = plateflow.load_graph(GRAPH)
    ticks = round(seconds * g.rate)
    for _ in range(len(g.phases)):
        g.tick()
    sink = subprocess.Popen(["cat"], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL)
    log = SignalLog(os.path.join(folder, f"own.{fmt}"), g, [(n, n) for n in g.output_specs], {}, writer=sink)
    calls = [(fn, k) for k in range(ticks) for every, fn in log.observers() if k % every == 0]
    nothing = [((lambda k: None), k) for _, k in calls]
    gc.collect()
    t0 = time.thread_time()
    for fn, k in calls:
        fn(k)
    t1 = time.thread_time()
    for fn, k in nothing:
        fn(k)
    t2 = time.thread_time()
    sink.stdin.close()
    sink.wait()
    return t1 - t0, t2 - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    ways = [None, "csv", "mcap"]
    got = {w: [] for w in ways}
    with tempfile.TemporaryDirectory() as folder:
        for w in ways:  # warm: caches, imports, the writer's first start
            once(0.5, w, folder)
        own = {w: [own_work(args.duration, w, folder) for _ in range(5)] for w in ways[1:]}
        for i in range(args.repeats):
            for w in ways[i % 3:] + ways[:i % 3]:  # each way first, second and third in turn: no order bias
                got[w].append(once(args.duration, w, folder))
    print(f"run loop of {GRAPH.name}, {args.duration:g} s simulated x {args.repeats} rounds, default signals; "
          "ratio: the loop's CPU time (this thread) to the run without a log, median of the per-round ratios")
    print(f"  {'log':<6} {'loop CPU ms':>11} {'ratio':>6} {'loop wall ms':>12} {'ratio':>6} {'close wait s':>12} "
          f"{'writer CPU s':>12} {'file':>8}")
    for w in ways:
        cols = list(zip(*got[w]))
        cpu_ratio = statistics.median(a / b for a, b in zip(cols[0], [r[0] for r in got[None]]))
        wall_ratio = statistics.median(a / b for a, b in zip(cols[1], [r[1] for r in got[None]]))
        verdict = "" if w is None else ("  within target" if cpu_ratio <= TARGET else f"  OVER the {TARGET:.2f}x target")
        print(f"  {w or 'none':<6} {1e3 * statistics.median(cols[0]):11.1f} {cpu_ratio:6.3f} {1e3 * statistics.median(cols[1]):12.1f} "
              f"{wall_ratio:6.3f} {statistics.median(cols[2]):12.3f} {statistics.median(cols[3]):12.3f} "
              f"{cols[4][-1] / 1e6:5.2f} MB{verdict}")
    loop = statistics.median(r[0] for r in got[None])
    for w in ways[1:]:
        work = statistics.median(a for a, _ in own[w])
        call = statistics.median(b for _, b in own[w])
        print(f"  {w}: the log's own work in the loop, its observers timed alone (median of 5): {1e3 * work:.1f} ms "
              f"({1e3 * call:.1f} ms of it the calls), {work / loop:.1%} of the loop without a log")


if __name__ == "__main__":
    main()
