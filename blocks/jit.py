"""numba for the blocks that have per-tick arithmetic worth compiling: a helper that compiles a
function it is given, and imports nothing of the blocks (they import it, in configure(), when a
graph is built with `compiled=True`: plateflow.load_graph, `plateflow run --jit`).

The functions compiled are the blocks' own (the ball's advance(), the firmware's servo(), the
estimator's tick (its tilt's accelerations and the filter), the wrist IK's least-squares solve,
the controller's small stages (tracking error, wiring, the residual's difference, clip, low-pass,
integrator: the same float operations in the same order as their numpy forms, so the same
results to the bit), the safety gate's balancing tick and the bounded step, supervision and tilt
bound it calls), not copies. numba is imported here only; each function is compiled for one signature and cached on
disk, so a process pays about 0.2 s to import numba and 0.3 s to load them (9-11 s to compile
them the first time after an install, 6 s of it the IK's).

A block calls a kernel's compiled entry point, not numba's dispatcher: the dispatcher works out
the argument types on every call (1.6 us for seven arguments on the development machine, ten
times the ball's own work), the entry point of the one signature does not. It takes what the
signature says: floats, and float64 arrays in C order, which the blocks pass from their own state
and inputs pass through f64c.
"""

from __future__ import annotations

from contextlib import contextmanager
from functools import cache

import numba
import numpy as np

f, i, boolean, void = numba.float64, numba.int64, numba.boolean, numba.void
I1 = i[::1]  # int64 vector, C order
F1, F2, F3 = f[::1], f[:, ::1], f[:, :, ::1]  # float64 arrays of 1, 2 and 3 dimensions, C order
_F64 = np.dtype(np.float64)


def f64c(x) -> np.ndarray:
    """x as a float64 array in C order, as an entry point takes it: x itself when it is one (the
    usual case), else a copy."""
    if type(x) is np.ndarray and x.dtype is _F64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)


def _over(fn, compiled: dict):
    """fn over its own globals with the compiled functions in place of theirs."""
    glob = {**fn.__globals__, **compiled}
    return type(fn)(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__), glob


class NotCompiled(Exception):
    """entry() under only_cached() met a kernel that numba's cache does not hold (the first run
    after an install, or after the kernel's file changed): it would compile for seconds."""


_only_cached = [False]


@contextmanager
def only_cached():
    """entry() inside this loads kernels from numba's cache and raises NotCompiled for one it
    would have to compile (a real-time run that must start now runs its blocks in Python instead)."""
    _only_cached[0] = True
    try:
        yield
    finally:
        _only_cached[0] = False


_announce: list = []  # the callback of announcing(), if any


@contextmanager
def announcing(callback):
    """Inside this, entry() calls callback(name) before it compiles a kernel that numba's cache
    does not hold: a command whose wait would otherwise be silent says why."""
    _announce.append(callback)
    try:
        yield
    finally:
        _announce.remove(callback)


def cached(dispatcher, signature) -> bool | None:
    """Whether numba's on-disk cache holds `dispatcher` (njit(cache=True), not yet compiled) for
    `signature`, current for its source file: the index entry dispatcher.compile(signature) would
    load. None where numba's cache is not laid out as 0.5x-0.6x lay it (then assume it does)."""
    try:
        cache_ = dispatcher._cache
        key = cache_._index_key(signature, dispatcher.targetctx.codegen())
        return key in cache_._cache_file._load_index()
    except Exception:  # numba's internals moved: say nothing rather than guess
        return None


@cache
def entry(fn, signature, calls: tuple = ()):
    """The compiled entry point of fn for `signature` (compiled, or loaded from the cache), once
    a process. `calls`: the functions fn calls, and those they call; each is compiled over its
    own globals with all of them compiled (numba types a call when it compiles the caller). An
    entry (name, g) compiles g in place of the function `name`: the loop form of a helper whose
    Python form calls numpy. numba's cache goes stale when fn's own file changes, not when a
    callee's does: keep a kernel and the functions it calls in one file."""
    if calls:
        named = [c if isinstance(c, tuple) else (c.__name__, c) for c in calls]
        compiled, globs = {}, []
        for name, g in named:
            g, glob = _over(g, {})
            compiled[name] = numba.njit(cache=True)(g)
            globs.append(glob)
        for glob in globs:
            glob.update(compiled)
        fn, _ = _over(fn, compiled)
    kernel = numba.njit(cache=True)(fn)
    if _only_cached[0] and cached(kernel, signature) is False:
        raise NotCompiled(f"{fn.__module__}.{fn.__qualname__}")
    if _announce and cached(kernel, signature) is False:
        _announce[-1](f"{fn.__module__}.{fn.__qualname__}")
    kernel.compile(signature)
    kernel.disable_compile()
    return kernel.overloads[kernel.signatures[0]].entry_point
