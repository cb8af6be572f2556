"""What made a study's row, so that a rerun redoes exactly the rows an edit changed, and the
graph files that travel with every task, so that a worker needs no shared folder.

A row carries one digest per input (16 hex digits of SHA-1 over canonical JSON):
  prov_graph    the graph file, every file it includes and every local .py file it imports, by
                content and by place relative to the graph (not by absolute path)
  prov_run      the run's overrides (the study's set:, the scenario's, the cell's) and its duration
  prov_metrics  the metric set (and the custom metrics' function and source)
  prov_version  plateflow's version
A stored row counts as done when all four equal the study's now and its status is not an error.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

PARTS = ("prov_graph", "prov_run", "prov_metrics", "prov_version")
REASONS = {"prov_graph": "the graph changed", "prov_run": "the scenario or the parameter values changed",
           "prov_metrics": "the metric set changed", "prov_version": "plateflow's version changed"}


def digest(obj) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def graph_files(graph_path: str) -> dict[str, str]:
    """{absolute path: text} of the graph and every file it reads (includes, imported .py files);
    GraphError if the graph does not load."""
    from plateflow.loader import flatten
    from plateflow.problems import Problems

    P = Problems()
    flat = flatten(graph_path, None, P)
    P.raise_if_any()
    return {f: Path(f).read_text() for f in flat.files}


def graph_digest(files: dict[str, str], graph_path: str) -> str:
    """The digest of the graph's files by content and by their places relative to the graph's
    folder: a study folder copied or moved with its results (or the same graph installed
    elsewhere) keeps its digest, so its rows stand."""
    base = Path(graph_path).resolve().parent
    return digest(sorted((os.path.relpath(f, base), text) for f, text in files.items()))


def run_digest(overrides: dict, duration: float) -> str:
    return digest([{k: repr(v) for k, v in overrides.items()}, duration])


def stale(row: dict, now: dict) -> str | None:
    """Why a stored row must be run again (a REASONS text), or None if it stands."""
    if str(row.get("status") or "").startswith("error"):
        return "it failed before"
    for part in PARTS:
        if row.get(part) != now[part]:
            return REASONS[part] if row.get(part) is not None else "it has no provenance (an older store)"
    return None


_materialized: dict[str, str] = {}  # digest of the files -> the graph's path under this process's copy


def materialize(files: dict[str, str], graph_path: str) -> str:
    """The graph's path in a copy of `files` under a temporary folder of this process (made once
    per set of files): each file at its own absolute path below the folder, so that includes and
    imports relative to a file find their neighbours."""
    key = digest(sorted(files.items()))
    if key not in _materialized:
        root = Path(tempfile.mkdtemp(prefix="plateflow-study-"))
        for path, text in files.items():
            target = root / Path(path).relative_to(Path(path).anchor)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text)
        _materialized[key] = str(root)
    return os.path.join(_materialized[key], str(Path(graph_path).resolve().relative_to(Path(graph_path).resolve().anchor)))
