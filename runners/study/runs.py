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
from dataclasses import dataclass

import numpy as np

ROW_FIXED = ("cell", "scenario", "seed", "status", "wall_s")


@dataclass(frozen=True)
class Recording:
    """One run as a custom metric function sees it (study file `custom_metrics: FILE.py:NAME`):
    the ball recorder's samples (at the plant's ticks, at most 100 Hz), in SI units, {P} frame.

        def NAME(run: Recording) -> dict[str, float]: ...   # one number per name in `metrics:`

    t (n,) s; X (n, 4) ball (x, y, xdot, ydot) m, m/s; r (n, 4) the reference; tilt (n,) rad the
    plate's tilt from level; on_plate (n,) 1 or 0; q, qdot (n, 6) rad, rad/s the firmware's joints
    (None in a graph without one); scenario the scenario's name.
    """

    scenario: str
    t: np.ndarray
    X: np.ndarray
    r: np.ndarray
    tilt: np.ndarray
    on_plate: np.ndarray
    q: np.ndarray | None
    qdot: np.ndarray | None

    @classmethod
    def of(cls, rec, scenario: str) -> Recording:
        n = rec.n
        return cls(scenario, rec.t[:n].copy(), rec.X[:n].copy(), rec.r[:n].copy(), rec.tilt_rad()[:n].copy(),
                   rec.on[:n].copy(), None if rec.q is None else rec.q[:n].copy(),
                   None if rec.qdot is None else rec.qdot[:n].copy())


_custom: dict[str, object] = {}  # digest of the source -> the function, imported once per process


def custom_function(custom: dict):
    """The custom metric function of `custom` ({file, function, text}), from this worker's own
    copy of its source."""
    import importlib.util

    from .provenance import digest, materialize

    key = digest([custom["text"], custom["function"]])
    if key not in _custom:
        path = materialize({custom["file"]: custom["text"]}, custom["file"])
        spec = importlib.util.spec_from_file_location(f"plateflow_metrics_{key}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _custom[key] = getattr(module, custom["function"])
    return _custom[key]


def _log(g, spec: dict, path: str, meta: dict):
    """An MCAP log of one run and its observers, as `plateflow run --log run.mcap --signals ...` writes it."""
    from plateflow.runners.recordings.signallog import SignalLog

    pairs = [(c or s, s) for c, _, s in (item.rpartition("=") for item in spec["signals"])]
    every = max(1, round(g.rate / spec["rate"])) if spec.get("rate") else None
    log = SignalLog(path, g, pairs, meta, every=every)
    return log, log.observers()


def run_unit(graph_path: str, overrides: dict, duration: float, seeds: list[int], metrics: list[str],
             log: dict | None = None, compiled: bool = False, custom: dict | None = None,
             scenario: str = "") -> list[dict]:
    """Rows of the given seeds of one (cell, scenario): status, wall_s and the metrics. With `log`
    ({signals, rate, folder, name}) each run also writes folder/name-seedS.mcap; `compiled`: the
    graph runs its numba kernels (the same results); `custom` ({file, function, text}): the
    study's own metric function adds its numbers (Recording)."""
    from plateflow.graph import load_graph
    from plateflow.runners.ballplate.scenario import BallRun
    from plateflow.runners.fixedrate.clock import SimClock
    from plateflow.runners.fixedrate.run import run

    from .model import METRICS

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
                observers.extend(obs)
            try:
                res = run(g, ticks, SimClock(g.dt), observers=observers)
            finally:
                if writer is not None:
                    writer.close()
            rec.finish(res.ticks)
            scores = rec.scores()
            if custom is not None:
                got = custom_function(custom)(Recording.of(rec, scenario))
                # a built-in metric this scenario does not compute stays NaN, with or without custom metrics
                missing = [m for m in metrics if m not in METRICS and m not in got]
                if missing:
                    raise ValueError(f"{custom['file']}:{custom['function']} returned no {', '.join(missing)} "
                                     f"(it returned {', '.join(map(str, got)) or 'nothing'})")
                scores.update({k: float(v) for k, v in got.items() if k in metrics})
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
              log: dict | None = None, compiled: bool = False, files: dict | None = None,
              custom: dict | None = None) -> list[dict]:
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
        for row in run_unit(graph_path, overrides, duration, seeds, metrics, unit_log, compiled, custom, scenario):
            out.append({"cell": key, "scenario": scenario, **values, **prov, **row})
    return out


def margins(graph_path: str, key: str, overrides: dict, open_at: str | list[str], files: dict | None = None) -> dict:
    """The cell's phase and gain margins and peak sensitivity at the home operating point, the
    worst over the loops opened at each of `open_at` (the least PM and GM, the greatest Ms; NaN,
    with the reason, if the analysis fails); `files` as for run_batch."""
    from plateflow.runners.analysis.linearize import operating_point
    from plateflow.runners.analysis.loop import loop_at

    from .provenance import materialize

    if files:
        graph_path = materialize(files, graph_path)
    try:
        op = operating_point(graph_path, "home", overrides)
        reps = [loop_at(op, at) for at in ([open_at] if isinstance(open_at, str) else open_at)]
        return {"cell": key, "phase_margin_deg": min(float(r.pm_deg) for r in reps),
                "gain_margin_db": min(float(r.gm_db) for r in reps),
                "peak_sensitivity": max(float(r.ms) for r in reps), "analysis": "ok"}
    except Exception as e:  # an unstable or unanalysable cell is a result too
        return {"cell": key, "phase_margin_deg": np.nan, "gain_margin_db": np.nan, "peak_sensitivity": np.nan,
                "analysis": f"error: {_one_line(e)}"}
