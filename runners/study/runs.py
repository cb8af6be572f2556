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


def run_unit(graph_path: str, overrides: dict, duration: float, seeds: list[int], metrics: list[str]) -> list[dict]:
    """Rows of the given seeds of one (cell, scenario): status, wall_s and the metrics."""
    from ...graph import load_graph
    from ..ballplate.scenario import BallRun
    from ..clock import SimClock
    from ..run import run

    try:
        g = load_graph(graph_path, overrides)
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
            res = run(g, ticks, SimClock(g.dt), observers=[rec.observer()])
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


def run_batch(graph_path: str, units: list[tuple[str, dict, str, dict, float, list[int]]], metrics: list[str]) -> list[dict]:
    """units: (cell key, cell values, scenario, overrides, duration, seeds); the rows of all."""
    out = []
    for key, values, scenario, overrides, duration, seeds in units:
        for row in run_unit(graph_path, overrides, duration, seeds, metrics):
            out.append({"cell": key, "scenario": scenario, **values, **row})
    return out


def margins(graph_path: str, key: str, overrides: dict, open_at: str) -> dict:
    """The cell's phase and gain margins and peak sensitivity at the home operating point (NaN,
    with the reason, if the analysis fails)."""
    from ..analysis.linearize import operating_point
    from ..analysis.loop import loop_at

    try:
        rep = loop_at(operating_point(graph_path, "home", overrides), open_at)
        return {"cell": key, "phase_margin_deg": float(rep.pm_deg), "gain_margin_db": float(rep.gm_db),
                "peak_sensitivity": float(rep.ms), "analysis": "ok"}
    except Exception as e:  # an unstable or unanalysable cell is a result too
        return {"cell": key, "phase_margin_deg": np.nan, "gain_margin_db": np.nan, "peak_sensitivity": np.nan,
                "analysis": f"error: {_one_line(e)}"}
