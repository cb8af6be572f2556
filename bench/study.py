"""A study's throughput on Dask: runs per second with 1 and with 2 workers, and the overhead
against the same runs in a plain serial loop, all in one invocation.

The study: the 30 Hz closed loop, a 0.10 m step of 10 s, camera latency x ball type x noise
(8 cells) x 80 seeds = 640 runs, about 40 s of work compiled (`--seeds` changes it). Each is timed end to
end as a user runs it, a fresh process from start to results: `plateflow study FILE --workers N
--no-dashboard` (cluster start-up, the workers' imports, the Parquet files and the summary
included), and the plain serial loop, a `python -c` script that calls
plateflow.runners.study.runs.run_unit per cell, the work a worker does, with no Dask and no
Parquet. The three alternate, `--rounds` times (2; the machine is shared and noisy), and the
medians of the per-round ratios are the figures. Targets: 2 workers >= 1.7x the runs per second of 1; the 1-worker study within 10 % of
the serial loop. Also printed: the fixed cost of a study, a one-run study's time against the same
run's in the serial script (the cluster's start-up and the workers' imports), which a study
pays once; and the cost per run, one run at a time in a worker against a plain process, interleaved,
for plateflow's embedded cluster and for a LocalCluster with Dask's defaults; and the machine's own
parallel ceiling (a plain multiprocessing Pool of 2 against 1 on the same runs). Run: python bench/study.py [--seeds 80] [--rounds 2]
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

from plateflow.runners.study.spec import load_study  # noqa: E402

STUDY = """
graph: {graph}
scenarios: {{step: {{reference.kind: step, duration: 10}}}}
vary:
  camera.latency: {{values: [0.033, 0.066]}}
  ball.inertia: {{choice: [solid, shell]}}
  camera.noise: {{values: [0.001, 0.002]}}
seeds: {seeds}
batch: 6
"""


SERIAL = """
import sys, tempfile
from plateflow.runners.study.engine import compiled_for, units_to_do
from plateflow.runners.study.runs import run_unit
from plateflow.runners.study.spec import load_study
from plateflow.runners.study.store import Store
study = load_study(sys.argv[1])
with tempfile.TemporaryDirectory() as d:
    units = units_to_do(study, Store(d))
    compiled = compiled_for(units, 1)
    for _, _, _, over, duration, seeds, _ in units:
        run_unit(study.graph, over, duration, seeds, study.metrics, None, compiled)
"""


def one_run(seed: int) -> float:
    """Wall s of one 10 s step run (the study's unit of work)."""
    from plateflow.runners.study.runs import run_unit

    t = time.perf_counter()
    run_unit(str(ROOT / "graphs" / "sim_closed_loop.yaml"), {"reference.kind": "step"}, 10.0, [seed], ["settling_s"])
    return time.perf_counter() - t


def plain_server(conn) -> None:
    one_run(0)
    while (seed := conn.recv()) is not None:
        conn.send(one_run(seed))


def per_run_ratio(plateflow_settings: bool, n: int = 30) -> float:
    """Median over n runs of (run in a Dask worker) / (the same run in a plain process), interleaved run by
    run; the worker of plateflow's embedded cluster, or of a LocalCluster with Dask's defaults."""
    import multiprocessing as mp

    from distributed import Client, LocalCluster

    from plateflow.runners.study.engine import client_for, close

    a, b = mp.Pipe()
    plain = mp.get_context("spawn").Process(target=plain_server, args=(b,))
    plain.start()
    client = client_for(None, 1, dashboard=False) if plateflow_settings else Client(LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0", silence_logs=40))
    client.submit(one_run, 0, pure=False).result()
    ratios = []
    for i in range(n):
        a.send(i)
        t_plain = a.recv()
        ratios.append(client.submit(one_run, i, pure=False).result() / t_plain)
    a.send(None)
    plain.join()
    close(client)
    return statistics.median(ratios)


def pool_scaling() -> float:
    """The machine's own ceiling: the same runs on a plain multiprocessing Pool of 2 against a Pool of 1."""
    import multiprocessing as mp

    times = []
    for n in (1, 2):
        with mp.get_context("spawn").Pool(n) as pool:
            pool.map(one_run, range(n))
            t0 = time.perf_counter()
            pool.map(one_run, range(48))
            times.append(time.perf_counter() - t0)
    return times[0] / times[1]


def timed(*cmd) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "bench.yaml"
        path.write_text(STUDY.format(graph=ROOT / "graphs" / "sim_closed_loop.yaml", seeds=args.seeds))
        study = load_study(path)
        rounds = []
        for r in range(args.rounds):
            rounds.append((timed(sys.executable, "-c", SERIAL, str(path)),
                           *(timed(sys.executable, "-m", "plateflow", "study", str(path), "--workers", str(w), "--no-dashboard",
                                   "--out", str(Path(d) / f"r{r}w{w}")) for w in (1, 2))))
        one = Path(d) / "one.yaml"
        one.write_text(f"graph: {ROOT / 'graphs' / 'sim_closed_loop.yaml'}\nscenarios: {{step: {{duration: 0.1}}}}\n")
        fixed = (timed(sys.executable, "-m", "plateflow", "study", str(one), "--workers", "1", "--no-dashboard", "--out",
                       str(Path(d) / "fixed")) - timed(sys.executable, "-c", SERIAL, str(one)))
    n = study.runs
    print(f"{n} runs of a 10 s step (8 cells x {args.seeds} seeds), each way a fresh process from start to results; "
          f"{args.rounds} rounds")
    for i, (ts, t1, t2) in enumerate(rounds):
        print(f"  round {i + 1}: serial {ts:6.2f} s, study 1 worker {t1:6.2f} s, 2 workers {t2:6.2f} s")
    over = statistics.median(t1 / ts - 1 for ts, t1, _ in rounds)
    scale = statistics.median(t1 / t2 for _, t1, t2 in rounds)
    ts, t1, t2 = (statistics.median(r[i] for r in rounds) for i in range(3))
    print(f"  runs/s (medians): serial {n / ts:.2f}, 1 worker {n / t1:.2f}, 2 workers {n / t2:.2f}")
    print(f"  overhead of the 1-worker study against the serial loop: {100 * over:+.1f} % (target <= 10 %)")
    print(f"  scaling 2 workers / 1 worker: {scale:.2f}x (target >= 1.7x)")
    print(f"  fixed cost of a study (cluster start-up, the workers' imports): {fixed:.1f} s")
    print(f"  the machine's own ceiling, the same runs on a multiprocessing Pool of 2 against 1: {pool_scaling():.2f}x")
    print(f"  one run in a worker / in a plain process (30 interleaved runs, median): plateflow's cluster "
          f"{per_run_ratio(True):.3f}, a LocalCluster with Dask's defaults {per_run_ratio(False):.3f}")


if __name__ == "__main__":
    main()
