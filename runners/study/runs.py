"""What a study's worker does: run a batch of closed-loop runs, and the linear analysis of a cell.

A batch is a list of units (cell, scenario, seeds). Per unit the graph is compiled once; each
seed then sets the `seed` parameter of every block that has one, resets the graph and runs it
on the simulated clock with the scenario recorder, exactly as `plateflow run --seed S` does. A
row per run: the cell's values, scenario, seed, status (ok, `left the plate at T s`, or
`error: ...`) and every metric (NaN where the scenario has none; a step that never settled has
settling_s = inf).
"""

from __future__ import annotations

import math
import time
import traceback

import numpy as np

ROW_FIXED = ("cell", "scenario", "seed", "status", "wall_s")


def _log(g, spec: dict, path: str, meta: dict):
    """An MCAP log of one run and its observer, as `plateflow run --log run.mcap --signals ...` writes it."""
    from ..mcaplog import McapLog

    pairs = [(c or s, s) for c, _, s in (item.rpartition("=") for item in spec["signals"])]
    log = McapLog.of_graph(path, g, pairs, meta)
    readers = [g.reader(s) for _, s in pairs]
    every = max(1, round(g.rate / spec["rate"])) if spec.get("rate") else 1
    dt = g.dt
    return log, (every, lambda k: log.write(k * dt, [read() for read in readers]))


def run_unit(graph_path: str, overrides: dict, duration: float, seeds: list[int], metrics: list[str],
             log: dict | None = None, compiled: bool = False) -> list[dict]:
    """Rows of the given seeds of one (cell, scenario): status, wall_s and the metrics. With `log`
    ({signals, rate, folder, name}) each run also writes folder/name-seedS.mcap; `compiled`: the
    graph runs its numba kernels (the same results)."""
    from ...graph import load_graph
    from ..ballplate.scenario import BallRun
    from ..clock import SimClock
    from ..run import run

    try:
        g = load_graph(graph_path, overrides, compiled=compiled)
        seeded = [b for b in g.sched.blocks if b.param("seed") is not None]
        ticks = max(1, round(duration * g.rate))
        if BallRun.find(g, ticks) is None:
            raise ValueError(f"{graph_path}: not a ball-on-plate closed loop (no ball_on_plate and reference blocks)")
    except Exception as e:  # a cell whose overrides the graph refuses: every seed's row says why
        return [_row(seed, f"error: {_one_line(e)}", 0.0, {}, metrics) for seed in seeds]
    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        try:
            for b in seeded:
                b.seed = seed
            g.reset()
            rec = BallRun.find(g, ticks)
            observers, writer = [rec.observer()], None
            if log is not None:
                path = f"{log['folder']}/{log['name']}-seed{seed}.mcap"
                writer, obs = _log(g, log, path, {"graph": graph_path, "overrides": {k: str(v) for k, v in overrides.items()},
                                                  "seed": seed, "rate_hz": g.rate, "clock": "simulated"})
                observers.append(obs)
            try:
                res = run(g, ticks, SimClock(g.dt), observers=observers)
            finally:
                if writer is not None:
                    writer.close()
            rec.finish(res.ticks)
            scores = rec.scores()
            status = "ok" if scores["on_plate"] else f"left the plate at {res.sim_time:.3f} s"
        except Exception as e:  # a run that fails is a row, not a lost study
            scores, status = {}, f"error: {_one_line(e)}"
        rows.append(_row(seed, status, time.perf_counter() - t0, scores, metrics))
    return rows


def _one_line(e: Exception) -> str:
    where = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
    return f"{type(e).__name__}: " + "; ".join(str(e).splitlines()) + (f" ({where.filename.rsplit('/', 1)[-1]}:{where.lineno})" if where else "")


def _row(seed: int, status: str, wall: float, scores: dict, metrics: list[str]) -> dict:
    row = {"seed": seed, "status": status, "wall_s": wall}
    for m in metrics:
        v = float(scores.get(m, math.nan))
        row[m] = math.inf if m == "settling_s" and m in scores and math.isnan(v) else v  # inf: it never settled
    return row


def run_batch(graph_path: str, units: list[tuple[str, dict, str, dict, float, list[int], dict]], metrics: list[str],
              log: dict | None = None, compiled: bool = False, files: dict | None = None) -> list[dict]:
    """units: (cell key, cell values, scenario, overrides, duration, seeds, provenance); the rows
    of all, each with its provenance. `files` ({path: text}, the graph's): run from this worker's
    own copy of them. With `log` ({signals, rate, folder}) every run's MCAP goes to
    folder/SCENARIO/CELLHASH-seedS.mcap."""
    import hashlib
    import os

    from .provenance import materialize

    if files:
        graph_path = materialize(files, graph_path)
    out = []
    for key, values, scenario, overrides, duration, seeds, prov in units:
        unit_log = None
        if log is not None:
            os.makedirs(f"{log['folder']}/{scenario}", exist_ok=True)
            unit_log = {**log, "folder": f"{log['folder']}/{scenario}", "name": hashlib.sha1(key.encode()).hexdigest()[:12]}
        for row in run_unit(graph_path, overrides, duration, seeds, metrics, unit_log, compiled):
            out.append({"cell": key, "scenario": scenario, **values, **prov, **row})
    return out


def margins(graph_path: str, key: str, overrides: dict, open_at: str, files: dict | None = None) -> dict:
    """The cell's phase and gain margins and peak sensitivity at the home operating point (NaN,
    with the reason, if the analysis fails); `files` as for run_batch."""
    from ..analysis.linearize import operating_point
    from ..analysis.loop import loop_at
    from .provenance import materialize

    if files:
        graph_path = materialize(files, graph_path)
    try:
        rep = loop_at(operating_point(graph_path, "home", overrides), open_at)
        return {"cell": key, "phase_margin_deg": float(rep.pm_deg), "gain_margin_db": float(rep.gm_db),
                "peak_sensitivity": float(rep.ms), "analysis": "ok"}
    except Exception as e:  # an unstable or unanalysable cell is a result too
        return {"cell": key, "phase_margin_deg": np.nan, "gain_margin_db": np.nan, "peak_sensitivity": np.nan,
                "analysis": f"error: {_one_line(e)}"}
