"""docs/pipeline.md stage 4: rotation residual fed to the IK."""

import numpy as np
import pinocchio as pin

from ..core import Block, Param, Port, register


@register("rotation_residual")
class RotationResidual(Block):
    """delta_theta = theta_tar - theta_cur,  theta_cur = Log(R_WP R_ref^T)   (rad, in {W})

    mode "exact" gives delta_theta = Log(Exp(theta_tar) R_ref R_WP^T) instead. R_ref is the
    level reference R_WP(q_home); the shipped URDF makes that the identity.
    """

    inputs = (
        Port("theta_tar", (3,), "rad", "target rotation vector in {W}"),
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
    )
    outputs = (Port("delta_theta", (3,), "rad", "rotation still to make, in {W}"),)
    params = (
        Param("R_ref", "matrix", np.eye(3), "level reference orientation R_WP(q_home)", lo=-1.0, hi=1.0),
        Param("mode", "str", "subtract", "residual form", choices=("subtract", "exact")),
    )

    def setup(self):
        R = np.asarray(self.R_ref, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError("R_ref must be a 3x3 rotation matrix")
        self._R_ref = np.ascontiguousarray(R)
        self._R_ref_T = np.ascontiguousarray(R.T)
        if self.mode == "exact":
            self.output = self._output_exact

    def output(self, theta_tar, R_WP):
        return theta_tar - pin.log3(R_WP @ self._R_ref_T)

    def _output_exact(self, theta_tar, R_WP):
        return pin.log3(pin.exp3(theta_tar) @ self._R_ref @ R_WP.T)
