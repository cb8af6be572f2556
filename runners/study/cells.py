"""A study's parameter sets ("cells"): drawn from its varied parameters, and checked against the graph before any run."""

from __future__ import annotations

import itertools
import math

import numpy as np

from .model import MAX_CELLS, Scenario, Study, StudyError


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


def _probe_cells(study: Study) -> list[dict]:
    """The first cell, and for each varied label each of its values (a continuous one's least and
    greatest drawn) in the first cell's place: every value the study sets is loaded once."""
    if not study.cells:
        return []
    first = study.cells[0]
    probes = [first]
    for v in study.vary:
        seen = [c[v.label] for c in study.cells]
        values = v.discrete if v.discrete is not None else [min(seen), max(seen)]
        probes += [{**first, v.label: x} for x in values if x != first[v.label]]
    return probes


def check_against_graph(study: Study) -> None:
    """Before any run: the graph loads (and is a ball-on-plate closed loop) with the overrides of
    every scenario and every value the cells set (_probe_cells), and `study.files` holds the
    graph's files for the workers; StudyError naming the study file's line."""
    from plateflow.compile import load_scheduled
    from plateflow.problems import GraphError

    from .provenance import graph_files

    try:
        study.files = graph_files(study.graph)
    except GraphError as e:
        raise StudyError(f"{study.path}:{study.lines.get('graph') or 0}: graph: {str(e).splitlines()[0]}") from None
    except OSError as e:
        raise StudyError(f"{study.path}:{study.lines.get('graph') or 0}: graph: cannot read {e.filename}") from None
    for sc in study.scenarios:
        for cell in _probe_cells(study):
            try:
                sched = load_scheduled(study.graph, study.overrides(cell, sc))
            except GraphError as e:
                p = e.problems[0]
                key = _study_key(study, sc, p.name)
                raise StudyError(f"{study.path}:{study.lines.get(key) or 0}: {key}: {p.name}: {p.message}"
                                 + (f" (cell {Study.key(cell)})" if cell else "")) from None
        if not ({"ball_on_plate", "reference"} <= {b.type_name for b in sched.blocks}):
            raise StudyError(f"{study.path}:{study.lines.get('graph') or 0}: graph: {study.graph} is not a ball-on-plate "
                             "closed loop (no ball_on_plate and reference blocks)")


def _study_key(study: Study, sc: Scenario, name: str) -> str:
    """Which entry of the study file set the parameter a problem names (dotted), best guess."""
    tail = name.rsplit(".", 1)[-1]
    for exact in (True, False):
        for v in study.vary:
            if any(n == name if exact else n.rsplit(".", 1)[-1] == tail for n in v.names):
                return f"vary.{v.label}"
        if any(k == name if exact else k.rsplit(".", 1)[-1] == tail for k in sc.overrides):
            return f"scenarios.{sc.name}"
        if any(k == name if exact else k.rsplit(".", 1)[-1] == tail for k in study.base):
            return "set"
    return f"scenarios.{sc.name}"
