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

With the inputs held over the block's period (zero-order hold) the right-hand side is affine in
s = (x, y, xdot, ydot, sigma) with constant coefficients; written out (k = 1 / (1 + c)):

    xdd = k (w_y^2 + w_z^2) x + k (al_z - w_x w_y) y - b xd + k (2 + c) w_z yd + k c rho w_x sigma
          + k g_x - rho (al_y + w_x w_z)
    ydd = -k (al_z + w_x w_y) x + k (w_z^2 + w_x^2) y - k (2 + c) w_z xd - b yd + k c rho w_y sigma
          + k g_y + rho (al_x - w_y w_z)
    sigma' = -(w_x xd + w_y yd) / rho

The period is split into n = round(period / step) classical RK4 steps.
"""

import numpy as np

from ..core import Block, Param, Port, State, register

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
        Param("damping", "float", 0.0, "viscous rolling resistance b (1/s): 0, a ball rolling freely; see the README", lo=0.0),
        Param("size", "float", 0.30, "side of the square plate (m)", lo=0.0, open_lo=True),
        Param("g", "float", 9.81, "gravity (m/s^2)", lo=0.0),
        Param("x0", "vector", [0.0, 0.0, 0.0, 0.0], "initial (x, y, xdot, ydot) (m, m/s)", size=4),
        Param("spin0", "float", 0.0, "initial spin about the plate normal (rad/s)"),
        Param("step", "float", 0.001, "integration step (s); the period is split into whole steps", lo=1e-6),
    )
    state = (State("s", (5,), "m, m, m/s, m/s, rad/s"), State("on", (), "1", abstract=True),
             State("alpha_prev", (3,), "rad/s^2"), State("started", (), "1", abstract=True))
    feedthrough = {"X": (), "on_plate": ()}

    def setup(self):
        self._c = INERTIA.get(self.inertia, self.c)
        self._half = self.size / 2.0
        self._n = max(1, round(self.dt / self.step))

    def reset(self):
        self.s = np.array(list(np.asarray(self.x0, float)) + [self.spin0])
        self.on = 1.0
        self.alpha_prev = np.zeros(3)  # the plate's angular acceleration one period ago (world axes)
        self.started = 0.0

    def output(self):
        return self.s[:4].copy(), self.on

    def configure(self):
        from .plant_kernels import compiled

        self._period = compiled()[0]

    def update(self, R_WP, omega, alpha):
        # The plate's motion within the period is followed from its angular velocity,
        # acceleration and jerk (alpha - alpha_prev) / period: the coefficients at the period's
        # middle, R(t) = Exp(omega0 t + alpha0 t^2 / 2 + j t^3 / 6) R0 (world axes, t = period / 2),
        # which makes the held-input error second order in the period instead of a half-period
        # lag. The loop is plant_kernels.ball_period, compiled.
        if self.on:
            self.s, self.on = self._period(self.s, R_WP, omega, alpha, self.alpha_prev, self.started, self.dt,
                                           self._n, self.g, self.radius, self._c, self.damping, self._half)
        self.alpha_prev, self.started = alpha.copy(), 1.0
