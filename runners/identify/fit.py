"""Fit a model graph's parameters to a recording: bounded least squares on the simulated error.

The recording is put on the model's tick grid by the replay's causal rule (runners.bagreplay):
the model's inputs take the recorded topics' samples as a live graph would, and each compared
topic's samples are the ticks where its sample count grows (a camera's held frames, a sample
equal to the one before it, which a tracker sends again for a frame it dropped, left out: they
are no measurement). A simulation of the model with
parameters p gives its outputs at those ticks (each output as its block last computed it), and
the error is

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
local minimum no continuous step leaves. Each evaluation computes only the blocks its change
reaches (runners.identify.reuse).

Each signal's error is then put in units of its own RMS at the fit (its noise, estimated), and
the fit made again: the likelihood with one noise variance per signal. Statistics at that fit,
from the Jacobian J of those unit-variance errors: the covariance (J^T J)^-1 (inverted with its
columns scaled to unit norm), 95 % intervals +-1.96 sigma, and the correlation matrix. A
parameter whose interval is wider than its bounds, or correlated beyond MAX_CORRELATION with
another, is not identified from this recording: reported with the reason and left at its start.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .reuse import Cones
from .spec import Ident, IdentError, Parameter

MAX_CORRELATION = 0.95
AT_BOUND = 1e-6  # of the bounds' width: an estimate this close to a bound is at it
NOISE_FACTOR = 2.0  # a signal's residual RMS above this x its stated noise: the fit did not converge
Z95 = 1.959963984540054
WINDOW_SLACK_S = 0.1  # a window may end this far past the recording's last sample (a 20 s session's is at 19.999 s)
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


class Session:
    """The recording on the model's tick grid, and the model simulated on it."""

    def __init__(self, ident: Ident):
        from plateflow.graph import load_graph
        from plateflow.problems import GraphError
        from plateflow.runners.bagreplay import read_recording

        self.ident = ident
        try:
            self.base = load_graph(ident.model, ident.overrides)
        except GraphError as e:
            p = e.problems[0]
            raise IdentError(f"{ident.path}:{ident.lines.get('set') or ident.lines.get('model') or 0}: model: "
                             f"{p.name}: {p.message}") from None
        g = self.base
        for name in ident.inputs:
            if name not in g.input_specs:
                raise IdentError(f"{ident.path}:{ident.lines.get(f'inputs.{name}') or 0}: inputs.{name}: not an input of "
                                 f"{g.name} (inputs: {', '.join(g.input_specs) or 'none'})")
        for c in ident.compare:
            if c.output not in g.output_specs:
                raise IdentError(f"{ident.path}:{ident.lines.get(f'compare.{c.output}') or 0}: compare.{c.output}: not an "
                                 f"output of {g.name} (outputs: {', '.join(g.output_specs) or 'none'})")
        for p in ident.parameters:
            key = f"parameters.{p.name}"
            if p.target not in g.params:
                raise IdentError(f"{ident.path}:{ident.lines.get(key) or 0}: {key}: no parameter {p.target} in {g.name}")
            base = np.asarray(g.params[p.target], float)
            if (p.index is None) != (base.ndim == 0) or (p.index is not None and p.index >= base.size):
                raise IdentError(f"{ident.path}:{ident.lines.get(key) or 0}: {key}: {p.target} is "
                                 + ("a number: no [i]" if base.ndim == 0 else f"a vector of {base.size}: name an element "
                                    f"{p.target}[0..{base.size - 1}]"))
        shapes = {n: g.input_specs[n].shape for n in ident.inputs}
        shapes.update({f"_rec_{c.output}": tuple(g.shape(c.output)) for c in ident.compare})
        shapes.update({f"_seq_{c.output}": () for c in ident.compare})
        shapes.update({f"_seqin_{n}": () for n in ident.inputs})
        spec = ",".join([f"{t}={n},{t}:seq=_seqin_{n}" for n, t in ident.inputs.items()]
                        + [f"{c.topic}=_rec_{c.output},{c.topic}:seq=_seq_{c.output}" for c in ident.compare])
        defaults = {n: np.zeros(s) for n, s in shapes.items()}
        defaults.update({n: (np.zeros(io.shape) if io.default is None else np.array(io.default, float))
                         for n, io in g.input_specs.items() if n in shapes})
        try:
            replay = read_recording(ident.recording, spec, shapes, defaults, g.dt)
        except ValueError as e:
            raise IdentError(f"{ident.path}:{ident.lines.get('recording') or 0}: recording: {e}") from None
        except Exception as e:  # the decoders' own (a corrupt chunk: zstd, lz4, struct): the file, not this code
            raise IdentError(f"{ident.recording}: cannot be read ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else 'no detail'}): "
                             "a corrupt or truncated recording") from None
        # the windows' origin: the recording's first sample, or (windows_from: inputs) the first
        # sample of a model input (the first command the driver received: a session's start,
        # however long the controller took to start after the recorder)
        self.origin = 0.0
        if ident.windows_from == "inputs":
            got = [np.flatnonzero(replay.values[f"_seqin_{n}"] > 0) for n in ident.inputs]
            firsts = [int(k[0]) for k in got if k.size]
            if not firsts:
                raise IdentError(f"{ident.path}:{ident.lines.get('windows_from') or 0}: windows_from: inputs: no sample of "
                                 f"{', '.join(ident.inputs.values())} in {ident.recording.name}")
            self.origin = min(firsts) * g.dt
        windows = [(a + self.origin, b + self.origin) for a, b in ident.windows]
        length = replay.t.size * g.dt - self.origin  # s of recording on the model's grid, from the origin
        for i, (a, b) in enumerate(ident.windows):
            if b > length + WINDOW_SLACK_S:
                where = (f"--window {a:g},{b:g}" if ident.windows_given else
                         f"{ident.path}:{ident.lines.get(f'windows[{i}]') or 0}: windows[{i}] [{a:g}, {b:g}]")
                since = f" from its first input sample (at {self.origin:.2f} s)" if self.origin else ""
                raise IdentError(f"{where}: {'starts' if a >= length else 'ends'} past the end of {ident.recording.name}, "
                                 f"which holds {length:.2f} s{since} (a shorter session, or a file cut short): fit a "
                                 f"window inside it")
        # the model is simulated up to the last window's end, not past it: a fit of the first 6 s of a
        # 20 s session costs 6 s of simulation an evaluation
        self.n = replay.t.size if not windows else min(replay.t.size, int(max(b for _, b in windows) / g.dt) + 2)
        self.dt = g.dt
        self.inputs = {n: replay.values[n][:self.n] for n in ident.inputs}
        self.compared = []  # (compare, its producer period, sample ticks, recorded values there)
        self.held = {}  # compared camera signal -> its held frames left out
        for c in ident.compare:
            seq = replay.values[f"_seq_{c.output}"]
            ticks = np.flatnonzero(np.diff(np.concatenate([[0.0], seq])) > 0)
            sig = g.sched.outputs[c.output].signal
            held = np.zeros(ticks.size, bool)
            if sig.block is not None and sig.block.type_name == "camera":  # a dropped frame is sent again, held: no news
                rec = replay.values[f"_rec_{c.output}"][ticks].reshape(ticks.size, -1)
                held[1:] = np.all(rec[1:] == rec[:-1], axis=1)
            t = ticks * g.dt
            inside = np.ones(ticks.size, bool) if not windows else np.any(
                [(t >= a) & (t <= b) for a, b in windows], axis=0)
            if sig.block is not None and sig.block.type_name == "camera":
                self.held[c.output] = int((held & inside).sum())
            ticks = ticks[inside & ~held]
            if ticks.size == 0:
                raise IdentError(f"{ident.path}:{ident.lines.get(f'compare.{c.output}') or 0}: compare.{c.output}: no "
                                 f"sample of {c.topic} inside the windows")
            every = g.sched.every[sig.block.name] if sig.block is not None else 1
            self.compared.append((c, every, ticks, replay.values[f"_rec_{c.output}"][ticks].reshape(ticks.size, -1)))
        self.samples = sum(r.size for *_, r in self.compared)
        self.evaluations = 0
        self.cones = Cones(g.sched, {c.output: (g.sched.outputs[c.output].signal.block.name
                                                if g.sched.outputs[c.output].signal.block is not None else None)
                                     for c in ident.compare})

    def overrides(self, values: dict[str, float], fixed: dict | None = None) -> dict:
        """The model's overrides for parameter values {name as written: value}: `fixed` (default
        the file's `set:`), then each parameter (a stepped one on its steps, an element within
        its vector)."""
        out = dict(self.ident.overrides if fixed is None else fixed)
        for p in self.ident.parameters:
            v = values[p.name]
            if p.step is not None:
                v = round(v / p.step) * p.step
            if p.index is None:
                out[p.target] = float(v)
            else:
                vec = np.array(out.get(p.target, self.base.params[p.target]), float)
                vec[p.index] = v
                out[p.target] = vec.tolist()
        return out

    def simulate(self, values: dict[str, float], only: set[str] | None = None) -> dict[str, np.ndarray]:
        """{compared output: its values at its sample ticks, (ticks, size)} of the model with these
        values, for the compared outputs in `only` (default all); only the blocks that these
        values change are computed, the others played back from earlier runs (runners.identify.reuse)."""
        from plateflow.compile import load_scheduled
        from plateflow.graph import Graph
        from plateflow.runners.clock import SimClock
        from plateflow.runners.csvio import Replay
        from plateflow.runners.run import run

        from .reuse import recorder, reduced

        self.evaluations += 1
        sched = load_scheduled(self.ident.model, self.overrides(values))
        used = [entry for entry in self.compared if only is None or entry[0].output in only]
        ran, play, key = self.cones.plan(sched, [c.output for c, *_ in used])
        g = Graph(reduced(sched, ran, play), compiled=True, played=play)
        stores, observers, kept = {}, [], []
        for c, every, ticks, _ in used:
            read = g.reader(c.output)
            out = np.full(((self.n - 1) // every + 1, int(np.prod(g.shape(c.output))) or 1), np.nan)

            def keep(k, out=out, read=read, every=every):
                out[k // every] = read()
            observers.append((every, keep))
            stores[c.output] = out
        for name in ran:  # each block that runs: its outputs after each of its firings, for the cache
            ports = [f"{name}.{p.name}" for p in g.blocks[name].outputs]
            if ports:
                every = sched.every[name]
                record, done = recorder(g.slot(ports[0])[0], [sched.signals[q].slot for q in ports],
                                        [sched.signals[q].shape for q in ports], (self.n - 1) // every + 1)
                observers.append((every, record))
                kept.append((name, done))
        read = self.cones.inputs_read(ran)
        inputs = {n: v for n, v in self.inputs.items() if n in read}
        run(g, self.n, SimClock(g.dt), Replay(np.arange(self.n) * g.dt, inputs, [], 0), observers, finish_limit=0.0)
        for name, done in kept:
            self.cones.keep(name, key[name], done())
        return {c.output: stores[c.output][ticks // every] for c, every, ticks, _ in used}

    def residuals(self, values: dict[str, float], only: set[str] | None = None, scale: dict | None = None) -> np.ndarray:
        """The weighted errors of the compared signals (those in `only`, else all), each divided
        by scale[signal] if given."""
        sims = self.simulate(values, only)
        scale = scale or {}
        r = np.concatenate([(c.weight * (sims[c.output] - rec)).ravel() / scale.get(c.output, 1.0)
                            for c, _, _, rec in self.compared if c.output in sims])
        return np.nan_to_num(r, nan=1e6)  # a simulation that went off the plate or blew up: a large error

    def errors(self, values: dict[str, float]) -> dict[str, np.ndarray]:
        """Per compared signal, its weighted errors."""
        sims = self.simulate(values)
        return {c.output: np.nan_to_num((c.weight * (sims[c.output] - rec)).ravel(), nan=1e6)
                for c, _, _, rec in self.compared}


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

    def solve(x0, steps, free=None, only=None, scale=None):
        """Least squares from x0 over the parameters `free` (indices; default all), on the signals
        `only`, each signal's error divided by scale[signal]."""
        free = list(range(len(cont))) if free is None else free
        if not free:
            r = session.residuals(values(x0, steps))
            return np.array(x0, float), float(r @ r) / 2, np.zeros((r.size, 0)), r

        def f(z):
            x = np.array(x0, float)
            x[free] = z
            return session.residuals(values(x, steps), only, scale)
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

    def above_noise(vals) -> list[str]:
        """The compared signals whose residual RMS at vals is over NOISE_FACTOR x their stated noise."""
        sims = session.simulate(vals)
        out = []
        for c, _, _, rec in session.compared:
            rms = float(np.sqrt(np.nanmean((sims[c.output] - rec) ** 2)))
            if c.noise is not None and not rms <= NOISE_FACTOR * c.noise:
                out.append(f"{c.output}'s residual RMS {rms:.3g} is over {NOISE_FACTOR:g} x its stated noise {c.noise:g}: a "
                           "local minimum, or a model that cannot make this recording")
        return out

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
    # a fit still far above a stated noise may hold a wrong step that the continuous parameters
    # make up for (a latency a frame long, the damping and the offset bent to it): the other
    # steps, cheapest at this fit first, each with the stages fitted again, until one is not
    for p in stepped:
        if not above_noise(values(best[0], fixed)):
            break
        for v in sorted((v for v in profiles[p.name] if abs(v - fixed[p.name]) > 1e-12),
                        key=profiles[p.name].get)[:STEP_REFITS]:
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
    rms, traces = {}, {}
    for c, _, ticks, rec in session.compared:
        y = sims[c.output]
        rms[c.output] = float(np.sqrt(np.nanmean((y - rec) ** 2)))
        traces[c.output] = (ticks * session.dt, rec, y)
    failed = above_noise(final)
    return Fit(estimates, corr, [p.name for p in cont], rms, cost, m, session.evaluations, time.perf_counter() - t0, traces,
               failed)
