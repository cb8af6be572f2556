"""What `--log` adds to the run loop: the default closed loop with no log, a CSV log and an MCAP log.

Each round sets up graphs/sim_closed_loop.yaml three ways, as `plateflow run` does (the scenario
recorder on): no log, `--log run.csv`, `--log run.mcap`, the default signals (the graph outputs)
on the ticks their blocks ran, each log's writer process started before its graph is loaded and
alive throughout. The three runs are advanced through plateflow.runners.fixedrate.run.run 1 s of
simulated time at a time, in turn, the order rotated from chunk to chunk, for --duration
simulated seconds, and each run loop's own CPU time (time.thread_time) is summed. Target: the run
loop with a log <= 1.10x the run without, for either format (the median of the rounds' ratios).
Runs compared whole, one after the other, moved by +-10 % between invocations on this shared
machine with the machine's drift; interleaved 20 ms apart, the three see the same machine.
Also printed: one whole run of each, for the wait at close for the writer to finish the file,
the writer process's CPU time (on the other core) and the file's size; and the log's own work,
its observers called alone on the ticks they fire on; and the whole `plateflow run` process
with and without `--log run.mcap` (and .csv), alternated, wall time from start to exit: what
the user waits for (target <= 1.10x too).
Run: python bench/log_cost.py [--duration 10] [--repeats 5]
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
from plateflow.runners.fixedrate.clock import SimClock  # noqa: E402
from plateflow.runners.fixedrate.run import run  # noqa: E402
from plateflow.runners.recordings.signallog import SignalLog, start_writer  # noqa: E402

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


def interleaved(seconds: float, chunk_s: float, folder: str) -> dict:
    """{way: run loop CPU s}: the three runs (no log, CSV, MCAP, each with its writer process
    alive throughout) advanced through plateflow.runners.fixedrate.run.run chunk_s simulated seconds at a
    time in turn, the order rotated from chunk to chunk, so that all three see the same machine:
    the ratio of two of them is not the drift of the machine between two runs."""
    import math

    ways = [None, "csv", "mcap"]
    runs = {}
    for w in ways:
        writer = start_writer() if w else None
        g = plateflow.load_graph(GRAPH)
        ticks = round(seconds * g.rate)
        observers = [BallRun.find(g, ticks).observer()]
        log = None
        if w:
            log = SignalLog(os.path.join(folder, f"chunked.{w}"), g, [(n, n) for n in g.output_specs],
                            {"graph": str(GRAPH)}, writer=writer)
            observers += log.observers()
        chunk = math.lcm(len(g.phases), *[e for e, _ in observers])
        chunk *= max(1, round(chunk_s * g.rate / chunk))
        runs[w] = (g, observers, log, chunk, ticks)
    cpu = dict.fromkeys(ways, 0.0)
    done = 0
    while done < runs[None][4]:
        for w in ways[(done // runs[None][3]) % 3:] + ways[:(done // runs[None][3]) % 3]:
            g, observers, _, chunk, _ = runs[w]
            # each chunk's run counts its ticks from 0: the observers see the tick of the whole run
            shifted = [(e, (lambda fn, off: lambda k: fn(k + off))(fn, done)) for e, fn in observers]
            gc.collect()
            t0 = time.thread_time()
            run(g, chunk, SimClock(g.dt), observers=shifted)
            cpu[w] += time.thread_time() - t0
        done += runs[None][3]
    for g, _, log, _, _ in runs.values():
        if log is not None:
            log.close()
    return cpu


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


def whole_process(seconds: float, repeats: int, fmt: str, folder: str) -> list[tuple[float, float]]:
    """(wall s without a log, with `--log run.FMT`) of the whole `plateflow run` command, its
    own process from start to exit, the two alternated `repeats` times (which goes first
    alternating too)."""
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "plateflow", "run", str(GRAPH), "--duration", f"{seconds:g}"]
    pairs = []
    for i in range(repeats):
        got = {}
        for with_log in ((False, True) if i % 2 == 0 else (True, False)):
            t0 = time.perf_counter()
            subprocess.run(cmd + (["--log", os.path.join(folder, f"whole.{fmt}")] if with_log else []), check=True,
                           capture_output=True, cwd=folder)
            got[with_log] = time.perf_counter() - t0
        pairs.append((got[False], got[True]))
    return pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    ways = [None, "csv", "mcap"]
    with tempfile.TemporaryDirectory() as folder:
        for w in ways:  # warm: caches, imports, the writer's first start
            once(0.5, w, folder)
        rounds = [interleaved(args.duration, 1.0, folder) for _ in range(args.repeats)]
        whole = {w: once(args.duration, w, folder) for w in ways}
        own = {w: [own_work(args.duration, w, folder) for _ in range(5)] for w in ways[1:]}
    with tempfile.TemporaryDirectory() as folder:
        procs = {fmt: whole_process(args.duration, args.repeats, fmt, folder) for fmt in ("mcap", "csv")}
    print(f"the whole process: plateflow run {GRAPH.name} --duration {args.duration:g}, with and without --log, "
          f"alternated x {args.repeats} (wall time from start to exit):")
    for fmt, pairs in procs.items():
        ratio = statistics.median(b / a for a, b in pairs)
        print(f"  --log run.{fmt}: {statistics.median(b for _, b in pairs):.2f} s against "
              f"{statistics.median(a for a, _ in pairs):.2f} s, ratio {ratio:.3f} (median of the pairs'; "
              + " ".join(f"{b / a:.3f}" for a, b in pairs) + ")"
              + ("  within target" if ratio <= TARGET else f"  OVER the {TARGET:.2f}x target"))
    print(f"run loop of {GRAPH.name}, {args.duration:g} s simulated, default signals, x {args.repeats} rounds of the three "
          "runs advanced 1 s at a time in turn; ratio: the loop's CPU time (this thread) to the run without a log, "
          "median of the rounds'")
    print(f"  {'log':<6} {'loop CPU ms':>11} {'ratio':>6} {'rounds':>24}  {'close wait s':>12} {'writer CPU s':>12} {'file':>8}")
    for w in ways:
        ratios = [r[w] / r[None] for r in rounds]
        ratio = statistics.median(ratios)
        verdict = "" if w is None else ("  within target" if ratio <= TARGET else f"  OVER the {TARGET:.2f}x target")
        spread = " ".join(f"{x:.3f}" for x in ratios[:4]) + (" ..." if len(ratios) > 4 else "")
        _, _, wait, writer_cpu, size = whole[w]
        print(f"  {w or 'none':<6} {1e3 * statistics.median(r[w] for r in rounds):11.1f} {ratio:6.3f} {spread:>24}  "
              f"{wait:12.3f} {writer_cpu:12.3f} {size / 1e6:5.2f} MB{verdict}")
    loop = statistics.median(r[None] for r in rounds)
    for w in ways[1:]:
        work = statistics.median(a for a, _ in own[w])
        call = statistics.median(b for _, b in own[w])
        print(f"  {w}: the log's own work in the loop, its observers timed alone (median of 5): {1e3 * work:.1f} ms "
              f"({1e3 * call:.1f} ms of it the calls), {work / loop:.1%} of the loop without a log")


if __name__ == "__main__":
    main()
