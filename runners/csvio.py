"""CSV signals: column `t`, then `NAME` for a scalar and `NAME[i]` for element i (C order).

CsvLog streams rows to disk as the run goes (nothing grows in memory) and flushes on close.
read_inputs parses a replay file into per-tick values of the graph inputs.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass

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


@dataclass
class Replay:
    t: np.ndarray  # (rows,)
    values: dict[str, np.ndarray]  # input name -> (rows, *shape)
    missing: list[str]  # inputs without columns: held at their defaults
    bad_cells: int  # cells that were empty or not numbers: read as NaN (rejected, held)


def read_inputs(path, input_shapes: dict[str, tuple]) -> Replay:
    """Parse a replay CSV; ValueError names the column or row at fault."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file (expected a header `t,X[0],...`)")
    header, body = [h.strip() for h in rows[0]], rows[1:]
    if "t" not in header:
        raise ValueError(f"{path}:1: no column `t`")
    where: dict[str, dict[int, int]] = {}
    for c, h in enumerate(header):
        if h == "t":
            continue
        m = COLUMN.match(h)
        if not m or m.group("name") not in input_shapes:
            raise ValueError(f"{path}:1: column {h!r} is not a graph input "
                             f"(inputs: {', '.join(input_shapes)}; columns NAME[i])")
        name, shape = m.group("name"), input_shapes[m.group("name")]
        size = int(np.prod(shape)) if shape else 1
        i = 0 if m.group("i") is None else int(m.group("i"))
        if i >= size or (m.group("i") is None) != (shape == ()):
            raise ValueError(f"{path}:1: column {h!r} does not fit input {name} of shape {list(shape)}")
        where.setdefault(name, {})[i] = c
    for name, cols in where.items():
        size = int(np.prod(input_shapes[name])) if input_shapes[name] else 1
        if len(cols) != size:
            absent = [f"{name}[{i}]" for i in range(size) if i not in cols]
            raise ValueError(f"{path}:1: input {name} lacks columns {', '.join(absent)}")
    bad = 0

    def num(cell):
        nonlocal bad
        try:
            return float(cell)
        except ValueError:
            bad += 1
            return math.nan

    table = np.empty((len(body), len(header)))
    for r, row in enumerate(body):
        if len(row) != len(header):
            raise ValueError(f"{path}:{r + 2}: {len(row)} cells, expected {len(header)}")
        table[r] = [num(c) for c in row]
    tcol = header.index("t")
    values = {}
    for name, cols in where.items():
        shape = input_shapes[name]
        arr = table[:, [cols[i] for i in range(len(cols))]]
        values[name] = arr.reshape((len(body),) + shape)
    return Replay(table[:, tcol], values, [n for n in input_shapes if n not in where], bad)
