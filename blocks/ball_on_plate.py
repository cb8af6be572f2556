"""Plant: a ball rolling without slipping on a plate that rotates about its fixed surface centre.

Derived in the plate frame {P} (axes x_P, y_P in the surface, n = z_P), with the plate's angular
velocity w and angular acceleration al written in {P}, gravity g_P = R_WP^T (0, 0, -g), and the
ball centre at r = (x, y, rho), one radius above the surface. Rolling: the ball's material at the
contact moves with the plate, so v_rel = rho (Omega - w) x n, where Omega is the ball's angular
velocity. Newton for the centre, m a = F + m g_P with a = al x r + w x (w x r) + 2 w x v_rel +
a_rel; Euler for the ball, I dOmega/dt = -rho n x F with I = c m rho^2. Eliminating the contact
force F gives the in-plane acceleration

    (1 + c) a_rel = g_t - [al x r + w x (w x r) + 2 w x v_rel]_t
                    - c [ w_n (n x v_rel) - rho s w_t + rho al x n ] - (1 + c) b v_rel

with s = Omega.n - w_n the ball's spin about the normal relative to the plate, b a viscous
rolling resistance (1/s). The absolute spin sigma = Omega.n is a state: the contact torque has no
normal part, but n turns, so d(sigma)/dt = Omega.(w x n) = -(xdot w_x + ydot w_y) / rho.
With w = al = 0 this is (1 + c) a_rel = g_t: (5/7) g sin(tilt) for a solid ball.
Integrated with RK4 at the block's period, inputs held over the step (zero-order hold).
"""

import math

import numpy as np

from .core import Block, Param, Port, State, register

INERTIA = {"solid": 2.0 / 5.0, "shell": 2.0 / 3.0}


@register("ball_on_plate")
class BallOnPlate(Block):
    """Ball state X = (x, y, xdot, ydot) in {P} (m, m/s) from the plate's motion.

    Outputs depend on state only. When the ball centre crosses an edge of the plate the state
    freezes there and `on_plate` drops to 0 for good (the runner ends the run on it).
    """

    inputs = (
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
        Port("omega", (3,), "rad/s", "plate angular velocity in {W}"),
        Port("alpha", (3,), "rad/s^2", "plate angular acceleration in {W}"),
    )
    outputs = (
        Port("X", (4,), ("m", "m", "m/s", "m/s"), "true ball state in {P}"),
        Port("on_plate", (), "1", "1 while the ball is on the plate, then 0"),
    )
    params = (
        Param("inertia", "str", "solid", "ball inertia: solid (c = 2/5), shell (2/3) or custom", choices=("solid", "shell", "custom")),
        Param("c", "float", 0.4, "inertia factor I / (m rho^2) when inertia is custom", lo=0.0),
        Param("radius", "float", 0.02, "ball radius rho (m)", lo=0.0, open_lo=True),
        Param("damping", "float", 0.05, "viscous rolling resistance b (1/s)", lo=0.0),
        Param("size", "float", 0.30, "side of the square plate (m)", lo=0.0, open_lo=True),
        Param("g", "float", 9.81, "gravity (m/s^2)", lo=0.0),
        Param("x0", "vector", [0.0, 0.0, 0.0, 0.0], "initial (x, y, xdot, ydot) (m, m/s)", size=4),
        Param("spin0", "float", 0.0, "initial spin about the plate normal (rad/s)"),
    )
    state = (State("s", (5,), "m, m, m/s, m/s, rad/s"), State("on", (), "1"))
    feedthrough = {"X": (), "on_plate": ()}

    def setup(self):
        self._c = INERTIA.get(self.inertia, self.c)
        self._half = self.size / 2.0

    def reset(self):
        self.s = np.array(list(np.asarray(self.x0, float)) + [self.spin0])
        self.on = 1.0

    def output(self):
        return self.s[:4].copy(), self.on

    def derivative(self, s, gP, wP, aP):
        """ds/dt for s = (x, y, xdot, ydot, sigma), all vectors in {P} as 3-tuples."""
        x, y, xd, yd, sigma = s
        gx, gy, _ = gP
        wx, wy, wz = wP
        ax, ay, az = aP
        rho, c, b = self.radius, self._c, self.damping
        # w x r, r = (x, y, rho)
        cx, cy, cz = wy * rho - wz * y, wz * x - wx * rho, wx * y - wy * x
        # tangential parts of al x r + w x (w x r) + 2 w x v_rel
        Ax = (ay * rho - az * y) + (wy * cz - wz * cy) - 2.0 * wz * yd
        Ay = (az * x - ax * rho) + (wz * cx - wx * cz) + 2.0 * wz * xd
        spin = rho * (sigma - wz)  # rho s
        Cx = wz * -yd - spin * wx + rho * ay
        Cy = wz * xd - spin * wy - rho * ax
        k = 1.0 / (1.0 + c)
        xdd = k * (gx - Ax - c * Cx) - b * xd
        ydd = k * (gy - Ay - c * Cy) - b * yd
        return (xd, yd, xdd, ydd, -(xd * wx + yd * wy) / rho)

    def update(self, R_WP, omega, alpha):
        if not self.on:
            return
        gP = tuple((R_WP[2] * -self.g).tolist())  # R^T (0, 0, -g)
        wP = tuple((R_WP.T @ omega).tolist())
        aP = tuple((R_WP.T @ alpha).tolist())
        s = tuple(self.s.tolist())
        h = self.dt
        f = self.derivative
        k1 = f(s, gP, wP, aP)
        k2 = f(tuple(si + 0.5 * h * ki for si, ki in zip(s, k1)), gP, wP, aP)
        k3 = f(tuple(si + 0.5 * h * ki for si, ki in zip(s, k2)), gP, wP, aP)
        k4 = f(tuple(si + h * ki for si, ki in zip(s, k3)), gP, wP, aP)
        new = [si + h / 6.0 * (a + 2.0 * b2 + 2.0 * c3 + d) for si, a, b2, c3, d in zip(s, k1, k2, k3, k4)]
        if abs(new[0]) > self._half or abs(new[1]) > self._half or not all(map(math.isfinite, new)):
            self.on = 0.0
            return
        self.s = np.array(new)
