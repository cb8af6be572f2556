"""Gain tuning: Optuna's constrained TPE over a robustness set, trials evaluated on Dask.

The tune file is a study file (graph, scenarios, vary: the robustness set, seeds, margins)
with a `tune:` section:

    tune:
      params: {ctl.kp: [0.6, 2.5], ctl.kd: [0.3, 1.2]}      # uniform in [low, high]; or {loguniform: [lo, hi]}
      objective: {metric: rms_error_m, scenario: circle}    # the worst over the set and the seeds
      constraints:                                          # every one must hold in every cell
        phase_margin_deg: ">= 45"                           # the analysis of each cell (margins: in the file)
        gain_margin_db: ">= 6"
        peak_sensitivity: "<= 2"
        overshoot_pct: "<= 10"                              # the runs: worst over the set and the seeds
        on_plate: always                                    # no run may lose the ball
      trials: 40
      parallel: 4                                           # trials asked at once (default 4)

A trial is every run of the robustness set with the trial's values (every cell, scenario and
seed), and every cell's analysis (both loops where margins: opens both), submitted together to
the cluster; `parallel` trials are asked of Optuna at once and told when their tasks are back
(ask-and-tell). The batch is fixed, not the worker count, so a tune gives the same trials on
one worker or many. A constraint's violation is its excess (positive), which
Optuna's TPE takes as infeasible. The end: the best feasible trial's whole set is run again from
scratch beside the defaults', and its values written as an overrides file (`plateflow run
--set-file`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .model import MARGINS, METRICS, Study, StudyError
from .runs import margins, run_batch

CONSTRAINT = re.compile(r"^\s*(<=|>=)\s*(-?[\d.]+(?:e-?\d+)?)\s*$")


@dataclass
class Tuning:
    params: dict[str, tuple[str, float, float]]  # name -> (uniform | loguniform, low, high)
    metric: str
    scenario: str
    constraints: dict[str, tuple[str, float]]  # name -> (<= | >=, bound); on_plate -> ("always", 0)
    trials: int
    parallel: int | None


def load_tuning(study: Study, doc: dict) -> Tuning:
    where = f"{study.path}: tune"
    if not isinstance(doc, dict):
        raise StudyError(f"{where}: expected a mapping with params:, objective:, constraints:, trials:")
    params = {}
    for name, spec in (doc.get("params") or {}).items():
        kind, bounds = ("uniform", spec) if isinstance(spec, list) else next(iter(spec.items()), (None, None))
        if kind not in ("uniform", "loguniform") or not isinstance(bounds, list) or len(bounds) != 2 \
                or not all(isinstance(b, (int, float)) for b in bounds) or not bounds[0] < bounds[1] \
                or (kind == "loguniform" and bounds[0] <= 0):
            raise StudyError(f"{where}.params.{name}: expected [low, high] (low < high) or {{loguniform: [low, high]}}")
        params[name] = (kind, float(bounds[0]), float(bounds[1]))
    if not params:
        raise StudyError(f"{where}.params: name at least one parameter to search, with its bounds")
    obj = doc.get("objective") or {}
    metric, scenario = obj.get("metric"), obj.get("scenario", study.scenarios[0].name)
    if metric not in METRICS:
        raise StudyError(f"{where}.objective.metric: expected one of {', '.join(METRICS)}, got {metric!r}")
    if scenario not in {s.name for s in study.scenarios}:
        raise StudyError(f"{where}.objective.scenario: {scenario!r} is not a scenario of the file")
    cons = {}
    for name, text in (doc.get("constraints") or {}).items():
        if name == "on_plate":
            if text not in ("always", True):
                raise StudyError(f"{where}.constraints.on_plate: expected always")
            cons[name] = ("always", 0.0)
            continue
        m = CONSTRAINT.match(str(text))
        if name not in METRICS + MARGINS or m is None:
            raise StudyError(f"{where}.constraints.{name}: expected a metric or margin and '<= N' or '>= N', got {text!r}")
        if name in MARGINS and not study.margins:
            raise StudyError(f"{where}.constraints.{name}: a margin needs margins: {{open_at: SIGNAL}} in the file")
        cons[name] = (m.group(1), float(m.group(2)))
    trials = doc.get("trials", 40)
    if not isinstance(trials, int) or not 1 <= trials <= 10_000:
        raise StudyError(f"{where}.trials: expected 1 to 10000, got {trials!r}")
    parallel = doc.get("parallel")
    return Tuning(params, metric, scenario, cons, trials, parallel)


def _tasks(client, study: Study, tuning: Tuning, values: dict):
    """Futures of every run of the robustness set with `values`, and of every cell's analysis."""
    metrics = sorted(set(study.metrics) | {tuning.metric} | {n for n in tuning.constraints if n in METRICS})
    units = []
    for cell in study.cells:
        for sc in study.scenarios:
            units.append((Study.key(cell), cell, sc.name, study.overrides(cell, sc, values), sc.duration,
                          list(range(study.seeds)), {}))
    runs = [client.submit(run_batch, study.graph, [u], metrics, None, False, study.files, study.custom, pure=False)
            for u in units]
    analyses = ([client.submit(margins, study.graph, Study.key(c), study.overrides(c, extra=values),
                               study.margins["open_at"], study.files, pure=False) for c in study.cells]
                if study.margins else [])
    return runs, analyses


