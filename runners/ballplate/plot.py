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


def run_of_log(log) -> tuple[BallRun, float] | None:
    """A closed-loop run's recording and plate size from its log (runners.recordings.readback.Log), or None if
    the log is not one: it needs the true ball (X_true), the reference (r) and the arm's joints
    (q). The reference's kind, start and period, and the plate's size and mount, come from the
    graph the log names (an MCAP log's metadata) when it loads; else the figures score the
    tracking from t = 0 on a 0.30 m plate. The tilt is the plate normal's from the joints
    (runners.recordings.scene's forward kinematics)."""
    from plateflow.runners.recordings.scene import PLATE_SIZE, Scene

    sig, meta = log.signals, log.meta
    if not {"X_true", "r", "q"} <= set(sig) or log.t.size < 2:
        return None
    rec = graph = None
    if "graph" in meta:
        from plateflow.graph import load_graph
        from plateflow.runners.cli.options import _overrides

        try:
            graph = load_graph(meta["graph"], _overrides(meta.get("overrides") or []))
            rec = BallRun.find(graph, 1)
        except Exception:  # the graph moved or changed since: the log alone
            rec = None
    if rec is None:
        rec = BallRun.__new__(BallRun)
        rec.kind, rec.t_start, rec.period, rec.amplitude, rec.centre = "from the log", 0.0, 0.0, 0.0, [0.0, 0.0]
    mount = next((b for b in graph.sched.blocks if b.type_name == "plate_motion"), None) if graph is not None else None
    rig = Scene(mount.plate_offset, mount.plate_rpy) if mount is not None else Scene()
    n = log.t.size
    rec.n, rec.t, rec.X, rec.r = n, log.t, sig["X_true"].reshape(n, 4), sig["r"].reshape(n, 4)
    rec.q = sig["q"].reshape(n, 6)
    rec.qdot = sig["qdot"].reshape(n, 6) if "qdot" in sig else None
    rec.u = None
    rec.tilt = np.array([rig.pose(q).rotation[2, 2] for q in rec.q])
    rec.on = sig["on_plate"].reshape(n) if "on_plate" in sig else np.ones(n)
    size = graph.params.get(f"{rec.ball}.size", PLATE_SIZE) if graph is not None and hasattr(rec, "ball") else PLATE_SIZE
    return rec, float(size)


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
