"""Simulate only what a parameter change reaches: a model's blocks played back from earlier runs.

A block's outputs over a run on the same recorded inputs are a function of its own parameters
and those of every block upstream of it (its cone: the blocks its inputs come from, and theirs;
a block in a loop is in its own). A fit varies a few parameters at a time (a finite-difference
column moves one; a stepped latency moves the camera alone), so most cones are unchanged from
one evaluation to the next. Each evaluation here

- runs only the blocks a compared signal needs (the cones of their producers),
- of those, plays back each block whose cone's parameters equal a run kept in the cache (its
  outputs at each of its firings, recorded from the signal store after the tick), when a
  block that is run reads it or it is compared; the cached blocks upstream of those are left
  out altogether, and so are the recorded inputs no block that runs reads (the run then steps
  over the ticks in which nothing runs),
- and keeps the outputs of every block it ran, under its cone's parameters.

What a played block gives is what the block computed, bit for bit (a test holds the outputs
equal to a run of the whole model). Limits: the last CACHE_RUNS runs of each block are kept.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict

import numpy as np

from plateflow.codegen import _frozen

CACHE_RUNS = 8  # runs kept per block (a block's outputs over 20 s at 500 Hz: 10000 firings, 1.4 MB for 18 numbers)


class Recorded:
    """A block's outputs at each firing of a run: firings[n] is what its n-th firing returned
    (one value, or a tuple for several outputs). A vector output is kept as one array, a row a
    firing; a number as a list of floats."""

    def __init__(self, columns: list):
        self.columns = columns
        self.one = columns[0] if len(columns) == 1 else None

    def __getitem__(self, n: int):
        if self.one is not None:
            return self.one[n]
        return tuple([c[n] for c in self.columns])


def recorder(store: list, slots: list[int], shapes: list[tuple], firings: int):
    """(record(k), done()): record() keeps the signals in store[slots] after a firing (as the
    observer of the block's period), done() gives them as Recorded."""
    columns = [[0.0] * firings if shape == () else np.empty((firings, *shape)) for shape in shapes]
    pairs = list(zip(columns, slots))
    at = [0]

    def record(k):
        n = at[0]
        for c, j in pairs:
            c[n] = store[j]
        at[0] = n + 1
    return record, lambda: Recorded(columns)


class Cones:
    """The cones of a scheduled model and the runs kept of its blocks."""

    def __init__(self, sched, compared: dict[str, str | None]):
        """compared: {compared output: the block that produces it (None for a graph input)}."""
        self.feeds: dict[str, set[str]] = {}  # block -> the blocks its inputs come from
        self.reads: dict[str, set[str]] = {}  # block -> the graph inputs it reads
        for b in sched.blocks:
            wires = [sched.wires[(b.name, p.name)] for p in b.inputs]
            self.feeds[b.name] = {w.signal.block.name for w in wires if w.signal.block is not None}
            self.reads[b.name] = {w.signal.name for w in wires if w.signal.block is None}
        self.cone = {name: self._closure(name) for name in self.feeds}
        self.order = [b.name for b in sched.blocks]
        self.compared = compared
        self.cache: dict[str, OrderedDict] = {name: OrderedDict() for name in self.feeds}
        self.ran: dict[str, int] = {name: 0 for name in self.feeds}  # runs of each block computed, not played

    def _closure(self, name: str) -> frozenset:
        seen, todo = {name}, [name]
        while todo:
            for up in self.feeds[todo.pop()]:
                if up not in seen:
                    seen.add(up)
                    todo.append(up)
        return frozenset(seen)

    def plan(self, sched, signals) -> tuple[list[str], dict[str, Recorded], dict]:
        """For a model loaded with this evaluation's parameters and the compared signals it needs:
        (the blocks to run, {block: its recorded outputs} to play, {block: its cone's key})."""
        own = {b.name: tuple((p.name, _frozen(getattr(b, p.name))) for p in b.params) for b in sched.blocks}
        producers = {self.compared[s] for s in signals} - {None}
        needed = set().union(*(self.cone[p] for p in producers)) if producers else set()
        key = {name: _hashable(tuple(own[n] for n in sorted(self.cone[name]))) for name in needed}
        cached = {name for name in needed if key[name] is not None and key[name] in self.cache[name]}
        run = [name for name in self.order if name in needed and name not in cached]
        wanted = producers.union(*(self.feeds[name] for name in run))
        play = {name: self.cache[name][key[name]] for name in self.order if name in cached and name in wanted}
        for name in play:
            self.cache[name].move_to_end(key[name])
        return run, play, key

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

    def inputs_read(self, run: list[str]) -> set[str]:
        """The graph inputs the blocks that run read."""
        return set().union(*(self.reads[name] for name in run)) if run else set()


def _hashable(key: tuple) -> tuple | None:
    """key, or None when a parameter in it cannot be hashed (its block is then always run)."""
    try:
        hash(key)
    except TypeError:
        return None
    return key


def reduced(sched, run: list[str], play: dict):
    """The schedule with only the blocks that run or are played, in their order."""
    keep = set(run) | set(play)
    return dataclasses.replace(sched, blocks=[b for b in sched.blocks if b.name in keep])