def evaluate(rows: list[dict], analyses: list[dict], tuning: Tuning) -> dict:
    """The trial's objective (worst over the set), constraint violations and the figures behind them."""
    out: dict = {"runs": len(rows), "failed": sum(r["status"] != "ok" for r in rows)}
    sel = [r[tuning.metric] for r in rows if r["scenario"] == tuning.scenario]
    worst = max((v for v in sel if not math.isnan(v)), default=math.inf)
    out["objective"] = worst if out["failed"] == 0 else math.inf
    violations = {}
    for name, (op, bound) in tuning.constraints.items():
        if name == "on_plate":
            violations[name] = float(out["failed"])
            continue
        vals = [a[name] for a in analyses] if name in MARGINS else [r[name] for r in rows if not math.isnan(r[name])]
        if not vals or any(math.isnan(v) for v in vals):
            violations[name] = math.inf
            continue
        out[f"worst_{name}"] = min(vals) if op == ">=" else max(vals)
        violations[name] = bound - min(vals) if op == ">=" else max(vals) - bound
    out["violations"] = violations
    return out


def violated(res: dict, tuning: Tuning) -> list[str]:
    """The constraints evaluate()'s figures `res` break, each with its worst value and bound."""
    out = []
    for name, v in res["violations"].items():
        if not v > 0:
            continue
        op, bound = tuning.constraints[name]
        if name == "on_plate":
            out.append(f"on_plate: the ball left the plate in {res['failed']} of {res['runs']} runs")
        elif f"worst_{name}" in res:
            out.append(f"{name} {shown(res[f'worst_{name}'], name)} (must be {op} {bound:g})")
        else:
            out.append(f"{name} not computed in every run (must be {op} {bound:g})")
    return out


def _suggest(trial, tuning: Tuning) -> dict:
    return {name: trial.suggest_float(name, lo, hi, log=kind == "loguniform") for name, (kind, lo, hi) in tuning.params.items()}


PARALLEL = 4  # trials asked of Optuna at once by default: a constant, so the result does not depend on the cluster


def tune(study: Study, tuning: Tuning, client, seed: int = 0, log=print):
    """Run the search; returns (optuna study, best feasible trial or None)."""
    import optuna
    from distributed import wait

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(10, tuning.trials))
    ost = optuna.create_study(direction="minimize", sampler=sampler)
    parallel = tuning.parallel or PARALLEL
    done = 0
    while done < tuning.trials:
        asked = [ost.ask() for _ in range(min(parallel, tuning.trials - done))]
        jobs = [(t, _suggest(t, tuning)) for t in asked]
        jobs = [(t, v, *_tasks(client, study, tuning, v)) for t, v in jobs]
        wait([f for _, _, runs, ana in jobs for f in runs + ana])
        for t, values, runs, ana in jobs:
            res = evaluate([r for f in runs for r in f.result()], [f.result() for f in ana], tuning)
            cons = [min(v, 1e9) for v in res["violations"].values()]
            for name, v in zip(res["violations"], cons):
                t.set_constraint(name, v)  # feasible when every one is <= 0
            t.set_user_attr("constraints", cons)
            t.set_user_attr("figures", {k: v for k, v in res.items() if k != "violations"})
            value = res["objective"] if math.isfinite(res["objective"]) else 1e3
            ost.tell(t, value)
            done += 1
            why = violated(res, tuning)
            log(f"trial {t.number:3d}: " + ", ".join(f"{k}={v:.4g}" for k, v in values.items())
                + f"  worst {tuning.metric} {shown(res['objective'], tuning.metric)}"
                + (f"  (infeasible: {'; '.join(why)})" if why else ""))
    feasible = [t for t in ost.trials if t.user_attrs.get("constraints") and all(c <= 0 for c in t.user_attrs["constraints"])]
    best = min(feasible, key=lambda t: t.value) if feasible else None
    return ost, best


def robustness_table(study: Study, tuning: Tuning, client, candidates: dict[str, dict]) -> tuple[str, dict]:
    """Each candidate's whole robustness set run from scratch: its objective and constraints, side by side."""
    figures = {}
    for label, values in candidates.items():
        runs, ana = _tasks(client, study, tuning, values)
        figures[label] = evaluate([r for f in runs for r in f.result()], [f.result() for f in ana], tuning)
    names = ["objective"] + [f"worst_{n}" for n in tuning.constraints if n != "on_plate"] + ["failed"]
    head = ["figure"] + list(candidates)
    rows = [[f"worst {tuning.metric} ({tuning.scenario})" if n == "objective" else n.replace("worst_", "worst ")]
            + [shown(figures[c].get(n, math.nan), tuning.metric if n == "objective" else n) for c in candidates]
            for n in names]
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    text = "\n".join(["  ".join(h.ljust(w) for h, w in zip(head, widths))]
                     + ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows])
    return text, figures


def shown(v, name: str) -> str:
    """A figure as printed: lengths in mm, infinite as infeasible."""
    if isinstance(v, int):
        return str(v)
    if math.isinf(v):
        return "infeasible"
    return f"{v * 1e3:.3f} mm" if name.endswith("_m") else f"{v:.4g}"
