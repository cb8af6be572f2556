"""A recorded ball-on-plate run as a PNG (matplotlib, no display needed), in four panels: the
ball path against the reference in the plate plane (with the plate's edge); x and y against
time; the tilt commands u_x, u_y; the wrist joints' travel from their start.
"""

from __future__ import annotations

import math
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .scenario import BallRun, table  # noqa: E402


def plot_run(rec: BallRun, path: str, title: str, plate_size: float | None = None) -> None:
    n = rec.n
    t, X, r = rec.t[:n], rec.X[:n] * 1e3, rec.r[:n] * 1e3
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.5))
    a = ax[0, 0]
    if plate_size:
        h = plate_size * 500
        a.plot([-h, h, h, -h, -h], [-h, -h, h, h, -h], color="0.6", lw=1, label="plate edge")
    targets = np.unique(np.round(r[:, :2], 6), axis=0)
    if len(targets) <= 10:  # a step or a hold: the targets as marks (a line between them hides under the ball)
        a.plot(targets[:, 0], targets[:, 1], "x", color="C3", ms=9, mew=2, label="reference (targets)", zorder=3)
    else:
        a.plot(r[:, 0], r[:, 1], "--", color="C1", lw=1.2, label="reference")
    a.plot(X[:, 0], X[:, 1], color="C0", lw=1.0, label="ball")
    a.set_aspect("equal", adjustable="datalim")
    a.set(xlabel="x_P (mm)", ylabel="y_P (mm)", title="ball path in the plate plane")
    a.legend(loc="upper right", fontsize=8)
    a = ax[0, 1]
    for i, name in enumerate("xy"):
        a.plot(t, X[:, i], color=f"C{i}", label=name)
        a.plot(t, r[:, i], "--", color=f"C{i}", lw=1, label=f"{name} reference")
    a.set(xlabel="t (s)", ylabel="mm", title="ball position")
    a.legend(fontsize=8)
    a = ax[1, 0]
    if rec.u is not None:
        u = rec.u[:n]
        a.plot(t, [math.degrees(v) for v in u[:, 0]], label="u_x (about -y_P)")
        a.plot(t, [math.degrees(v) for v in u[:, 1]], label="u_y (about x_P)")
    a.plot(t, np.degrees(rec.tilt_rad()), color="0.4", lw=1, label="actual plate tilt (magnitude)")
    a.set(xlabel="t (s)", ylabel="deg", title="tilt commands")
    a.legend(fontsize=8)
    a = ax[1, 1]
    if rec.q is not None:
        q = rec.q[:n]
        for j, name in zip((3, 4, 5), ("wrist_1", "wrist_2", "wrist_3")):
            a.plot(t, [math.degrees(v) for v in q[:, j] - q[0, j]], label=name)
    a.set(xlabel="t (s)", ylabel="deg from start", title="wrist joints")
    a.legend(fontsize=8)
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title, fontsize=11)
    rows = [re.split(r"\s{2,}", line.strip(), maxsplit=1) for line in table(rec.scores()).splitlines()]
    fig.text(0.01, 0.005, ";   ".join(f"{a}: {b}" for a, b in rows), fontsize=7.5, color="0.25")
    fig.tight_layout(rect=(0, 0.02, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
