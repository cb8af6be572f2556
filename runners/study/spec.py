"""A study file: which graph, which scenarios, which parameters vary and how, how many seeds.

    graph: graphs/sim_closed_loop.yaml
    set: {reference.t_start: 0.0}             # every run (dotted names, as --set)
    scenarios:                                # name: overrides (and duration: s)
      step: {reference.kind: step, duration: 10}
      circle: {reference.kind: circle, reference.amplitude: 0.08, duration: 30}
    vary:                                     # dotted name (or a label with `names:`): a distribution
      latency: {values: [0.02, 0.033, 0.06], names: [camera.latency, estimator.latency]}
      camera.noise: {range: [0.0005, 0.002], count: 4}
      ctl.kp: {uniform: [1.0, 1.6]}           # also normal: [mean, sd], loguniform: [lo, hi], choice: [...]
    sampling: grid                            # grid (values, range, choice), random or lhs (samples: N)
    samples: 20
    seeds: 3                                  # every block with a `seed` parameter gets 0 .. seeds-1
    metrics: [settling_s, overshoot_pct, rms_error_m]     # default: every metric of the run table
    margins: {open_at: ctl.pid_x.u}           # the linear analysis once per parameter set (PM, GM, Ms)
    log: {signals: [X_true, r, q], rate: 100} # each run's MCAP log in OUT/logs/SCENARIO/ (as plateflow run --log)
    scheduler: tcp://host:8786                # an existing Dask cluster (default: a LocalCluster)

A parameter set is a "cell"; its key is the JSON of its values, so that the same file gives the
same cells (random and Latin-hypercube samples are drawn from `seed`, default 0). Limits:
MAX_CELLS parameter sets, MAX_RUNS runs, MAX_SEEDS seeds.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

MAX_CELLS = 100_000
MAX_RUNS = 1_000_000
MAX_SEEDS = 10_000
METRICS = ("settling_s", "overshoot_pct", "steady_state_error_m", "rms_error_m", "max_error_m", "max_tilt_rad",
           "max_joint_speed_rad_s", "duration_s")
MARGINS = ("phase_margin_deg", "gain_margin_db", "peak_sensitivity")
DISTRIBUTIONS = ("values", "range", "choice", "uniform", "normal", "loguniform")
KEYS = {"graph", "set", "scenarios", "vary", "sampling", "samples", "seeds", "metrics", "margins", "scheduler", "seed",
        "batch", "doc", "tune", "log"}


class StudyError(ValueError):
    """A study file that cannot be run: the message names the file and the key."""


@dataclass
class Vary:
    label: str  # the column name
    names: list[str]  # the graph parameters it sets
    kind: str  # one of DISTRIBUTIONS
    args: list

    @property
    def discrete(self) -> list | None:
        """The values a grid takes, or None for a continuous distribution."""
        if self.kind in ("values", "choice"):
            return list(self.args)
        if self.kind == "range":
            (lo, hi), n = self.args
            return np.linspace(lo, hi, n).tolist()
        return None

    def draw(self, u: np.ndarray) -> list:
        """Values for uniform numbers u in [0, 1) (inverse CDFs)."""
        from scipy import stats

        d = self.discrete
        if d is not None:
            return [d[min(int(x * len(d)), len(d) - 1)] for x in u]
        a, b = self.args
        if self.kind == "uniform":
            return (a + (b - a) * u).tolist()
        if self.kind == "loguniform":
            return np.exp(np.log(a) + (np.log(b) - np.log(a)) * u).tolist()
        return stats.norm.ppf(np.clip(u, 1e-12, 1 - 1e-12), loc=a, scale=b).tolist()  # normal: mean, sd


@dataclass
class Scenario:
    name: str
    overrides: dict
    duration: float


@dataclass
class Study:
    path: Path
    graph: str
    base: dict
    scenarios: list[Scenario]
    vary: list[Vary]
    sampling: str
    samples: int
    seeds: int
    metrics: list[str]
    margins: dict | None
    scheduler: str | None
    seed: int
    batch: int
    tune: dict | None = None  # the `tune:` section, read by plateflow tune
    log: dict | None = None  # {signals: [...], rate: Hz}: every run's MCAP log
    cells: list[dict] = field(default_factory=list)  # label -> value, one per parameter set

    def overrides(self, cell: dict, scenario: Scenario | None = None, extra: dict | None = None) -> dict:
        """The graph overrides of a run: the file's `set`, then the scenario's, the cell's values, `extra`."""
        out = {**self.base, **(scenario.overrides if scenario else {})}
        for v in self.vary:
            for n in v.names:
                out[n] = cell[v.label]
        return {**out, **(extra or {})}

    @staticmethod
    def key(cell: dict) -> str:
        return json.dumps(cell, sort_keys=True)

    @property
    def runs(self) -> int:
        return len(self.cells) * len(self.scenarios) * self.seeds


