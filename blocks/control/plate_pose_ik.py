"""docs/pipeline.md stage 5, the rig's form: plate-pose inverse kinematics on all six joints.

The wrist alone turns the plate about its own axes, which lie a lever below the plate's centre,
so the centre moves and the ball feels its acceleration. This IK turns the plate about its
centre instead: each tick it solves for the joint step that makes the rotation residual and
brings the centre back to its home position, both from the measured pose.
"""

import math
from math import isfinite

import numpy as np

from plateflow.blocks.core import Block, Param, Port, register
from plateflow.blocks.models.urdf_from_dh import POSITION_LIMITS

UR_Q_MAX = tuple(hi for _, hi in POSITION_LIMITS)  # rad, the vendor's limits (elbow +-pi), as the URDF has them


def damping_sq(s_min, sigma_min, damping):
    """lambda^2 = (1 - (s_min / sigma_min)^2) damping^2 below sigma_min, else 0 (the variable
    damping of Chiaverini's damped least squares): exact away from singularities."""
    if s_min >= sigma_min:
        return 0.0
    r = s_min / sigma_min
    return (1.0 - r * r) * damping * damping


def limit_steps(q, dq, hi, margin):
    """dq_j cut so that q_j + dq_j stays inside +-(hi_j - margin), where it is inside already;
    a joint already outside is not moved further out (it may move back in)."""
    for j in range(6):
        top, bottom = hi[j] - margin - q[j], -(hi[j] - margin) - q[j]
        top = top if top > 0.0 else 0.0
        bottom = bottom if bottom < 0.0 else 0.0
        d = dq[j]
        d = top if d > top else d
        d = bottom if d < bottom else d
        dq[j] = d


def solve_svd(U, s, Vt, e, q, hi, margin, sigma_min, damping, dq):
    """dq = sum_i s_i / (s_i^2 + lambda^2) (u_i . e) v_i from J = U diag(s) V^T, then the joint
    limits (limit_steps); dq is left as it was when the solution is not finite. The Python and
    the compiled path both end here, on the same LAPACK's SVD: the same step to the bit."""
    lam2 = damping_sq(s[5], sigma_min, damping)
    c = [0.0] * 6
    for i in range(6):
        acc = 0.0
        for k in range(6):
            acc += U[k, i] * e[k]
        c[i] = acc * s[i] / (s[i] * s[i] + lam2) if s[i] > 0.0 else 0.0
    x = [0.0] * 6
    total = 0.0
    for j in range(6):
        acc = 0.0
        for i in range(6):
            acc += Vt[i, j] * c[i]
        x[j] = acc
        total += acc
    if not math.isfinite(total):
        return
    limit_steps(q, x, hi, margin)
    for j in range(6):
        dq[j] = x[j]


def _pose_kernel(J, e, q, hi, margin, sigma_min, damping, dq):
    """PlatePoseIK.output, compiled (numba): numba's SVD (LAPACK dgesdd from scipy, as the Python
    path calls it) and solve_svd; dq stays zero when an input is not finite."""
    if not (np.isfinite(J).all() and np.isfinite(e).all() and np.isfinite(q).all()):
        return
    U, s, Vt = np.linalg.svd(J)
    solve_svd(U, s, Vt, e, q, hi, margin, sigma_min, damping, dq)


