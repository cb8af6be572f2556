"""A run log read back, from either format `plateflow run --log` writes: CSV or MCAP.

read_log gives the time column and one array per logged signal, (n,) for a scalar and
(n, k) for a vector (an MCAP rotation keeps its (n, 3, 3)); plot_log draws them.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .csvfile import COLUMN, _text
from .rostopics import UR_JOINT_NAMES


@dataclass
class Log:
    t: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)


def read_log(path) -> Log:
    """A CSV or MCAP run log; ValueError names the file and what is wrong with it."""
    if Path(path).suffix == ".mcap":
        from .mcapfile import read_mcap

        t, signals, meta = read_mcap(path)
        return Log(t, signals, meta)
    rows = list(csv.reader(io.StringIO(_text(path), newline="")))
    if len(rows) < 2 or not rows[0] or rows[0][0] != "t":
        raise ValueError(f"{path}: not a run log (a header `t,...` and at least one row)")
    header = rows[0]
    meta = {}
    if len(rows) > 2 and len(rows[-1]) < len(header):  # the writer died inside the last row
        rows = rows[:-1]
        meta["recovered"] = f"{path}: the last row is cut short (the writer did not finish): read {len(rows) - 1} rows"
    try:
        table = np.array([[float(c) for c in row] for row in rows[1:]])
    except ValueError:
        bad = next(i for i, row in enumerate(rows[1:], start=2) if not _numbers(row))
        raise ValueError(f"{path}:{bad}: a cell that is not a number") from None
    if table.shape[1:] != (len(header),):
        raise ValueError(f"{path}: rows of different lengths from the header's {len(header)}")
    groups: dict[str, list[int]] = {}
    for c, h in enumerate(header[1:], start=1):
        m = COLUMN.match(h)
        if m is None:
            raise ValueError(f"{path}:1: column {h!r} is not NAME or NAME[i]")
        groups.setdefault(m.group("name"), []).append(c)
    signals = {n: table[:, cs[0]] if len(cs) == 1 and "[" not in header[cs[0]] else table[:, cs] for n, cs in groups.items()}
    return Log(table[:, 0], signals, meta)


def _numbers(row) -> bool:
    try:
        [float(c) for c in row]
        return True
    except ValueError:
        return False


def plot_log(log: Log, path: str, names: list[str] | None, title: str) -> list[str]:
    """A PNG of the log: with a ball state and a reference (X_true and r, as the closed-loop
    graphs log them), the ball path in the plate plane and x, y against time; then a panel per
    other signal (or per name given) against time, its axis in the units an MCAP log keeps and
    joints by their UR names. (A closed-loop log with the joints gets `run --plot`'s figure
    instead: runners.ballplate.plot.run_of_log.) Returns the signals drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sig = log.signals
    for n in names or []:
        if n not in sig:
            raise ValueError(f"no signal {n!r} in the log (signals: {', '.join(sig)})")
    ball = "X_true" if "X_true" in sig else ("X" if "X" in sig else None)
    path_panels = ball is not None and "r" in sig and not names
    rest = names or [n for n in sig if not (path_panels and n in (ball, "r"))]
    n_panels = len(rest) + (2 if path_panels else 0)
    cols = 2 if n_panels > 1 else 1
    rows = -(-n_panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.6 * rows), squeeze=False)
    ax = iter(axes.flat)
    t = log.t
    if path_panels:
        X, r = sig[ball] * 1e3, sig["r"] * 1e3
        a = next(ax)
        a.plot(r[:, 0], r[:, 1], "--", color="C1", lw=1.2, label="reference")
        a.plot(X[:, 0], X[:, 1], color="C0", lw=1.0, label="ball")
        a.set_aspect("equal", adjustable="datalim")
        a.set(xlabel="x_P (mm)", ylabel="y_P (mm)", title="ball path in the plate plane")
        a.legend(fontsize=8)
        a = next(ax)
        for i, axis in enumerate("xy"):
            a.plot(t, X[:, i], color=f"C{i}", label=axis)
            a.plot(t, r[:, i], "--", color=f"C{i}", lw=1, label=f"{axis} reference")
        a.set(xlabel="t (s)", ylabel="mm", title="ball position")
        a.legend(fontsize=8)
    units = log.meta.get("units", {})
    for n in rest:
        a = next(ax)
        v = sig[n].reshape(len(t), -1)
        unit = units.get(n)
        joints = v.shape[1] == 6 and unit and set(unit) <= {"rad", "rad/s"}
        for i in range(v.shape[1]):
            label = UR_JOINT_NAMES[i] if joints else (f"{n}[{i}]" if v.shape[1] > 1 else n)
            a.plot(t, v[:, i], lw=1, label=label)
        shown = sorted(set(unit), key=unit.index) if unit else []
        a.set(xlabel="t (s)", ylabel=", ".join(shown), title=n)
        if v.shape[1] <= 9:
            a.legend(fontsize=7)
    for a in ax:
        a.axis("off")
    for a in axes.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return ([ball, "r"] if path_panels else []) + rest
