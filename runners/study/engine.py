"""A study on Dask distributed: batches of runs as tasks, results into the Parquet store.

By default an embedded LocalCluster on loopback, one single-threaded worker process per core;
`scheduler` (an address, `tcp://host:8786`) uses a cluster that is already there, for example
one started by dask-jobqueue on SLURM or by dask-kubernetes (the README shows the commands).
Units (a cell, a scenario and the seeds not yet in the store) are packed whole into tasks of
at least `study.batch` runs; each task returns its rows, which the client writes as one Parquet file.
A worker that dies takes its running tasks with it and Dask runs them again elsewhere; Ctrl-C
stops the study with every finished batch on disk.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..run import worth_compiling
from .runs import margins, run_batch
from .spec import Study
from .store import Store


@dataclass
class Outcome:
    runs: int  # runs done by this invocation
    skipped: int  # runs already in the store
    analysed: int
    interrupted: bool
    wall_s: float


def units_to_do(study: Study, store: Store) -> list[tuple]:
    done = store.done()
    units = []
    for cell in study.cells:
        key = Study.key(cell)
        for sc in study.scenarios:
            missing = [s for s in range(study.seeds) if (key, sc.name, s) not in done]
            if missing:
                units.append((key, cell, sc.name, study.overrides(cell, sc), sc.duration, missing))
    return units


def compiled_for(units: list[tuple], workers: int) -> bool:
    """Whether the runs use the compiled kernels: when a worker's share of the simulated time
    earns back loading them (runners.run.worth_compiling)."""
    return worth_compiling(sum(u[4] * len(u[5]) for u in units) / max(1, workers))


def batches(units: list[tuple], size: int) -> list[list[tuple]]:
    """Whole units packed into tasks of at least `size` runs (a unit is never split: its graph
    is compiled once, on one worker, for all its seeds)."""
    out, cur, n = [], [], 0
    for unit in units:
        cur.append(unit)
        n += len(unit[5])
        if n >= size:
            out.append(cur)
            cur, n = [], 0
    if cur:
        out.append(cur)
    return out


def client_for(scheduler: str | None, workers: int | None, dashboard: bool = True):
    """A Dask client: on the cluster at `scheduler`, or on a new LocalCluster (loopback)."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler)
    import dask

    n = workers or os.cpu_count() or 1
    # A run executes in a worker's thread while the worker's event loop wakes on its timers; every wake takes
    # the GIL from the run (a loop ticking every 20 ms slowed a run in another thread by 12 %, every 2 ms by
    # 35 %, measured here). So the embedded cluster's workers wake rarely: the loop's blocked-loop tick and
    # the memory monitor every 1 s (Dask: 20 ms, 100 ms), the system monitor every 5 s without disk counters
    # (500 ms; py-spy showed psutil's /proc reads), no statistical profiler (every thread each 10 ms), and no
    # MALLOC_TRIM_THRESHOLD_ (glibc trimming after the small arrays a tick frees). A cluster of the user's own
    # keeps its own settings.
    environ = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ").items() if k != "MALLOC_TRIM_THRESHOLD_"}
    # the workers ignore SIGINT (an ignored signal stays ignored in the processes spawned): Ctrl-C at the terminal
    # reaches the whole process group, and it is the client's to stop the study and close the cluster
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with dask.config.set({"distributed.worker.profile.enabled": False, "distributed.nanny.pre-spawn-environ": environ,
                              "distributed.admin.system-monitor.disk": False,
                              "distributed.admin.system-monitor.interval": "5s",
                              "distributed.admin.tick.interval": "1s", "distributed.worker.memory.monitor-interval": "1s"}):
            with warnings.catch_warnings():
                # without the dashboard (and bokeh, 0.35 s to import) the scheduler still serves /health and /metrics
                # on 8787, or on any free port when that is taken: nothing to warn about
                warnings.filterwarnings("ignore", "Port 8787 is already in use", UserWarning)
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:8787" if dashboard else None, silence_logs=40)
    finally:
        signal.signal(signal.SIGINT, previous)
    return Client(cluster)


def close(client) -> None:
    cluster = client.cluster
    client.close()
    if cluster is not None:
        cluster.close()


def run_study(study: Study, out, client, progress: bool = True, after_batch=None) -> Outcome:
    """Run what is not yet in the store at `out`; after_batch(rows) is called after each write."""
    from distributed import as_completed

    store = Store(out)
    units = units_to_do(study, store)
    todo = sum(len(u[5]) for u in units)
    cells = {Study.key(c): c for c in study.cells}
    to_analyse = [k for k in cells if k not in store.analysed()] if study.margins else []
    t0 = time.perf_counter()
    log = None if study.log is None else {**study.log, "folder": str(Path(out).resolve() / "logs")}
    compiled = compiled_for(units, len(client.nthreads()))
    futures = [client.submit(run_batch, study.graph, b, study.metrics, log, compiled, pure=False)
               for b in batches(units, study.batch)]
    futures += [client.submit(margins, study.graph, k, study.overrides(cells[k]), study.margins["open_at"],
                              pure=False) for k in to_analyse]
    bar = None
    if progress and futures:
        from tqdm import tqdm

        bar = tqdm(total=todo + len(to_analyse), unit="run", file=sys.stderr, smoothing=0.1)
    done_runs = analysed = 0
    interrupted = False
    try:
        for fut, result in as_completed(futures, with_results=True):
            if isinstance(result, dict):
                store.add_margins(result)
                analysed += 1
                step = 1
            else:
                store.add_runs(result)
                done_runs += len(result)
                step = len(result)
                if after_batch is not None:
                    after_batch(result)
            if bar is not None:
                bar.update(step)
    except KeyboardInterrupt:
        interrupted = True
        client.cancel(futures)
    finally:
        if bar is not None:
            bar.close()
    return Outcome(done_runs, study.runs - todo, analysed, interrupted, time.perf_counter() - t0)