@register("plate_pose_ik")
class PlatePoseIK(Block):
    """dq = J^T (J J^T + lambda^2 I)^-1 e,  e = (p_ref - p, delta_theta),  J = [J_p; J_r]   (rad)

    J is the plate frame's 6 x 6 geometric Jacobian in world-aligned axes (pinocchio's
    LOCAL_WORLD_ALIGNED, linear rows first: (v_O, omega) = J qdot, v_O the velocity of the plate
    centre O); p and p_ref the centre's measured and home positions in {W} (m); delta_theta the
    rotation residual (rad). Solved by SVD, J = U diag(s) V^T:

        dq = sum_i s_i / (s_i^2 + lambda^2) (u_i . e) v_i

    with lambda^2 = 0 while the smallest singular value s_6 >= sigma_min (the exact inverse: the
    plate turns by delta_theta about its centre, and the centre returns to p_ref), and
    lambda^2 = (1 - (s_6 / sigma_min)^2) damping^2 below it (the wrist singularity at wrist_2 = 0,
    the elbow straight): a bounded step that gives up exactness along the lost direction only.
    The residual is taken from the measured pose every tick, so a drift of the centre is
    corrected, not integrated. Joint limits: a step that would take a joint within `margin` of
    +-q_max is cut to stop there (that joint only; the pose is then no longer exact), and a joint
    already past it is not moved further out. A non-finite input or solution gives a zero step.
    """

    pure = True

    inputs = (
        Port("delta_theta", (3,), "rad", "rotation residual in {W}"),
        Port("J", (6, 6), "1", "plate frame Jacobian [J_p; J_r], world-aligned (m/rad; rad/rad)"),
        Port("p", (3,), "m", "plate centre position in {W}"),
        Port("p_ref", (3,), "m", "plate centre home position in {W}"),
        Port("q", (6,), "rad", "measured joints, UR order"),
    )
    outputs = (Port("dq", (6,), "rad", "joint step"),)
    params = (
        Param("sigma_min", "float", 0.05, "smallest singular value solved exactly; damped below it", lo=0.0,
              open_lo=True),
        Param("damping", "float", 0.05, "damping lambda at a singularity (s_6 = 0)", lo=0.0),
        Param("q_max", "vector", list(UR_Q_MAX), "joint limits, symmetric (rad)", size=6, lo=0.0, open_lo=True),
        Param("margin", "float", 0.05, "no step takes a joint closer than this to its limit (rad)", lo=0.0),
    )

    def setup(self):
        self._hi = np.asarray(self.q_max, float)
        if np.any(self._hi <= self.margin):
            raise ValueError(f"margin {self.margin:g} rad leaves no room inside q_max")
        self._hi_list = self._hi.tolist()

    def configure(self):
        from scipy.linalg import lapack  # 0.15 s of import that `plateflow check` does not need

        self._dgesdd = lapack.dgesdd
        self._lwork = int(lapack.dgesdd_lwork(6, 6, compute_uv=1, full_matrices=1)[0])
        if self.compiled:  # numba: the same LAPACK routine and the same loops, compiled
            from plateflow.blocks import jit

            self._kernel = jit.entry(_pose_kernel, jit.void(jit.F2, jit.F1, jit.F1, jit.F1, jit.f, jit.f, jit.f, jit.F1),
                                     (damping_sq, limit_steps, solve_svd))
            self._f64c = jit.f64c
            self.output = self._output_compiled

    def _output_compiled(self, delta_theta, J, p, p_ref, q):
        f64c = self._f64c
        e = np.empty(6)
        e[:3] = p_ref - p
        e[3:] = delta_theta
        dq = np.zeros(6)
        try:
            self._kernel(f64c(J), e, f64c(q), self._hi, self.margin, self.sigma_min, self.damping, dq)
        except np.linalg.LinAlgError:  # the SVD did not converge: a zero step, as below
            pass
        return dq

    def output(self, delta_theta, J, p, p_ref, q):
        e = np.concatenate((p_ref - p, delta_theta))
        dq = np.zeros(6)
        if not isfinite(sum(J.ravel().tolist()) + sum(e.tolist()) + sum(q.tolist())):  # a NaN or an inf
            return dq
        U, s, Vt, info = self._dgesdd(J, compute_uv=1, full_matrices=1, lwork=self._lwork)
        if info == 0:  # else LAPACK did not converge: a zero step
            solve_svd(U, s, Vt, e.tolist(), q.tolist(), self._hi_list, self.margin, self.sigma_min, self.damping, dq)
        return dq
