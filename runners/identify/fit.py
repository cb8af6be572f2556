"""Fit a model graph's parameters to a recording: bounded least squares on the simulated error.

A simulation of the model with parameters p on the recording (runners.identify.session) gives
its compared outputs at their recorded sample ticks, and the error is

    r(p) = [ w_s (y_s,model(k; p) - y_s,recorded(k)) ]  over the compared signals s and their
                                                         sample ticks k inside the windows.

scipy.optimize.least_squares minimises |r|^2 / 2 over the continuous parameters within their
bounds (trust-region reflective, 2-point differences, from `starts` starting points: the given
one and others drawn uniformly in the bounds), in stages along the signal chain: a signal that
few parameters move (the measured joints: the servo alone) fixes those first, on its own error,
then the next signal the rest, each stage holding what the ones before fitted, and a last fit of
all of them together from there. (The ball, replayed open loop through a plant that is not
stable, makes the whole error rugged far from the truth: a servo bandwidth 60 % off can look
better than one 25 % off; the joints alone cannot mislead it.) Each stage starts from the best
of where it is and `screen` points a free parameter drawn by Latin hypercube in their bounds: a
start in the global minimum's basin. A parameter with a `step` (a latency in whole camera frames:
the camera rounds it, so the error is flat between steps) is searched over every one of its
values in its bounds, first at the starts and again at each fit, the stages fitted again where
it moved; a fit left far above a compared signal's stated noise then tries the other values
(STEP_REFITS of them, cheapest first), each with the stages fitted again from the fit and from
the starts: a latency a frame off, with the damping and the offset bent to make up for it, is a
local minimum no continuous step leaves. Before those, a fit far above a stated noise is made
again from the starts with the error's horizon grown (the first 15 %, 30 %, 60 % of the compared
span, then all of it, each fit from the one before), at its steps and at the cheapest others: the
ball replayed open loop runs away from a wrong model the longer it runs, so the error over the
whole session has basins far from the truth (a damping several times its truth, the latency a
frame late) that a short horizon has not yet formed. Each evaluation computes only the blocks its
change reaches (runners.identify.reuse).

Each signal's error is then put in units of its own RMS at the fit (its noise, estimated), and
the fit made again: the likelihood with one noise variance per signal. Statistics at that fit,
from the Jacobian J of those unit-variance errors: the covariance (J^T J)^-1 (inverted with its
columns scaled to unit norm), 95 % intervals +-1.96 sigma, and the correlation matrix. A
parameter whose interval is wider than its bounds, or correlated beyond MAX_CORRELATION with
another, is not identified from this recording: reported with the reason and left at its start.
(Each interval is the marginal one: it already widens with a correlation. Beyond 0.99 the error's
curvature along the pair's valley is under 0.5 % of that across it, (1 - rho) / (1 + rho), and its
linearised covariance is not to be trusted.)
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .session import Session
from .spec import Parameter

MAX_CORRELATION = 0.99  # beyond it the linearised covariance of the pair is not to be trusted
AT_BOUND = 1e-6  # of the bounds' width: an estimate this close to a bound is at it
NOISE_FACTOR = 2.0  # a signal's residual RMS above this x its stated noise: the fit did not converge
Z95 = 1.959963984540054
HORIZONS = (0.15, 0.3, 0.6, 1.0)  # of the compared samples' span: the horizons of a fit from the starts (grown)
STEP_REFITS = 3  # other values of a stepped parameter refitted when the fit is far above a stated noise
MIN_SCALE = 1e-9  # a signal's error RMS (weighted units) is taken as at least this: an exact fit stays finite


@dataclass
class Estimate:
    parameter: Parameter
    value: float
    half_width: float  # of the 95 % interval (nan for a stepped parameter)
    identified: bool = True
    reason: str = ""
    profile: dict = field(default_factory=dict)  # stepped: value -> cost


@dataclass
class Fit:
    estimates: list[Estimate]
    correlation: np.ndarray  # among the continuous parameters, in their order
    continuous: list[str]
    rms: dict[str, float]  # per compared signal, in its units
    cost: float
    samples: int
    evaluations: int
    seconds: float
    traces: dict = field(default_factory=dict)  # signal -> (t, recorded, simulated) at the fit, for plots
    failed: list = field(default_factory=list)  # why the fit did not converge (a residual far above its stated noise)

    def overrides(self, session) -> dict:
        """{graph parameter: value} for --set-file: the identification file's `with:`, then the
        identified values, the others at their starts (the fixed `set:` of the model is not
        written: it says how the recording started, not what the rig is)."""
        values = {e.parameter.name: (e.value if e.identified else e.parameter.start) for e in self.estimates}
        return session.overrides(values, session.ident.export)


def fit(session: Session, progress=None) -> Fit:
    """The least-squares fit of the file's parameters (the module docstring)."""
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    ident = session.ident
    cont = [p for p in ident.parameters if p.step is None]
    stepped = [p for p in ident.parameters if p.step is not None]
    fixed = {p.name: round(p.start / p.step) * p.step for p in stepped}
    lo, hi = np.array([p.lo for p in cont]), np.array([p.hi for p in cont])

    def values(x, steps):
        return {**steps, **{p.name: float(v) for p, v in zip(cont, x)}}

    def solve(x0, steps, free=None, only=None, scale=None, until=None):
        """Least squares from x0 over the parameters `free` (indices; default all), on the signals
        `only`, each signal's error divided by scale[signal], at the samples before tick `until`."""
        free = list(range(len(cont))) if free is None else free
        if not free:
            r = session.residuals(values(x0, steps))
            return np.array(x0, float), float(r @ r) / 2, np.zeros((r.size, 0)), r

        def f(z):
            x = np.array(x0, float)
            x[free] = z
            return session.residuals(values(x, steps), only, scale, until)
        res = least_squares(f, np.asarray(x0, float)[free], bounds=(lo[free], hi[free]), x_scale=(hi - lo)[free],
                            diff_step=1e-4, method="trf", max_nfev=60)
        x = np.array(x0, float)
        x[free] = res.x
        return x, float(res.cost), res.jac, res.fun

    rng = np.random.default_rng(ident.seed)

    def screened(x0, steps, free, only):
        """The best of x0 and `screen` points a free parameter drawn by Latin hypercube in their
        bounds (the others at x0), by the cost of the signals `only`: a start in the basin of the
        global minimum, where x0 may be in another's."""
        from scipy.stats import qmc

        best, cost = np.array(x0, float), None
        points = qmc.LatinHypercube(d=len(free), seed=rng).random(ident.screen * len(free)) if ident.screen else []
        for u in [None, *points]:
            x = np.array(x0, float)
            if u is not None:
                x[free] = lo[free] + u * (hi - lo)[free]
            r = session.residuals(values(x, steps), only)
            if cost is None or float(r @ r) < cost:
                best, cost = x, float(r @ r)
        if progress and ident.screen:
            progress(f"screened {len(points)} points: start " + ", ".join(f"{cont[i].name} {best[i]:.6g}" for i in free))
        return best

    def staged(x0, steps):
        """Stages along the signal chain (the module docstring), then all together."""
        base = session.errors(values(x0, steps))
        moves = {}
        for i, p in enumerate(cont):  # which signals each parameter moves, from one step of 1 % of its bounds
            x = np.array(x0, float)
            x[i] = x[i] + 0.01 * (hi[i] - lo[i]) if x[i] + 0.01 * (hi[i] - lo[i]) <= hi[i] else x[i] - 0.01 * (hi[i] - lo[i])
            moved = session.errors(values(x, steps))
            moves[i] = {s for s in base if np.linalg.norm(moved[s] - base[s]) > 1e-9 * (1 + np.linalg.norm(base[s]))}
        order = sorted(base, key=lambda s: sum(s in m for m in moves.values()))
        x, done, seen = np.array(x0, float), set(), set()
        for s in order:
            seen.add(s)
            free = [i for i in moves if s in moves[i] and i not in done]
            if free:
                x = solve(screened(x, steps, free, seen), steps, free, seen)[0]
                done.update(free)
                if progress:
                    progress(f"stage {s}: " + ", ".join(f"{cont[i].name} {x[i]:.6g}" for i in free))
        r = session.residuals(values(x, steps))
        return x, float(r @ r) / 2, None, r

    first = min(int(ticks[0]) for _, _, ticks, _ in session.compared)
    last = max(int(ticks[-1]) for _, _, ticks, _ in session.compared)

    def grown(x0, steps):
        """Least squares over every continuous parameter on the error up to a horizon grown over
        HORIZONS of the compared samples' span, each fit from the one before. Over a short
        horizon the replayed ball has had no time to run away, so the error is smooth far from the
        truth; each longer horizon starts in the basin the shorter one found."""
        x = np.array(x0, float)
        for h in HORIZONS:
            x = solve(x, steps, until=None if h >= 1.0 else first + 1 + int(h * (last - first)))[0]
        r = session.residuals(values(x, steps))
        return x, float(r @ r) / 2, None, r

    profiles: dict[str, dict] = {}

    def search(x) -> bool:
        """Each stepped parameter over every one of its values in its bounds, the others at x;
        whether any moved. Values that cost exactly the same (the model makes no difference
        between them: a camera rounds a latency under one frame up to one) are one: of them,
        the nearest to the current value."""
        moved = False
        for p in stepped:
            tried = {}
            for n in range(math.ceil(p.lo / p.step - 1e-9), math.floor(p.hi / p.step + 1e-9) + 1):
                r = session.residuals(values(x, {**fixed, p.name: n * p.step}))
                tried[n * p.step] = float(r @ r) / 2
            profiles[p.name] = tried
            best = min(tried.values())
            pick = min((v for v, c in tried.items() if c == best), key=lambda v: abs(v - fixed[p.name]))
            if progress:
                progress(f"{p.name}: " + ", ".join(f"{v:g} -> {c:.6g}" for v, c in sorted(tried.items())))
            if abs(pick - fixed[p.name]) > 1e-12:
                fixed[p.name], moved = pick, True
        return moved

    def judged(sims) -> tuple[dict[str, float], list[str]]:
        """Each compared signal's residual RMS in these simulations (its units), and why the fit
        did not converge: the signals over NOISE_FACTOR x their stated noise."""
        rms = {c.output: float(np.sqrt(np.nanmean((sims[c.output] - rec) ** 2))) for c, _, _, rec in session.compared}
        return rms, [f"{c.output}'s residual RMS {rms[c.output]:.3g} is over {NOISE_FACTOR:g} x its stated noise "
                     f"{c.noise:g}: a local minimum, or a model that cannot make this recording"
                     for c, *_ in session.compared if c.noise is not None and not rms[c.output] <= NOISE_FACTOR * c.noise]

    def above_noise(vals) -> list[str]:
        return judged(session.simulate(vals))[1]

    def others(p) -> list[float]:
        """The STEP_REFITS values of the stepped parameter p other than its fit's, cheapest in its
        profile first; of values that cost the same (one model: search), the one nearest its start."""
        by_cost: dict[float, float] = {}
        for v, c in profiles[p.name].items():
            if c not in by_cost or abs(v - p.start) < abs(by_cost[c] - p.start):
                by_cost[c] = v
        here = min(profiles[p.name].items(), key=lambda vc: abs(vc[0] - fixed[p.name]))[1]
        return [by_cost[c] for c in sorted(by_cost) if c != here][:STEP_REFITS]

    x_start = np.array([p.start for p in cont])
    search(x_start)  # the steps first, at the starting values: the continuous fit does not bend to a wrong latency
    starts = [x_start] + [lo + rng.random(len(cont)) * (hi - lo) for _ in range(ident.starts - 1)]
    best = None
    for i, x0 in enumerate(starts):
        got = staged(x0, fixed)
        if progress:
            progress(f"start {i + 1}/{len(starts)}: cost {got[1]:.6g}")
        if best is None or got[1] < best[1]:
            best = got
    for _ in range(3):  # the steps again at the fit, and the stages again where they moved
        if not stepped or not search(best[0]):
            break
        best = staged(best[0], fixed)
    # a fit far above a stated noise: the continuous parameters are in a basin of their own (the
    # ball replayed with a damping several times its truth, say). From the starts again with the
    # horizon grown, at these steps and at the cheapest others, until one is not
    if above_noise(values(best[0], fixed)):
        for steps in [dict(fixed), *({**fixed, p.name: v} for p in stepped for v in others(p))]:
            got = grown(x_start, steps)
            if progress:
                progress("from the starts, the horizon grown, at " + ", ".join(f"{k} {v:g}" for k, v in steps.items())
                         + f": cost {got[1]:.6g} (the fit: {best[1]:.6g})")
            if got[1] < best[1]:
                best = got
                fixed.update(steps)
                if search(best[0]):  # the steps' costs at this fit (their profile); a step that moved, refitted
                    best = solve(best[0], fixed)
                if not above_noise(values(best[0], fixed)):
                    break
    # a fit still far above a stated noise may hold a wrong step that the continuous parameters
    # make up for (a latency a frame long, the damping and the offset bent to it): the other
    # steps, cheapest at this fit first, each with the stages fitted again, until one is not
    for p in stepped:
        if not above_noise(values(best[0], fixed)):
            break
        for v in others(p):
            steps = {**fixed, p.name: v}
            got = min((staged(x0, steps) for x0 in (best[0], x_start)), key=lambda g: g[1])  # from here, and afresh
            if progress:
                progress(f"{p.name} {v:g}, the stages fitted again: cost {got[1]:.6g} (at {fixed[p.name]:g}: {best[1]:.6g})")
            if got[1] < best[1]:
                best, fixed[p.name] = got, v
                search(best[0])
                if not above_noise(values(best[0], fixed)):
                    break
    # each signal's own noise: its error's RMS at the fit (weighted units), and the fit again with
    # every signal's error in units of it (the likelihood with a variance per signal), from which
    # the statistics are taken: a noise-free signal (simulated joints) neither dilutes the variance
    # of a noisy one nor gives way to it
    scale = {k: max(float(np.sqrt(np.mean(v ** 2))), MIN_SCALE) for k, v in session.errors(values(best[0], fixed)).items()}
    best = solve(best[0], fixed, scale=scale)
    x, cost, J, r = best
    m, n = r.size, len(cont)
    s2 = 1.0  # the errors are in units of each signal's own RMS at the fit: unit variance by construction
    JtJ = J.T @ J
    d = np.sqrt(np.diag(JtJ))
    seen = d > 1e-300  # a column of zeros: the recording holds no information on that parameter
    cov = np.full((n, n), np.inf)
    if seen.any():  # inverted with its columns scaled to unit norm: the signals' scales differ by many decades
        D = np.diag(1.0 / d[seen])
        cov[np.ix_(seen, seen)] = s2 * D @ np.linalg.pinv(D @ JtJ[np.ix_(seen, seen)] @ D) @ D
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd) if n else np.zeros((0, 0))
    corr = np.where(np.isfinite(corr), corr, 0.0)
    estimates = []
    for i, p in enumerate(cont):
        e = Estimate(p, float(x[i]), float(Z95 * sd[i]))
        edge = AT_BOUND * (p.hi - p.lo)
        if not e.half_width <= (p.hi - p.lo) / 2:
            e.identified, e.reason = False, (f"its 95 % interval (+-{e.half_width:.3g}) is wider than its bounds "
                                             f"[{p.lo:g}, {p.hi:g}]: the recording does not excite it")
        elif e.value <= p.lo + edge or e.value >= p.hi - edge:
            e.identified, e.reason = False, (f"at its bound ({p.lo if e.value <= p.lo + edge else p.hi:g}): the fit "
                                             "stopped there, or the truth lies beyond it")
        elif not e.half_width > 0.0:
            e.identified, e.reason = False, "a zero-width interval: the error does not change with it near the fit"
        else:
            worst = max((j for j in range(n) if j != i), key=lambda j: abs(corr[i, j]), default=None)
            if worst is not None and abs(corr[i, worst]) > MAX_CORRELATION:
                e.identified, e.reason = False, (f"correlated {corr[i, worst]:+.3f} with {cont[worst].name}: the "
                                                 "recording cannot tell them apart")
        estimates.append(e)
    for p in stepped:
        prof = profiles.get(p.name, {})
        e = Estimate(p, fixed[p.name], math.nan, profile=prof)
        costs = sorted(set(prof.values()))  # values of one cost are one model (search)
        if len(costs) > 1 and costs[1] - costs[0] < 1.92 * s2:  # within chi2(1)/2 of the best: as good
            e.identified, e.reason = False, "a neighbouring step fits as well: the recording does not tell them apart"
        estimates.append(e)
    order = {p.name: i for i, p in enumerate(ident.parameters)}
    estimates.sort(key=lambda e: order[e.parameter.name])
    final = values(x, fixed)
    sims = session.simulate(final)
    rms, failed = judged(sims)
    traces = {c.output: (ticks * session.dt, rec, sims[c.output]) for c, _, ticks, rec in session.compared}
    return Fit(estimates, corr, [p.name for p in cont], rms, cost, m, session.evaluations, time.perf_counter() - t0, traces,
               failed)
