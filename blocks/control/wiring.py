"""docs/pipeline.md stage 3: tilt commands to a target rotation vector in {W} (change of basis)."""

from plateflow.blocks.core import Block, Port, register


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

    def output(self, u_x, u_y, R_WP):
        return R_WP.dot((u_y, -u_x, 0.0))
