"""A study on Dask distributed: batches of runs as tasks, results into the Parquet store.

By default an embedded LocalCluster on loopback, one single-threaded worker process per core;
`scheduler` (an address, `tcp://host:8786`) uses a cluster that is already there, for example
one started by dask-jobqueue on SLURM or by dask-kubernetes (the README shows the commands).
Units (a cell, a scenario and the seeds not done yet) are packed whole into tasks of at least
`study.batch` runs; each task returns its rows, which the client writes as one Parquet file. A
row is done when its provenance (study.provenance) matches the study as it is now and it did not
fail: a rerun after an edit redoes exactly the rows the edit changed, and failed rows again. The
graph's files travel with every task (study.provenance.materialize): a worker in another folder,
or on another machine, needs none of them. A worker that dies takes its running tasks with it
and Dask runs them again elsewhere; a task that kills its workers every time becomes error
rows. Ctrl-C stops the study with every finished batch on disk.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from plateflow.runners.fixedrate.run import worth_compiling

from .model import Study
from .provenance import stale
from .runs import margins, run_batch
from .store import Store


@dataclass
class Outcome:
    runs: int  # runs done by this invocation
    skipped: int  # runs already in the store
    analysed: int
    interrupted: bool
    wall_s: float
    why: dict  # reason -> runs redone for it (a changed input, a failure before)
    failed: int = 0  # rows of this invocation whose status is not ok


def units_to_do(study: Study, store: Store, why: dict | None = None) -> list[tuple]:
    """(cell key, cell, scenario, overrides, duration, seeds, provenance) of what is not done;
    `why` counts the stored rows redone, by reason."""
    done = store.done()
    units = []
    for cell in study.cells:
        key = Study.key(cell)
        for sc in study.scenarios:
            now = study.provenance(cell, sc)
            missing = []
            for s in range(study.seeds):
                row = done.get((key, sc.name, s))
                reason = "new" if row is None else stale(row, now)
                if reason is not None:
                    missing.append(s)
                    if why is not None and reason != "new":
                        why[reason] = why.get(reason, 0) + 1
            if missing:
                units.append((key, cell, sc.name, study.overrides(cell, sc), sc.duration, missing, now))
    return units


def compiled_for(units: list[tuple], workers: int) -> bool:
    """Whether the runs use the compiled kernels: when a worker's share of the simulated time
    earns back loading them (runners.fixedrate.run.worth_compiling)."""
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


CONNECT_TIMEOUT_S = 5  # an address nothing answers on fails within this


def client_for(scheduler: str | None, workers: int | None, dashboard: bool = True):
    """A Dask client: on the cluster at `scheduler`, or on a new LocalCluster (loopback)."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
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
                # distributed's own logs only at CRITICAL: what goes wrong in a study reaches the user as the
                # client's error or a row's status, and a worker mid-run when Ctrl-C closes the cluster logs its
                # heartbeat to the scheduler failing, at ERROR, with a traceback, in its own process
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address="127.0.0.1:8787" if dashboard else None,
                                       silence_logs=logging.CRITICAL)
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
    why: dict[str, int] = {}
    units = units_to_do(study, store, why)
    todo = sum(len(u[5]) for u in units)
    cells = {Study.key(c): c for c in study.cells}
    analysed_now = store.analysed()
    to_analyse = [k for k in cells if analysed_now.get(k) != study.margins_provenance(cells[k])] if study.margins else []
    t0 = time.perf_counter()
    log = None if study.log is None else {**study.log, "folder": str(Path(out).resolve() / "logs")}
    compiled = compiled_for(units, len(client.nthreads()))
    tasks = {}
    for b in batches(units, study.batch):
        tasks[client.submit(run_batch, study.graph, b, study.metrics, log, compiled, study.files, study.custom,
                            pure=False)] = b
    for k in to_analyse:
        fut = client.submit(margins, study.graph, k, study.overrides(cells[k]), study.margins["open_at"], study.files,
                            pure=False)
        tasks[fut] = (k, study.margins_provenance(cells[k]))
    bar = None
    if progress and tasks:
        from tqdm import tqdm

        bar = tqdm(total=todo + len(to_analyse), unit="run", file=sys.stderr, smoothing=0.1)
    done_runs = analysed = failed = 0
    interrupted = False
    try:
        for fut in as_completed(list(tasks)):
            what = tasks[fut]
            result = fut.result() if fut.status == "finished" else lost(what, fut.exception())
            if isinstance(result, dict):
                store.add_margins({**result, "prov_margins": what[1]})
                analysed += 1
                step = 1
            else:
                store.add_runs(result)
                done_runs += len(result)
                failed += sum(r["status"] != "ok" for r in result)
                step = len(result)
                if after_batch is not None:
                    after_batch(result)
            if bar is not None:
                bar.update(step)
    except KeyboardInterrupt:
        interrupted = True
        client.cancel(list(tasks))
    finally:
        if bar is not None:
            bar.close()
    return Outcome(done_runs, study.runs - todo, analysed, interrupted, time.perf_counter() - t0, why, failed)


def lost(what, exc) -> list[dict] | dict:
    """The rows (or the margins row) of a task that did not finish: its workers died running it
    (distributed's KilledWorker after its allowed failures) or it raised; each says why."""
    reason = f"error: {type(exc).__name__}: " + "; ".join(str(exc).splitlines())[:300]
    if isinstance(what, tuple) and len(what) == 2 and isinstance(what[0], str):  # a cell's margins
        return {"cell": what[0], "phase_margin_deg": float("nan"), "gain_margin_db": float("nan"),
                "peak_sensitivity": float("nan"), "analysis": reason}
    return [{"cell": key, "scenario": sc, **values, **prov, "seed": s, "status": reason, "wall_s": 0.0}
            for key, values, sc, _, _, seeds, prov in what for s in seeds]
