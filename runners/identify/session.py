"""A recording on a model graph's tick grid, and the model simulated on it (for runners.identify.fit).

The recording is put on the model's tick grid by the replay's causal rule (runners.recordings.bagreplay):
the model's inputs take the recorded topics' samples as a live graph would, and each compared
topic's samples are the ticks where its sample count grows (a camera's held frames, a sample
equal to the one before it, which a tracker sends again for a frame it dropped, left out: they
are no measurement). A simulation of the model with parameters p gives its outputs at those
ticks (each output as its block last computed it), computing only the blocks p's change reaches
(runners.identify.reuse).
"""

from __future__ import annotations

import numpy as np

from .reuse import Cones, column_of, firings, held_inputs, values_at
from .spec import Ident, IdentError

WINDOW_SLACK_S = 0.1  # a window may end this far past the recording's last sample (a 20 s session's is at 19.999 s)


class Session:
    """The recording on the model's tick grid, and the model simulated on it."""

    def __init__(self, ident: Ident):
        from plateflow.graph import load_graph
        from plateflow.problems import GraphError
        from plateflow.runners.recordings.bagreplay import read_recording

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
        spec = ",".join([f"{t}={n}" for n, t in ident.inputs.items()]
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
        # tick where a model input changes (the first command the driver received: a session's
        # start, however long the controller took to start after the recorder; a driver that logs
        # its held target, and NaN for the time it has none, from its own start changes there)
        self.origin = 0.0
        if ident.windows_from == "inputs":
            firsts = []
            for n in ident.inputs:
                v = replay.values[n].reshape(replay.t.size, -1)
                same = (v == v[0]) | (np.isnan(v) & np.isnan(v[0]))
                changed = np.flatnonzero(~same.all(axis=1))
                if changed.size:
                    firsts.append(int(changed[0]))
            if not firsts:
                raise IdentError(f"{ident.path}:{ident.lines.get('windows_from') or 0}: windows_from: inputs: "
                                 f"{', '.join(ident.inputs.values())} never change in {ident.recording.name}: no "
                                 "command to start the windows from")
            self.origin = min(firsts) * g.dt
        windows = [(a + self.origin, b + self.origin) for a, b in ident.windows]
        length = replay.t.size * g.dt - self.origin  # s of recording on the model's grid, from the origin
        for i, (a, b) in enumerate(ident.windows):
            if b > length + WINDOW_SLACK_S:
                where = (f"--window {a:g},{b:g}" if ident.windows_given else
                         f"{ident.path}:{ident.lines.get(f'windows[{i}]') or 0}: windows[{i}] [{a:g}, {b:g}]")
                since = f" from its first command (an input's first change, at {self.origin:.2f} s)" if self.origin else ""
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
        self.held_inputs = {}  # each graph input as the model holds it each tick (one not recorded: its default)
        for name, io in g.input_specs.items():
            default = np.zeros(io.shape) if io.default is None else np.array(io.default, float)
            recorded = self.inputs.get(name, np.broadcast_to(default, (self.n, *io.shape)))
            self.held_inputs[name] = held_inputs(recorded, default)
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

    def simulate(self, values: dict[str, float], only: set[str] | None = None,
                 until: int | None = None) -> dict[str, np.ndarray]:
        """{compared output: its values at its sample ticks, (ticks, size)} of the model with these
        values, for the compared outputs in `only` (default all): a block at a time, only the blocks
        that these values change computed, the others' outputs kept from earlier runs
        (runners.identify.reuse); a model with a loop, or a block that may stop the run, whole.
        With `until`, the model runs that many ticks only, and gives the sample ticks before it."""
        from plateflow.compile import load_scheduled

        from .reuse import run_block

        self.evaluations += 1
        n = self.n if until is None else min(self.n, until)
        sched = load_scheduled(self.ident.model, self.overrides(values))
        used = [(c, every, ticks[ticks < n], rec) for c, every, ticks, rec in self.compared
                if only is None or c.output in only]
        if not self.cones.blockwise:
            return self._whole(sched, used, n)
        run, outputs, key = self.cones.plan(sched, [c.output for c, *_ in used], n)
        blocks = {b.name: b for b in sched.blocks}
        for name in run:
            outputs[name] = run_block(sched, blocks[name], n, outputs, self.held_inputs)
            self.cones.keep(name, key[name], outputs[name])
        got = {}
        for c, every, ticks, _ in used:
            w = sched.outputs[c.output]
            column = self.held_inputs[w.signal.name] if w.signal.block is None else column_of(outputs, w.signal)
            got[c.output] = np.array(values_at(column, ticks // every, w.index), float).reshape(ticks.size, -1)
        return got

    def _whole(self, sched, used, n: int) -> dict[str, np.ndarray]:
        """The compared outputs of a run of the whole model on the scheduler, n ticks."""
        from plateflow.graph import Graph
        from plateflow.runners.fixedrate.clock import SimClock
        from plateflow.runners.fixedrate.run import run
        from plateflow.runners.recordings.csvfile import Replay

        g = Graph(sched, compiled=True)
        stores, observers = {}, []
        for c, every, ticks, _ in used:
            read = g.reader(c.output)
            out = np.full((firings(n, every), int(np.prod(g.shape(c.output))) or 1), np.nan)

            def keep(k, out=out, read=read, every=every):
                out[k // every] = read()
            observers.append((every, keep))
            stores[c.output] = out
        run(g, n, SimClock(g.dt), Replay(np.arange(self.n) * g.dt, self.inputs, [], 0), observers, finish_limit=0.0)
        for name in self.cones.ran:
            self.cones.ran[name] += 1
        return {c.output: stores[c.output][ticks // every] for c, every, ticks, _ in used}

    def residuals(self, values: dict[str, float], only: set[str] | None = None, scale: dict | None = None,
                  until: int | None = None) -> np.ndarray:
        """The weighted errors of the compared signals (those in `only`, else all), each divided
        by scale[signal] if given; with `until`, only at their sample ticks before that tick."""
        sims = self.simulate(values, only, until)
        scale = scale or {}
        r = np.concatenate([((c.weight * (sims[c.output] - rec[:len(sims[c.output])])) / scale.get(c.output, 1.0)).ravel()
                            for c, _, _, rec in self.compared if c.output in sims])
        return np.nan_to_num(r, nan=1e6)  # a simulation that went off the plate or blew up: a large error

    def errors(self, values: dict[str, float]) -> dict[str, np.ndarray]:
        """Per compared signal, its weighted errors."""
        sims = self.simulate(values)
        return {c.output: np.nan_to_num((c.weight * (sims[c.output] - rec)).ravel(), nan=1e6)
                for c, _, _, rec in self.compared}
