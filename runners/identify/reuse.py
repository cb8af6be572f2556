"""A model simulated a block at a time over the whole session, reusing what a parameter change does not reach.

A model fed from a recording is open loop: its inputs are known for the whole session before
it runs. When its blocks form no loop (over every wire, feedthrough or not) and none can stop a
run, a block's inputs over the session are its upstream blocks' outputs over the session, so
each block can run alone over all its firings, upstream first, exactly as the scheduler would
have run it (plateflow.codegen: at base tick k a block fires when its `every` divides k, its
output() on the values its feedthrough inputs hold then, then its update() on all its inputs; a
signal holds its producer's latest firing, the one at floor(k / every) of the producer's
period, and a graph input its latest finite value). The same calls in the same order on the
same values: the same outputs, bit for bit (a test holds them equal to a run of the whole
model), and none of the scheduler's own work a tick.

A block's outputs over a session are a function of its own parameters and those of every block
upstream of it (its cone). A fit varies a few parameters at a time (a finite-difference column
moves one; a stepped latency moves the camera alone), so most cones are unchanged from one
evaluation to the next. Each evaluation runs only the blocks the compared signals need whose
cone's parameters no kept run matches, and keeps what they give under their cone's parameters
and the ticks run (a run over the first ticks alone, a fit's horizon, is a run of its own).
Limits: the last CACHE_RUNS runs of each block are kept.
"""

from __future__ import annotations

import graphlib
from collections import OrderedDict
from itertools import repeat

import numpy as np

from plateflow.codegen import _frozen
from plateflow.problems import BlockFailed

CACHE_RUNS = 8  # runs kept per block (a block's outputs over 20 s at 500 Hz: 10000 firings, 1.4 MB for 18 numbers)


class Recorded:
    """A block's outputs at each firing of a run, a column per output port: a vector's as one
    array (a row a firing), a number's as a list of the values the block returned."""

    def __init__(self, columns: list):
        self.columns = columns


def firings(ticks: int, every: int) -> int:
    """How many times a block of period `every` fires in `ticks` base ticks from tick 0."""
    return (ticks - 1) // every + 1


def held_inputs(values: np.ndarray, default) -> np.ndarray | list:
    """A recorded graph input on the tick grid, (ticks, *shape), as the model holds it each tick:
    a row with a NaN or an inf is rejected and the last finite one held (before any, the input's
    default), as plateflow.graph's setters do. A number's as a list of floats."""
    rows = values.reshape(len(values), -1)
    finite = np.isfinite(rows.sum(axis=1)) if values.ndim <= 2 else np.isfinite(rows).all(axis=1)
    last = np.maximum.accumulate(np.where(finite, np.arange(len(values)), -1))
    held = np.concatenate([np.asarray(default, float).reshape(1, *values.shape[1:]), values])[last + 1]
    return held.tolist() if values.ndim == 1 else held


def values_at(column, idx: np.ndarray, index: int | None):
    """A column's values at the firings idx (each one's element `index` as a float, if given)."""
    if isinstance(column, np.ndarray):
        return column[idx] if index is None else column[idx, index].tolist()
    return [column[i] for i in idx.tolist()]


def column_of(outputs: dict[str, Recorded], signal):
    """The column of `outputs` ({block: its outputs}) that holds a block output signal."""
    block = signal.block
    return outputs[block.name].columns[[f"{block.name}.{p.name}" for p in block.outputs].index(signal.name)]