def _fail(path, where: str, message: str):
    raise StudyError(f"{path}: {where}: {message}")


def _number_list(path, where, x, n=None) -> list:
    if not isinstance(x, list) or (n is not None and len(x) != n) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x):
        _fail(path, where, f"expected a list of {n or 'some'} finite numbers, got {x!r}")
    return [float(v) for v in x]


def _vary(path, label: str, spec) -> Vary:
    where = f"vary.{label}"
    if not isinstance(spec, dict):
        _fail(path, where, f"expected a mapping such as {{values: [1, 2]}}, got {spec!r}")
    names = spec.get("names", [label])
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        _fail(path, f"{where}.names", f"expected a list of dotted parameter names, got {names!r}")
    kinds = [k for k in spec if k in DISTRIBUTIONS]
    unknown = [k for k in spec if k not in DISTRIBUTIONS and k not in ("names", "count")]
    if unknown or len(kinds) != 1:
        _fail(path, where, f"expected one of {', '.join(DISTRIBUTIONS)} (and names:, count: for a range), got "
                           f"{', '.join(map(str, spec))}")
    kind = kinds[0]
    arg = spec[kind]
    if kind in ("values", "choice"):
        if not isinstance(arg, list) or not arg or len(arg) > MAX_CELLS:
            _fail(path, f"{where}.{kind}", f"expected a non-empty list, got {arg!r}")
        args = arg
    elif kind == "range":
        count = spec.get("count")
        if not isinstance(count, int) or isinstance(count, bool) or not 2 <= count <= MAX_CELLS:
            _fail(path, f"{where}.count", f"a range needs a count of 2 to {MAX_CELLS}, got {count!r}")
        args = [_number_list(path, f"{where}.range", arg, 2), count]
    else:
        a, b = _number_list(path, f"{where}.{kind}", arg, 2)
        if kind == "normal" and b <= 0:
            _fail(path, f"{where}.normal", f"the standard deviation must be positive, got {b:g}")
        if kind in ("uniform", "loguniform") and not a < b:
            _fail(path, f"{where}.{kind}", f"expected [low, high] with low < high, got {arg!r}")
        if kind == "loguniform" and a <= 0:
            _fail(path, f"{where}.loguniform", f"the bounds must be positive, got {arg!r}")
        args = [a, b]
    return Vary(label, names, kind, args)


