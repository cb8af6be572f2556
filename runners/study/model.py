"""What a study is, once its file is read: the varied parameters, the scenarios, the study and its limits.

runners.study.spec reads a study file into these (its docstring shows the file); runners.study.cells
draws the parameter sets and checks them against the graph.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MAX_CELLS = 100_000
MAX_RUNS = 1_000_000
MAX_SEEDS = 10_000
METRICS = ("settling_s", "overshoot_pct", "steady_state_error_m", "rms_error_m", "max_error_m", "max_tilt_rad",
           "max_joint_speed_rad_s", "duration_s")
MARGINS = ("phase_margin_deg", "gain_margin_db", "peak_sensitivity")
DISTRIBUTIONS = ("values", "range", "choice", "uniform", "normal", "loguniform")
KEYS = {"graph", "set", "scenarios", "vary", "sampling", "samples", "seeds", "metrics", "margins", "scheduler", "seed",
        "batch", "doc", "tune", "log", "custom_metrics"}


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
    lines: dict = field(default_factory=dict)  # "graph", "set", "scenarios.NAME", "vary.LABEL" -> line in the file
    files: dict = field(default_factory=dict)  # the graph's files, {absolute path: text} (check_against_graph)
    custom: dict | None = None  # custom_metrics: {file, function, text} (runs.Recording gives the signature)

    def provenance(self, cell: dict, scenario: Scenario) -> dict:
        """The digests of what makes a run of this cell and scenario (study.provenance)."""
        from plateflow import __version__

        from .provenance import digest, graph_digest, run_digest

        custom = None if self.custom is None else [self.custom["function"], self.custom["text"]]
        return {"prov_graph": graph_digest(self.files, self.graph), "prov_run": run_digest(self.overrides(cell, scenario),
                scenario.duration), "prov_metrics": digest([sorted(self.metrics), custom]), "prov_version": __version__}

    def margins_provenance(self, cell: dict) -> str:
        from plateflow import __version__

        from .provenance import digest, run_digest

        return digest([digest(sorted(self.files.items())), run_digest(self.overrides(cell), 0.0), self.margins,
                       __version__])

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
