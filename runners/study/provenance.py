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


KEEP_DAYS = 30  # a copy of graph files no process has used for this long is removed
_materialized: dict[str, str] = {}  # digest of the files -> their copy's folder, written by this process


def copies_folder() -> Path:
    """Where workers keep their copies of graph files: $XDG_CACHE_HOME/plateflow/study-files
    (~/.cache/plateflow/study-files). One folder per set of files, named by its digest: a file
    set is written once per machine, whatever the number of worker processes or runs."""
    return Path(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")) / "plateflow" / "study-files"


def _prune(folder: Path) -> None:
    """Remove the copies no process has used for KEEP_DAYS (their folder's time is set at each use)."""
    import shutil
    import time

    for entry in folder.iterdir() if folder.is_dir() else ():
        try:
            if entry.is_dir() and time.time() - entry.stat().st_mtime > KEEP_DAYS * 86400:
                shutil.rmtree(entry, ignore_errors=True)
        except OSError:  # removed by another process meanwhile
            pass


def materialize(files: dict[str, str], graph_path: str) -> str:
    """The graph's path in a copy of `files` (copies_folder()/DIGEST): each file at its own
    absolute path below that folder, so that includes and imports relative to a file find their
    neighbours. Each file is written whole (a temporary name, then renamed): processes writing
    the same copy at once, or one killed while writing, leave no partial file (write_whole)."""
    from plateflow.runners.cli.options import write_whole

    key = digest(sorted(files.items()))
    if key not in _materialized:
        folder = copies_folder()
        if not _materialized:
            _prune(folder)
        root = folder / key
        root.mkdir(parents=True, exist_ok=True)
        for path, text in files.items():
            target = _below(root, path)
            if target.is_file() and target.read_text() == text:
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            write_whole(target, text)
        os.utime(root)
        _materialized[key] = str(root)
    return str(_below(Path(_materialized[key]), graph_path))


def _below(root: Path, path: str) -> Path:
    """Where the file at `path` (made absolute) is copied below `root`."""
    full = Path(path).resolve()
    return root / full.relative_to(full.anchor)
