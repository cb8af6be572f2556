"""docs/pipeline.md stage 3: tilt commands to a target rotation vector in {W} (change of basis)."""

import numpy as np

from plateflow.blocks.core import Block, Port, register


def _wiring_kernel(u_x, u_y, R_WP, theta_tar):
    """Wiring.output, compiled (numba): the same products and differences, row by row."""
    if R_WP.shape[0] != 3 or R_WP.shape[1] != 3:
        raise ValueError("R_WP must be 3x3")
    for i in range(3):
        theta_tar[i] = u_y * R_WP[i, 0] - u_x * R_WP[i, 1]


@register("wiring")
class Wiring(Block):
    """theta_tar = -u_x y_P^W + u_y x_P^W = R_WP (u_y, -u_x, 0)   (rad, small-angle axis-angle)

    x_P^W, y_P^W are the first two columns of R_WP. u_x > 0 is a rotation about -y_P (lowers the
    -x edge, rolls the ball toward -x); u_y > 0 is a rotation about +x_P (rolls it toward -y).
    """

    pure = True

    inputs = (
        Port("u_x", (), "rad", "tilt command of the x axis"),
        Port("u_y", (), "rad", "tilt command of the y axis"),
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
    )
    outputs = (Port("theta_tar", (3,), "rad", "target rotation vector in {W}"),)

    def configure(self):
        if self.compiled:
            from plateflow.blocks import jit

            self._kernel, self._f64c = jit.entry(_wiring_kernel, jit.void(jit.f, jit.f, jit.F2, jit.F1)), jit.f64c
            self.output = self._output_compiled

    def output(self, u_x, u_y, R_WP):
        (x0, y0, _), (x1, y1, _), (x2, y2, _) = R_WP.tolist()  # rows: the columns x_P^W, y_P^W by element
        theta_tar = np.empty(3)
        theta_tar[0], theta_tar[1], theta_tar[2] = u_y * x0 - u_x * y0, u_y * x1 - u_x * y1, u_y * x2 - u_x * y2
        return theta_tar

    def _output_compiled(self, u_x, u_y, R_WP):
        theta_tar = np.empty(3)
        self._kernel(u_x, u_y, self._f64c(R_WP), theta_tar)
        return theta_tar
