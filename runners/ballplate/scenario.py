"""A ball-on-plate closed-loop run, recorded and scored.

BallRun.find(graph) looks the loop up by block type: the `ball_on_plate` plant (true state,
on-plate flag, and the plate orientation it is fed), the `reference` generator, the
`arm_firmware` (actual joints and speeds) and the tilt commands (the signals wired into the
`wiring` block's u_x, u_y). It records them at the plant's rate, or a whole fraction of it at most 100 Hz, into arrays
sized for the run,
and scores the run by the reference's kind:

- step: settling (2 %), overshoot and steady-state error of the true ball position;
- circle, figure8, square: RMS and max tracking error after the first lap;
- hold: RMS and max error from the start;

and for every kind the largest plate tilt, the largest joint speed and whether the ball stayed
on the plate.
"""

from __future__ import annotations

import math

import numpy as np

from plateflow.graph import Graph, load_graph
from plateflow.runners.fixedrate.clock import SimClock
from plateflow.runners.fixedrate.run import run

from . import metrics

PERIODIC = ("circle", "figure8", "square")
RECORD_HZ = 100.0
MAX_RECORD = 1_000_000  # samples a run keeps for its metrics and plots (25 floats each: 200 MB); a longer run records less often


def _wired(graph: Graph, block: str, port: str):
    """A reader of the signal wired into block.port (an element if the wire selects one)."""
    w = graph.sched.wires[(block, port)]
    read = graph.reader(w.signal.name)
    return read if w.index is None else (lambda: read()[w.index])


