"""A study's results on disk: a folder of Parquet files (pyarrow), written as batches arrive.

    OUT/runs/part-<hash>.parquet      one per finished batch: a row per run
    OUT/margins/cell-<hash>.parquet   one per analysed cell

Each file is written to a temporary name and renamed, so a crash or Ctrl-C leaves only whole
files; a rerun reads the (cell, scenario, seed) keys and the analysed cells already there and
does only the rest. A batch's name is the hash of its runs' keys: a batch done twice (a worker
lost after finishing it) overwrites itself, so no row is ever duplicated.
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
            self._write(self.folder / "runs" / f"part-{_name((r['cell'], r['scenario'], r['seed']) for r in rows)}.parquet",
                        rows)

    def add_margins(self, row: dict) -> None:
        self._write(self.folder / "margins" / f"cell-{_name([row['cell']])}.parquet", [row])

    def _table(self, sub: str, columns=None) -> pa.Table | None:
        files = sorted((self.folder / sub).glob("*.parquet"))
        if not files:
            return None
        return pa.concat_tables([pq.read_table(f, columns=columns) for f in files], promote_options="default")

    def runs(self) -> pa.Table | None:
        return self._table("runs")

    def margins(self) -> pa.Table | None:
        return self._table("margins")

    def done(self) -> set[tuple[str, str, int]]:
        t = self._table("runs", ["cell", "scenario", "seed"])
        if t is None:
            return set()
        return set(zip(*(t.column(c).to_pylist() for c in ("cell", "scenario", "seed"))))

    def analysed(self) -> set[str]:
        t = self._table("margins", ["cell"])
        return set() if t is None else set(t.column("cell").to_pylist())