def load_study(path) -> Study:
    """Parse and check a study file, and draw its cells; StudyError on anything wrong."""
    from ...loader import shipped

    path = shipped(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as e:
        raise StudyError(f"{path}: cannot read: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise StudyError(f"{path}: not YAML: {e}") from None
    if not isinstance(doc, dict):
        _fail(path, "top level", "expected a mapping with graph:, scenarios:, vary:")
    unknown = sorted(set(doc) - KEYS)
    if unknown:
        _fail(path, unknown[0], f"unknown key (known: {', '.join(sorted(KEYS))})")
    graph = doc.get("graph")
    if not isinstance(graph, str):
        _fail(path, "graph", "expected the graph file to study")
    g = Path(graph)
    graph_path = g if g.is_absolute() else (path.parent / g if (path.parent / g).exists() else shipped(graph))
    base = doc.get("set") or {}
    if not isinstance(base, dict):
        _fail(path, "set", "expected a mapping of dotted names to values")
    raw = doc.get("scenarios") or {"default": {}}
    if not isinstance(raw, dict):
        _fail(path, "scenarios", "expected a mapping: name -> overrides (and duration:)")
    scenarios = []
    for name, over in raw.items():
        over = dict(over or {})
        duration = over.pop("duration", 10.0)
        if not isinstance(duration, (int, float)) or not 0 < duration <= 3600:
            _fail(path, f"scenarios.{name}.duration", f"expected 0 < s <= 3600, got {duration!r}")
        scenarios.append(Scenario(str(name), over, float(duration)))
    vary_doc = doc.get("vary") or {}
    if not isinstance(vary_doc, dict):
        _fail(path, "vary", "expected a mapping: parameter -> distribution")
    vary = [_vary(path, str(k), v) for k, v in vary_doc.items()]
    sampling = doc.get("sampling", "grid")
    if sampling not in ("grid", "random", "lhs"):
        _fail(path, "sampling", f"expected grid, random or lhs, got {sampling!r}")
    if sampling == "grid" and any(v.discrete is None for v in vary):
        cont = next(v.label for v in vary if v.discrete is None)
        _fail(path, f"vary.{cont}", "a continuous distribution needs sampling: random or lhs")
    samples = doc.get("samples", 20)
    seeds = doc.get("seeds", 1)
    for key, val, hi in (("samples", samples, MAX_CELLS), ("seeds", seeds, MAX_SEEDS)):
        if not isinstance(val, int) or isinstance(val, bool) or not 1 <= val <= hi:
            _fail(path, key, f"expected a whole number 1 to {hi}, got {val!r}")
    metrics = doc.get("metrics", list(METRICS))
    if not isinstance(metrics, list) or not set(metrics) <= set(METRICS):
        _fail(path, "metrics", f"expected a list of {', '.join(METRICS)}")
    margins = doc.get("margins")
    if margins is not None and (not isinstance(margins, dict) or not isinstance(margins.get("open_at"), str)):
        _fail(path, "margins", "expected {open_at: SIGNAL} (the signal the loop is opened at)")
    batch = doc.get("batch", 8)
    if not isinstance(batch, int) or isinstance(batch, bool) or not 1 <= batch <= 10_000:
        _fail(path, "batch", f"expected runs per task, 1 to 10000, got {batch!r}")
    log = doc.get("log")
    if log is not None and (not isinstance(log, dict) or not isinstance(log.get("signals"), list) or not log["signals"]
                            or not all(isinstance(x, str) for x in log["signals"]) or set(log) - {"signals", "rate"}
                            or not isinstance(log.get("rate", 1.0), (int, float)) or log.get("rate", 1.0) <= 0):
        _fail(path, "log", "expected {signals: [NAME or COLUMN=signal, ...], rate: Hz}")
    seed = doc.get("seed", 0)
    study = Study(path, str(graph_path), base, scenarios, vary, sampling, samples, seeds, list(metrics), margins,
                  doc.get("scheduler"), seed, batch, doc.get("tune"), log)
    study.cells = draw_cells(study)
    if len(study.cells) > MAX_CELLS or study.runs > MAX_RUNS:
        _fail(path, "vary", f"{len(study.cells)} parameter sets, {study.runs} runs: more than the {MAX_CELLS} sets "
                            f"and {MAX_RUNS} runs a study may have")
    return study


def draw_cells(study: Study) -> list[dict]:
    """The parameter sets: the grid's product, or `samples` random or Latin-hypercube draws."""
    from scipy.stats import qmc

    if not study.vary:
        return [{}]
    if study.sampling == "grid":
        grids = [v.discrete for v in study.vary]
        if math.prod(len(g) for g in grids) > MAX_CELLS:
            raise StudyError(f"{study.path}: vary: a grid of {math.prod(len(g) for g in grids)} parameter sets, more "
                             f"than {MAX_CELLS}")
        return [{v.label: x for v, x in zip(study.vary, combo)} for combo in itertools.product(*grids)]
    d = len(study.vary)
    if study.sampling == "lhs":
        u = qmc.LatinHypercube(d=d, seed=study.seed).random(study.samples)
    else:
        u = np.random.default_rng(study.seed).random((study.samples, d))
    cols = [v.draw(u[:, i]) for i, v in enumerate(study.vary)]
    return [{v.label: cols[i][j] for i, v in enumerate(study.vary)} for j in range(study.samples)]
