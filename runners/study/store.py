"""A study's results on disk: a folder of Parquet files (pyarrow), written as batches arrive.

    OUT/runs/part-<hash>.parquet      one per finished batch: a row per run
    OUT/margins/cell-<hash>.parquet   one per analysed cell

Each file is written to a temporary name and renamed, so a crash or Ctrl-C leaves only whole
files; a rerun reads the (cell, scenario, seed) keys and the analysed cells already there and
does only the rest. A batch's name is the hash of its runs' keys and provenance: a batch done
twice (a worker lost after finishing it) overwrites itself, so no row is ever duplicated; a row
redone after an edit is written anew and supersedes the older one (the newest file wins, and
the report reads only the rows of the study as it is now).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq


def _name(keys) -> str:
    return hashlib.sha1("\n".join(sorted(map(str, keys))).encode()).hexdigest()[:16]


class Store:
    def __init__(self, folder):
        self.folder = Path(folder)
        (self.folder / "runs").mkdir(parents=True, exist_ok=True)
        (self.folder / "margins").mkdir(parents=True, exist_ok=True)

    def _write(self, path: Path, rows: list[dict]) -> None:
        tmp = path.with_suffix(".tmp")
        pq.write_table(pa.Table.from_pylist(rows), tmp)
        os.replace(tmp, path)

    def add_runs(self, rows: list[dict]) -> None:
        if rows:
            keys = ((r["cell"], r["scenario"], r["seed"], r.get("prov_run"), r.get("prov_graph"), r.get("prov_metrics"),
                     r.get("prov_version"), r["status"]) for r in rows)
            self._write(self.folder / "runs" / f"part-{_name(keys)}.parquet", rows)

    def add_margins(self, row: dict) -> None:
        self._write(self.folder / "margins" / f"cell-{_name([row['cell']])}.parquet", [row])

    def _table(self, sub: str, columns=None) -> pa.Table | None:
        """Every file's rows; columns missing in older files read as null, an int column beside a
        float one of the same name as floats (permissive promotion)."""
        files = sorted((self.folder / sub).glob("*.parquet"), key=lambda f: (f.stat().st_mtime_ns, f.name))
        if not files:
            return None
        tables = []
        for f in files:
            t = pq.read_table(f)
            if columns is not None:
                t = t.select([c for c in columns if c in t.column_names])
            tables.append(t)
        return pa.concat_tables(tables, promote_options="permissive")

    def runs(self) -> pa.Table | None:
        return self._table("runs")

    def margins(self) -> pa.Table | None:
        return self._table("margins")

    def done(self) -> dict[tuple[str, str, int], dict]:
        """(cell, scenario, seed) -> the newest stored row's status and provenance (files in the
        order they were written; a later one supersedes)."""
        from .provenance import PARTS

        out: dict = {}
        for f in sorted((self.folder / "runs").glob("*.parquet"), key=lambda f: f.stat().st_mtime_ns):
            t = pq.read_table(f)
            cols = {c: t.column(c).to_pylist() if c in t.column_names else [None] * t.num_rows
                    for c in ("cell", "scenario", "seed", "status", *PARTS)}
            for i in range(t.num_rows):
                out[(cols["cell"][i], cols["scenario"][i], cols["seed"][i])] = {c: v[i] for c, v in cols.items()}
        return out

    def analysed(self) -> dict[str, str | None]:
        """cell -> the provenance of its newest margins row."""
        out = {}
        for f in sorted((self.folder / "margins").glob("*.parquet"), key=lambda f: f.stat().st_mtime_ns):
            t = pq.read_table(f)
            prov = t.column("prov_margins").to_pylist() if "prov_margins" in t.column_names else [None] * t.num_rows
            out.update(zip(t.column("cell").to_pylist(), prov))
        return out
