"""docs/pipeline.md stage 4: rotation residual fed to the IK."""

import numpy as np
import pinocchio as pin

from plateflow.blocks.core import Block, Param, Port, register


def _difference_kernel(a, b, d):
    """d = a - b (3 elements), compiled (numba): the subtract mode's theta_tar - theta_cur."""
    if a.shape[0] != 3 or b.shape[0] != 3:
        raise ValueError("theta_tar and Log(R) must have 3 elements")
    for i in range(3):
        d[i] = a[i] - b[i]


@register("rotation_residual")
class RotationResidual(Block):
    """delta_theta = theta_tar - theta_cur,  theta_cur = Log(R_WP R_ref^T)   (rad, in {W})

    mode "exact" gives delta_theta = Log(Exp(theta_tar) R_ref R_WP^T) instead. R_ref is the
    level reference R_WP(q_home), an input: the kinematics block's R_home, for the plate mount
    the graph declares (the shipped mount makes it the identity).
    """

    pure = True

    inputs = (
        Port("theta_tar", (3,), "rad", "target rotation vector in {W}"),
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
        Port("R_ref", (3, 3), "1", "level reference orientation R_WP(q_home)"),
    )
    outputs = (Port("delta_theta", (3,), "rad", "rotation still to make, in {W}"),)
    params = (Param("mode", "str", "subtract", "residual form", choices=("subtract", "exact")),)

    def setup(self):
        if self.mode == "exact":
            self.output = self._output_exact

    def configure(self):
        if self.compiled and self.mode == "subtract":  # the difference compiled: no numpy ufunc a tick
            from plateflow.blocks import jit

            self._difference, self._f64c = jit.entry(_difference_kernel, jit.void(*[jit.F1] * 3)), jit.f64c
            self.output = self._output_compiled

    def output(self, theta_tar, R_WP, R_ref):
        return theta_tar - pin.log3(R_WP.dot(R_ref.T))

    def _output_compiled(self, theta_tar, R_WP, R_ref):
        d = np.empty(3)
        self._difference(self._f64c(theta_tar), self._f64c(pin.log3(R_WP.dot(R_ref.T))), d)
        return d

    def _output_exact(self, theta_tar, R_WP, R_ref):
        return pin.log3(pin.exp3(theta_tar) @ R_ref @ R_WP.T)
