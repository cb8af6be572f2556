"""CSV signals: column `t`, then `NAME` for a scalar and `NAME[i]` for element i (C order).

CsvLog streams rows to disk as the run goes (nothing grows in memory) and flushes on close.
read_inputs parses a replay file into the values of the graph inputs; on_tick_grid puts its rows on
the tick grid (causally, where t is not spaced by the period).
"""

from __future__ import annotations

import csv
import io
import math
import re
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

COLUMN = re.compile(r"^(?P<name>[A-Za-z_][\w.]*)(?:\[(?P<i>\d+)\])?$")


def columns(name: str, shape: tuple) -> list[str]:
    n = int(np.prod(shape)) if shape else 0
    return [name] if not shape else [f"{name}[{i}]" for i in range(n)]


class CsvLog:
    """Write `t` and the named signals, one row per call, with round-trip float precision."""

    def __init__(self, path, names: list[str], shapes: list[tuple]):
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(["t"] + [c for n, s in zip(names, shapes) for c in columns(n, s)])
        self._scalar = [s == () for s in shapes]

    def write(self, t: float, values) -> None:
        row = [repr(t)]
        for v, scalar in zip(values, self._scalar):
            if scalar:
                row.append(repr(float(v)))
            else:
                row.extend(map(repr, np.ravel(v).tolist()))
        self._w.writerow(row)

    def close(self) -> None:
        self._f.close()


MAX_REPLAY_BYTES = 1 << 30  # a replay file: at most 1 GiB
SHOWN_BAD_CELLS = 5  # unreadable cells located one by one in the notes; the rest counted


@dataclass
class Replay:
    t: np.ndarray  # (rows,)
    values: dict[str, np.ndarray]  # input name -> (rows, *shape)
    missing: list[str]  # inputs without columns: held at their defaults
    bad_cells: int  # cells that were empty or not numbers: read as NaN (rejected, held)
    notes: list[str] = field(default_factory=list)  # what the user should know: the bad cells, located


def _text(path) -> str:
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ValueError(f"{path}: not a regular file")
        if st.st_size > MAX_REPLAY_BYTES:
            raise ValueError(f"{path}: larger than the {MAX_REPLAY_BYTES >> 30} GiB a replay file may be")
        data = p.read_bytes()
    except OSError as e:
        raise ValueError(f"{path}: cannot read: {e.strerror or e}") from None
    try:
        return data.decode("utf-8-sig")  # a byte-order mark, as spreadsheets write one, is not part of `t`
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise ValueError(f"{path}:{line}: not UTF-8 text (byte 0x{data[e.start]:02x})") from None


def read_inputs(path, input_shapes: dict[str, tuple], graph: str = "the graph", outputs: tuple = ()) -> Replay:
    """Parse a replay CSV; ValueError names the file, the line and the column at fault. Columns
    of the graph's `outputs` (a log of a run holds them beside its inputs) are skipped, noted."""
    rows = list(csv.reader(io.StringIO(_text(path), newline="")))
    if not rows:
        raise ValueError(f"{path}: empty file (expected a header `t,X[0],...`)")
    header, body = [h.strip() for h in rows[0]], rows[1:]
    if not header or header[0] != "t":
        raise ValueError(f"{path}:1: the first column must be t, got {header[0] if header else ''!r}")
    if not body:
        raise ValueError(f"{path}: no rows after the header")
    where: dict[str, dict[int, int]] = {}
    seen: dict[str, int] = {}
    skipped: list[str] = []
    for c, h in enumerate(header[1:], start=1):
        if h in seen or h == "t":
            raise ValueError(f"{path}:1: column {h} appears twice (columns {seen.get(h, 0) + 1} and {c + 1})")
        seen[h] = c
        m = COLUMN.match(h)
        if m and m.group("name") in outputs and m.group("name") not in input_shapes:
            if m.group("name") not in skipped:
                skipped.append(m.group("name"))
            continue
        if not m or m.group("name") not in input_shapes:
            raise ValueError(f"{path}:1: column {h} is not an input of {graph} "
                             f"(inputs: {', '.join(input_shapes) or 'none'}; columns NAME or NAME[i])")
        name, shape = m.group("name"), input_shapes[m.group("name")]
        size = int(np.prod(shape)) if shape else 1
        i = 0 if m.group("i") is None else int(m.group("i"))
        if i >= size or (m.group("i") is None) != (shape == ()):
            raise ValueError(f"{path}:1: column {h} does not fit input {name} of shape {list(shape)}")
        where.setdefault(name, {})[i] = c
    for name, cols in where.items():
        size = int(np.prod(input_shapes[name])) if input_shapes[name] else 1
        if len(cols) != size:
            absent = [f"{name}[{i}]" for i in range(size) if i not in cols]
            raise ValueError(f"{path}:1: input {name} lacks columns {', '.join(absent)}")
    notes, bad = [], 0
    if skipped:
        notes.append(f"{path}: columns of {', '.join(skipped)} are outputs of {graph}, not inputs: not fed")
    table = np.empty((len(body), len(header)))
    for r, row in enumerate(body):
        line = r + 2
        if len(row) != len(header):
            raise ValueError(f"{path}:{line}: {len(row)} cells, expected {len(header)}")
        for c, cell in enumerate(row):
            try:
                table[r, c] = float(cell)
            except ValueError:
                if c == 0:
                    raise ValueError(f"{path}:{line}: t is {cell!r}, not a number") from None
                table[r, c] = math.nan
                bad += 1
                if bad <= SHOWN_BAD_CELLS:
                    notes.append(f"{path}:{line}: column {header[c]} ({c + 1}): {cell[:40]!r} is not a number "
                                 "(held at the last value)")
        t = table[r, 0]
        if not math.isfinite(t):
            raise ValueError(f"{path}:{line}: t is {t}, expected a finite time")
        if r and t < table[r - 1, 0]:
            raise ValueError(f"{path}:{line}: t goes back ({body[r][0]} after {body[r - 1][0]}): rows are fed one "
                             "per tick in time order")
    if bad > SHOWN_BAD_CELLS:
        notes.append(f"{path}: {bad - SHOWN_BAD_CELLS} more unreadable cells")
    values = {}
    for name, cols in where.items():
        shape = input_shapes[name]
        arr = table[:, [cols[i] for i in range(len(cols))]]
        values[name] = arr.reshape((len(body),) + shape)
    return Replay(table[:, 0], values, [n for n in input_shapes if n not in where], bad, notes)


def on_tick_grid(replay: Replay, dt: float) -> Replay:
    """The replay resampled causally onto ticks t0 + k dt (t0 its first row's t, k = 0 .. while
    within its last row's t): each tick takes the latest row at or before it (1e-9 s of rounding
    allowed), as a recording's replay does; a replay already on that grid is returned as it is."""
    t = replay.t
    if t.size < 2 or np.allclose(np.diff(t), dt, rtol=1e-3, atol=0):
        return replay
    ticks = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    rows = np.searchsorted(t, ticks + 1e-9, side="right") - 1
    return Replay(ticks, {n: v[rows] for n, v in replay.values.items()}, replay.missing, replay.bad_cells,
                  replay.notes + [f"t is not spaced by the graph period {dt:g} s: {t.size} rows resampled onto "
                                  f"{ticks.size} ticks, each the latest row at or before it"])
