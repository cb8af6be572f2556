"""docs/pipeline.md stage 5: wrist inverse kinematics, minimum-norm least squares by SVD."""

from math import isfinite

import numpy as np

from plateflow.blocks.core import Block, Param, Port, register


def _lstsq_kernel(J, d, rcond, free, dq):
    """WristIK.output, compiled (numba): dq[free] = the minimum-norm least-squares solution of J[:, free] x = d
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


@register("wrist_ik")
class WristIK(Block):
    """dq_w = J_w^+ delta_theta,  dq_locked = 0   (rad)

    J_w is the rotational Jacobian J_r (3x6, angular rows, world-aligned axes) without the
    columns of the locked joints. The pseudo-inverse solve is LAPACK dgelsd (SVD, the routine
    numpy.linalg.lstsq calls), with its work arrays sized once: singular values below
    rcond * sigma_max count as zero, so a singular wrist gives a finite minimum-norm step.
    A solve that fails or is not finite (a NaN input) gives a zero step; the checks are sums
    (in Python floats: no numpy call, no warning), so entries that sum past 1e308 count as not finite too.
    """

    pure = True

    inputs = (
        Port("delta_theta", (3,), "rad", "rotation residual in {W}"),
        Port("J_r", (3, 6), "1", "rotational Jacobian, world-aligned"),
    )
    outputs = (Port("dq", (6,), "rad", "joint step"),)
    params = (
        Param("locked", "ints", [0, 1, 2], "indices of the joints held still (0 = shoulder_pan)", lo=0, hi=5),
        Param("rcond", "float", 1e-6, "relative singular-value cut-off", lo=0.0, hi=1.0),
    )

    def setup(self):
        free = [j for j in range(6) if j not in self.locked]
        if not free:
            raise ValueError("locked holds every joint: nothing left to solve for")
        n = len(free)
        contiguous = free == list(range(free[0], free[0] + n))
        self._free = slice(free[0], free[0] + n) if contiguous else np.array(free)
        self._n = n
        self._rhs = np.zeros(max(3, n))
        self._free_idx = np.array(free, dtype=np.int64)

    def configure(self):
        from scipy.linalg import (
            lapack,  # 0.15 s of import that `plateflow check` does not need
        )

        work, iwork, _ = lapack.dgelsd_lwork(3, self._n, 1)
        self._lwork = int(work)
        self._iwork = int(iwork)
        self._dgelsd = lapack.dgelsd
        if self.compiled:  # numba's numpy.linalg.lstsq: the same LAPACK dgelsd without f2py's call overhead
            from plateflow.blocks import jit

            self._kernel = jit.entry(_lstsq_kernel, jit.void(jit.F2, jit.F1, jit.f, jit.I1, jit.F1))
            self._f64c = jit.f64c
            self.output = self._output_compiled

    def _output_compiled(self, delta_theta, J_r):
        dq = np.zeros(6)
        f64c = self._f64c
        try:
            self._kernel(f64c(J_r), f64c(delta_theta), self.rcond, self._free_idx, dq)
        except np.linalg.LinAlgError:  # the SVD did not converge: dq stays a zero step, as below
            pass
        return dq

    def output(self, delta_theta, J_r):
        if not isfinite(sum(J_r.ravel().tolist()) + sum(delta_theta.tolist())):  # a NaN or an inf (or a sum past 1e308)
            return np.zeros(6)  # a zero step; a non-finite matrix would also make LAPACK print to the terminal
        rhs = self._rhs
        rhs[:3] = delta_theta
        x, _, _, info = self._dgelsd(J_r[:, self._free], rhs, self._lwork, self._iwork, self.rcond)
        dq = np.zeros(6)
        x = x[: self._n]
        if info == 0 and isfinite(sum(x.tolist())):
            dq[self._free] = x
        return dq