class Cones:
    """A model's blocks in an order that runs each after every block it reads, their cones, and
    the runs kept of them."""

    def __init__(self, sched, compared: dict[str, str | None]):
        """compared: {compared output: the block that produces it (None for a graph input)}."""
        self.feeds: dict[str, set[str]] = {}  # block -> the blocks its inputs come from
        for b in sched.blocks:
            wires = [sched.wires[(b.name, p.name)] for p in b.inputs]
            self.feeds[b.name] = {w.signal.block.name for w in wires if w.signal.block is not None}
        self.cone = {name: self._closure(name) for name in self.feeds}
        try:  # upstream first; a loop (over any wire) or a block that may stop the run: simulated whole
            self.order = list(graphlib.TopologicalSorter(self.feeds).static_order())
            self.blockwise = not any(b.can_stop for b in sched.blocks)
        except graphlib.CycleError:
            self.order, self.blockwise = [b.name for b in sched.blocks], False
        self.compared = compared
        self.cache: dict[str, OrderedDict] = {name: OrderedDict() for name in self.feeds}
        self.ran: dict[str, int] = {name: 0 for name in self.feeds}  # runs of each block computed, not reused

    def _closure(self, name: str) -> frozenset:
        seen, todo = {name}, [name]
        while todo:
            for up in self.feeds[todo.pop()]:
                if up not in seen:
                    seen.add(up)
                    todo.append(up)
        return frozenset(seen)

    def plan(self, sched, signals, ticks: int) -> tuple[list[str], dict[str, Recorded], dict]:
        """For a model loaded with this evaluation's parameters, the compared signals it needs and
        the ticks it runs: (the blocks to run, upstream first; {block: its kept outputs} for the
        others needed; {block: its key, the ticks and its cone's parameters})."""
        own = {b.name: tuple((p.name, _frozen(getattr(b, p.name))) for p in b.params) for b in sched.blocks}
        producers = {self.compared[s] for s in signals} - {None}
        needed = set().union(*(self.cone[p] for p in producers)) if producers else set()
        key = {name: _hashable((ticks, *(own[n] for n in sorted(self.cone[name])))) for name in needed}
        kept = {name: self.cache[name][key[name]] for name in needed
                if key[name] is not None and key[name] in self.cache[name]}
        for name in kept:
            self.cache[name].move_to_end(key[name])
        return [name for name in self.order if name in needed and name not in kept], kept, key

    def keep(self, name: str, key, recorded: Recorded) -> None:
        """A run of block `name` under its cone's key (the oldest of CACHE_RUNS dropped; none kept
        under no key: a parameter of a kind that cannot be compared)."""
        self.ran[name] += 1
        if key is None:
            return
        c = self.cache[name]
        c[key] = recorded
        while len(c) > CACHE_RUNS:
            c.popitem(last=False)


def run_block(sched, block, ticks: int, outputs: dict[str, Recorded], inputs: dict) -> Recorded:
    """Block `block` of the scheduled model alone over its firings in `ticks` base ticks: its
    inputs from `outputs` ({block upstream: its outputs}) and `inputs` ({graph input: as held each
    tick}), as the scheduler gives them (the module docstring)."""
    every = sched.every[block.name]
    n = firings(ticks, every)
    at = np.arange(n) * every

    def series(port: str):
        w = sched.wires[(block.name, port)]
        src = w.signal.block
        if src is None:
            return values_at(inputs[w.signal.name], at, w.index)
        return values_at(column_of(outputs, w.signal), at // sched.every[src.name], w.index)

    every_input = {p.name: series(p.name) for p in block.inputs}
    feed = [every_input[p] for p in block.feedthrough_inputs()]
    args = zip(*feed) if feed else repeat((), n)
    block.compiled = True
    block.configure()
    block.reset()
    block.activate()
    out, upd = block.output, block.update
    shapes = [sched.signals[f"{block.name}.{p.name}"].shape for p in block.outputs]
    got = []
    try:
        if block.over_firings is not None:  # the block's own loop over its firings
            outs = block.over_firings(*[np.asarray(v, float) for v in every_input.values()])
            outs = (outs,) if len(shapes) == 1 else outs
            return Recorded([o.tolist() if shape == () else o for o, shape in zip(outs, shapes)])
        keep = got.append
        if upd is None:
            for a in args:
                keep(out(*a))
        else:
            for a, u in zip(args, zip(*every_input.values()) if every_input else repeat((), n)):
                keep(out(*a))
                upd(*u)
    except Exception as e:  # the block's own code: one line naming it, as a run's failure is
        k = len(got) * every
        when = "over its firings" if block.over_firings is not None else f"at tick {k} (t = {k / sched.flat.rate:.6g} s)"
        raise BlockFailed(f"block {block.name} ({block.type_name}) raised {type(e).__name__}: {e} {when}") from e
    finally:
        block.deactivate()
    columns = [got] if len(shapes) == 1 else [list(c) for c in zip(*got)] if got else [[] for _ in shapes]
    return Recorded([c if shape == () else np.array(c, float).reshape(n, *shape) for c, shape in zip(columns, shapes)])


def _hashable(key: tuple) -> tuple | None:
    """key, or None when a parameter in it cannot be hashed (its block is then always run)."""
    try:
        hash(key)
    except TypeError:
        return None
    return key
