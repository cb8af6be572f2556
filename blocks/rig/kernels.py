"""numba compilations of the rig blocks' per-tick arithmetic: the ball's advance(), the arm
firmware's servo() and the estimator's estimate(), the functions themselves, not copies (the
ball's with a few lines of glue that take its state arrays apart); and the wrist IK's
least-squares solve, numpy.linalg.lstsq in numba (LAPACK's dgelsd, as the block's scipy call).

A graph built with `compiled=True` (plateflow.load_graph, `plateflow run --jit`) has those blocks
call these. numba is imported here only; each function is compiled for one signature and cached
on disk, so a process pays about 0.2 s to import numba and 0.3 s to load them (1-2 s to compile
them the first time after an install).

The blocks call a kernel's compiled entry point, not numba's dispatcher: the dispatcher works out
the argument types on every call (1.6 us for seven arguments on the development machine, ten
times the ball's own work), the entry point of the one signature does not. It takes what the
signature says: floats, and float64 arrays in C order, which the blocks pass from their own state
and inputs pass through f64c.
"""

import numba
import numpy as np

from .arm_firmware import servo
from .ball_estimator import estimate, propagate
from .ball_on_plate import advance

_f, _i = numba.float64, numba.int64
_I1 = _i[::1]
_F1, _F2, _F3 = _f[::1], _f[:, ::1], _f[:, :, ::1]
_F64 = np.dtype(np.float64)


def f64c(x) -> np.ndarray:
    """x as a float64 array in C order, as an entry point takes it: x itself when it is one (the
    usual case), else a copy."""
    if type(x) is np.ndarray and x.dtype is _F64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=np.float64)


def _entry(fn, sig, calls=()):
    """The compiled entry point of fn for signature sig (compiled, or loaded from the cache).
    `calls`: the functions fn calls; fn is compiled over its globals with those compiled too."""
    if calls:
        glob = {**fn.__globals__, **{g.__name__: numba.njit(cache=True)(g) for g in calls}}
        fn = type(fn)(fn.__code__, glob, fn.__name__, fn.__defaults__, fn.__closure__)
    kernel = numba.njit(sig, cache=True)(fn)
    return kernel.overloads[kernel.signatures[0]].entry_point


def _ball_update(s, alpha_prev, R, w, a, on, started, dt, n, grav, rho, c, b, half):
    """BallOnPlate.update on arrays: advance() on s, in place, while the ball is on; alpha kept
    in alpha_prev; returns on."""
    if on:
        x, y, xd, yd, sg, on = advance(s[0], s[1], s[2], s[3], s[4], R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                       R[2, 0], R[2, 1], R[2, 2], w[0], w[1], w[2], a[0], a[1], a[2],
                                       alpha_prev[0], alpha_prev[1], alpha_prev[2], started, dt, n, grav, rho, c, b, half)
        s[0], s[1], s[2], s[3], s[4] = x, y, xd, yd, sg
    alpha_prev[0], alpha_prev[1], alpha_prev[2] = a[0], a[1], a[2]
    return on


ball_update = _entry(_ball_update, _f(_F1, _F1, _F2, _F1, _F1, _f, _f, _f, _i, _f, _f, _f, _f, _f), calls=(advance,))
arm_servo = _entry(servo, numba.void(_F1, _F1, _F1, _F1, *[_f] * 7, _F1, _F1, _F1))
ball_estimate = _entry(estimate, _f(_F2, _F3, _F2, _F1, _f, _f, numba.boolean, _f, _f, _f, _f, _f, _f, _F1),
                       calls=(propagate,))


def _wrist_ik(J, d, rcond, free, dq):
    """WristIK.output: dq[free] = the minimum-norm least-squares solution of J[:, free] x = d
    (numpy.linalg.lstsq, LAPACK dgelsd, singular values below rcond sigma_max as zero); dq stays
    zero when an input or the solution is not finite."""
    n = free.shape[0]
    if not (np.isfinite(J).all() and np.isfinite(d).all()):
        return
    A = np.empty((3, n))
    for c in range(n):
        A[:, c] = J[:, free[c]]
    x = np.linalg.lstsq(A, d, rcond)[0]
    if np.isfinite(x @ x):
        for c in range(n):
            dq[free[c]] = x[c]


wrist_ik = _entry(_wrist_ik, numba.void(_F2, _F1, _f, _I1, _F1))
