"""Closed-loop figures of merit from sampled signals: step response and path tracking.

Positions are 2-vectors in the plate plane (m); times in s. Definitions:

- settling time (band b, default 2 %): time from the step until the error |p - p_final| stays
  within b |step| for the rest of the run; NaN if it is outside the band at the last sample.
- overshoot: largest travel past the target along the step direction, in % of |step|.
- steady-state error: mean |p - p_final| over the last `tail` s.
- tracking error: RMS and max of |p - r| over samples from `t_from` on.
"""

from __future__ import annotations

import numpy as np


def step_response(t: np.ndarray, p: np.ndarray, start: np.ndarray, final: np.ndarray, t_step: float,
                  band: float = 0.02, tail: float = 1.0) -> dict:
    """Settling time (s), overshoot (%) and steady-state error (m) of positions p (n, 2)."""
    step = np.asarray(final, float) - np.asarray(start, float)
    size = float(np.hypot(*step))
    after = t >= t_step
    tt, pp = t[after], p[after]
    err = np.hypot(*(pp - final).T)
    outside = np.nonzero(err > band * size)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == err.size - 1:
        settling = float("nan")
    else:
        settling = float(tt[outside[-1] + 1] - t_step)
    past = (pp - final) @ (step / size)  # signed travel beyond the target along the step
    overshoot = max(0.0, float(past.max())) / size * 100.0
    last = tt >= tt[-1] - tail
    return {"settling_s": settling, "overshoot_pct": overshoot, "steady_state_error_m": float(err[last].mean())}


def tracking(t: np.ndarray, p: np.ndarray, r: np.ndarray, t_from: float) -> dict:
    """RMS and max of |p - r| (m) over t >= t_from."""
    sel = t >= t_from
    e = np.hypot(*(p[sel] - r[sel]).T)
    if e.size == 0:
        return {"rms_error_m": float("nan"), "max_error_m": float("nan")}
    return {"rms_error_m": float(np.sqrt(np.mean(e * e))), "max_error_m": float(e.max())}