class BallRun:
    def __init__(self, graph: Graph, ticks: int, ball: str, reference: str, firmware: str | None,
                 wiring: str | None, until_stopped: bool = False):
        self.graph, self.ball, self.reference = graph, ball, reference
        plant = graph.sched.every[ball]
        # the plant's ticks, at most 100 Hz, and a run of known length in at most MAX_RECORD samples (a
        # run until stopped records its first MAX_RECORD)
        self.every = plant * max(1, math.ceil(graph.rate / plant / RECORD_HZ),
                                 1 if until_stopped else math.ceil(ticks / plant / MAX_RECORD))
        n = min(ticks // self.every + 2, MAX_RECORD + 2)
        self.t = np.full(n, np.nan)
        self.X = np.full((n, 4), np.nan)
        self.r = np.full((n, 4), np.nan)
        self.tilt = np.full(n, np.nan)  # z_P . z_W = cos(tilt) as recorded; tilt_rad() the angle
        self.on = np.full(n, np.nan)
        self.u = np.full((n, 2), np.nan) if wiring else None
        self.q = np.full((n, 6), np.nan) if firmware else None
        self.qdot = np.full((n, 6), np.nan) if firmware else None
        self.n = 0
        self._X = graph.reader(f"{ball}.X")
        self._on = graph.reader(f"{ball}.on_plate")
        self._R = _wired(graph, ball, "R_WP")
        self._r = graph.reader(f"{reference}.r")
        self._u = (_wired(graph, wiring, "u_x"), _wired(graph, wiring, "u_y")) if wiring else None
        self._q = (graph.reader(f"{firmware}.q"), graph.reader(f"{firmware}.qdot")) if firmware else None
        p = graph.params
        self.kind = p[f"{reference}.kind"]
        self.t_start = float(p[f"{reference}.t_start"])
        self.period = float(p[f"{reference}.period"])
        self.amplitude = float(p[f"{reference}.amplitude"])
        self.centre = p[f"{reference}.centre"]

    @classmethod
    def find(cls, graph: Graph, ticks: int, until_stopped: bool = False) -> BallRun | None:
        """The recorder for this graph, or None if it is not a ball-on-plate closed loop."""
        by_type: dict[str, list[str]] = {}
        for b in graph.sched.blocks:
            by_type.setdefault(b.type_name, []).append(b.name)
        balls, refs = by_type.get("ball_on_plate", []), by_type.get("reference", [])
        if len(balls) != 1 or len(refs) != 1:
            return None
        first = lambda kind: by_type[kind][0] if len(by_type.get(kind, [])) == 1 else None  # noqa: E731
        return cls(graph, ticks, balls[0], refs[0], first("arm_firmware"), first("wiring"), until_stopped)

    def observer(self):
        return self.every, self.sample

    def sample(self, k: int) -> None:
        i = self.n
        if i == self.t.size:  # full: a run until stopped keeps its first MAX_RECORD samples
            return
        self.t[i] = k * self.graph.dt
        self.X[i] = self._X()
        self.r[i] = self._r()
        self.tilt[i] = self._R()[2, 2]  # cos(tilt); the angle is taken once, when scoring
        self.on[i] = self._on()
        if self._u is not None:
            self.u[i] = (self._u[0](), self._u[1]())
        if self._q is not None:
            self.q[i], self.qdot[i] = self._q[0](), self._q[1]()
        self.n = i + 1

    def tilt_rad(self) -> np.ndarray:
        """The plate tilt (rad), the angle between z_P and z_W, of the recorded samples."""
        return np.arccos(np.clip(self.tilt[: self.n], -1.0, 1.0))

    def finish(self, ticks_run: int) -> None:
        """Record the last tick too (a run a stop block ended falls between samples)."""
        last = ticks_run - 1
        if last >= 0 and (self.n == 0 or round(self.t[self.n - 1] / self.graph.dt) != last):
            self.sample(last)

    def scores(self) -> dict:
        """The figures of the module docstring (SI units; tilt in rad)."""
        t, X, r = self.t[: self.n], self.X[: self.n], self.r[: self.n]
        out: dict = {"scenario": self.kind, "duration_s": float(t[-1]) if t.size else 0.0}
        if self.kind == "step" and t.size:
            start = np.asarray(self.centre, float)
            out.update(metrics.step_response(t, X[:, :2], start, start + (self.amplitude, 0.0), self.t_start))
        elif t.size:
            t_from = self.t_start + (self.period if self.kind in PERIODIC else 0.0)
            out.update(metrics.tracking(t, X[:, :2], r[:, :2], t_from))
            out["scored_from_s"] = t_from
        out["max_tilt_rad"] = float(np.nanmax(self.tilt_rad())) if self.n else 0.0
        if self.qdot is not None and self.n:
            out["max_joint_speed_rad_s"] = float(np.abs(self.qdot[: self.n]).max())
        out["on_plate"] = bool(self.n and self.on[self.n - 1] == 1.0)
        return out


def table(scores: dict) -> str:
    """The scores as an aligned two-column table, in mm, degrees and rad/s."""
    rows = [("scenario", scores["scenario"])]

    def mm(key, label):
        if key in scores:
            rows.append((label, f"{scores[key] * 1e3:.2f} mm"))

    if "settling_s" in scores:
        s = scores["settling_s"]
        rows.append(("2 % settling time", "not settled" if math.isnan(s) else f"{s:.2f} s"))
        rows.append(("overshoot", f"{scores['overshoot_pct']:.1f} %"))
        mm("steady_state_error_m", "steady-state error (last 1 s)")
    if "rms_error_m" in scores:
        after = f" (from {scores['scored_from_s']:g} s)"
        if math.isnan(scores["rms_error_m"]):  # nothing to score: the run ended before the first lap did
            rows.append(("tracking error", f"not scored: the run ends at {scores['duration_s']:.2f} s, scoring starts "
                                           f"at {scores['scored_from_s']:g} s (after the first lap); run longer "
                                           f"(--duration {2 * scores['scored_from_s']:g})"))
        else:
            mm("rms_error_m", "RMS tracking error" + after)
            mm("max_error_m", "max tracking error" + after)
    rows.append(("max tilt", f"{math.degrees(scores['max_tilt_rad']):.2f} deg"))
    if "max_joint_speed_rad_s" in scores:
        rows.append(("max joint speed", f"{scores['max_joint_speed_rad_s']:.3f} rad/s"))
    rows.append(("ball on the plate", "yes" if scores["on_plate"] else "NO: it left the plate"))
    w = max(len(a) for a, _ in rows)
    return "\n".join(f"  {a:<{w}}  {b}" for a, b in rows)


def simulate(path, seconds: float, overrides: dict | None = None):
    """Run a ball-on-plate closed loop for `seconds` on the simulated clock, recorded:
    (graph, BallRun, RunResult). rec.scores() gives the figures."""
    g = load_graph(path, overrides)
    ticks = round(seconds * g.rate)
    rec = BallRun.find(g, ticks)
    if rec is None:
        raise ValueError(f"{path}: not a ball-on-plate closed loop (no ball_on_plate and reference blocks)")
    res = run(g, ticks, SimClock(g.dt), observers=[rec.observer()])
    rec.finish(res.ticks)
    return g, rec, res
