"""Plant: a ball rolling without slipping on a plate carried by the arm.

Derived in the plate frame {P} (axes x_P, y_P in the surface, n = z_P, origin O the surface
centre), with the plate's angular velocity w and angular acceleration al written in {P}, and the
ball centre at r = (x, y, rho), one radius above the surface. O itself accelerates at a_O (the
arm turns the plate about its wrist axes, not about O), which in {P} acts on the ball as gravity
does: g_P = R_WP^T ((0, 0, -g) - a_O) is gravity less the frame's own acceleration. Rolling: the ball's material at the
contact moves with the plate, so v_rel = rho (Omega - w) x n, where Omega is the ball's angular
velocity. Newton for the centre, m a = F + m g_P with a = al x r + w x (w x r) + 2 w x v_rel +
a_rel; Euler for the ball, I dOmega/dt = -rho n x F with I = c m rho^2. Eliminating the contact
force F gives the in-plane acceleration

    (1 + c) a_rel = g_t - [al x r + w x (w x r) + 2 w x v_rel]_t
                    - c [ w_n (n x v_rel) - rho s w_t + rho al x n ] - (1 + c) b v_rel

with s = Omega.n - w_n the ball's spin about the normal relative to the plate, b a viscous
rolling resistance (1/s). The absolute spin sigma = Omega.n is a state: the contact torque has no
normal part, but n turns, so d(sigma)/dt = Omega.(w x n) = -(xdot w_x + ydot w_y) / rho.
With w = al = 0 and a_O = 0 this is (1 + c) a_rel = g_t: (5/7) g sin(tilt) for a solid ball;
with a level plate moved sideways at a, (1 + c) a_rel = -a.

With the inputs held over the block's period (zero-order hold) the right-hand side is affine in
s = (x, y, xdot, ydot, sigma) with constant coefficients; written out (k = 1 / (1 + c)):

    xdd = k (w_y^2 + w_z^2) x + k (al_z - w_x w_y) y - b xd + k (2 + c) w_z yd + k c rho w_x sigma
          + k g_x - rho (al_y + w_x w_z)
    ydd = -k (al_z + w_x w_y) x + k (w_z^2 + w_x^2) y - k (2 + c) w_z xd - b yd + k c rho w_y sigma
          + k g_y + rho (al_x - w_y w_z)
    sigma' = -(w_x xd + w_y yd) / rho

The period is split into n = round(period / step) classical RK4 steps.
"""

import math

import numpy as np

from plateflow.blocks.core import Block, Param, Port, State, register

INERTIA = {"solid": 2.0 / 5.0, "shell": 2.0 / 3.0}


def advance(x, y, xd, yd, sg, r00, r01, r02, r10, r11, r12, r20, r21, r22, w0, w1, w2, a0, a1, a2, b0, b1, b2,
            l0, l1, l2, m0, m1, m2, started, dt, n, grav, rho, c, b, half):
    """One period dt of the plant: the state (x, y, xdot, ydot, sigma) after it, and 1.0, or the
    state where the ball crossed the edge (|x| or |y| > half) and 0.0.

    The plate's motion at the period's start, world axes: R_WP row by row, omega, alpha, and
    alpha one period before (b; `started` 0 on the first period, which has none), which give
    the angular jerk j = (alpha - b) / dt; the acceleration of the plate centre a_O (l) and one
    period before (m), likewise. At the middle of the period (t = dt / 2)
        alpha(t) = alpha0 + j t,  omega(t) = omega0 + alpha0 t + j t^2 / 2,
        R(t) = Exp(omega0 t + alpha0 t^2 / 2 + j t^3 / 6) R0,  a_O(t) = l + (l - m) t / dt,
    the coefficients of the affine right-hand side (module docstring) are taken there, which
    makes the held-input error second order in the period instead of a half-period lag; then n
    classical RK4 steps. Float arithmetic only: plateflow.blocks.jit compiles this same function.
    """
    if started:
        j0, j1, j2 = (a0 - b0) / dt, (a1 - b1) / dt, (a2 - b2) / dt
        l0, l1, l2 = 1.5 * l0 - 0.5 * m0, 1.5 * l1 - 0.5 * m1, 1.5 * l2 - 0.5 * m2  # a_O at t = dt / 2
    else:
        j0 = j1 = j2 = 0.0
    t = 0.5 * dt
    h2, h3 = 0.5 * t * t, t * t * t / 6.0
    p0, p1, p2 = t * w0 + h2 * a0 + h3 * j0, t * w1 + h2 * a1 + h3 * j1, t * w2 + h2 * a2 + h3 * j2
    o0, o1, o2 = w0 + t * a0 + h2 * j0, w1 + t * a1 + h2 * j1, w2 + t * a2 + h2 * j2
    a0, a1, a2 = a0 + t * j0, a1 + t * j1, a2 + t * j2
    # R(t) = E R0, E = Exp(p) by Rodrigues, I + (sin a / a) [p]x + ((1 - cos a) / a^2) [p]x^2
    a2p = p0 * p0 + p1 * p1 + p2 * p2
    if a2p < 1e-4:  # |p| < 0.01 rad (a 2 ms period turns the plate by a few mrad): series, error < 1e-10
        sa, ca = 1.0 - a2p / 6.0 + a2p * a2p / 120.0, 0.5 - a2p / 24.0 + a2p * a2p / 720.0
    else:
        ang = math.sqrt(a2p)
        sa, ca = math.sin(ang) / ang, (1.0 - math.cos(ang)) / a2p
    e00, e11, e22 = 1.0 - ca * (p1 * p1 + p2 * p2), 1.0 - ca * (p0 * p0 + p2 * p2), 1.0 - ca * (p0 * p0 + p1 * p1)
    e01, e10 = ca * p0 * p1 - sa * p2, ca * p0 * p1 + sa * p2
    e02, e20 = ca * p0 * p2 + sa * p1, ca * p0 * p2 - sa * p1
    e12, e21 = ca * p1 * p2 - sa * p0, ca * p1 * p2 + sa * p0
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
        e00 * r00 + e01 * r10 + e02 * r20, e00 * r01 + e01 * r11 + e02 * r21, e00 * r02 + e01 * r12 + e02 * r22,
        e10 * r00 + e11 * r10 + e12 * r20, e10 * r01 + e11 * r11 + e12 * r21, e10 * r02 + e11 * r12 + e12 * r22,
        e20 * r00 + e21 * r10 + e22 * r20, e20 * r01 + e21 * r11 + e22 * r21, e20 * r02 + e21 * r12 + e22 * r22)
    l2 += grav
    gx, gy = -(l0 * r00 + l1 * r10 + l2 * r20), -(l0 * r01 + l1 * r11 + l2 * r21)  # g_P = R^T ((0, 0, -g) - a_O)
    wx, wy, wz = o0 * r00 + o1 * r10 + o2 * r20, o0 * r01 + o1 * r11 + o2 * r21, o0 * r02 + o1 * r12 + o2 * r22
    ax, ay, az = a0 * r00 + a1 * r10 + a2 * r20, a0 * r01 + a1 * r11 + a2 * r21, a0 * r02 + a1 * r12 + a2 * r22
    k = 1.0 / (1.0 + c)
    # the affine right-hand side of the module docstring: xdd = p . s + p0, ydd = q . s + q0
    kc = k * (2.0 + c) * wz
    p1, p2, p4 = k * (wy * wy + wz * wz), k * (az - wx * wy), k * c * rho * wx
    q1, q2, q4 = -k * (az + wx * wy), k * (wz * wz + wx * wx), k * c * rho * wy
    p0, q0 = k * gx - rho * (ay + wx * wz), k * gy + rho * (ax - wy * wz)
    r2, r3 = -wx / rho, -wy / rho
    h = dt / n
    h2, h6 = 0.5 * h, h / 6.0
    on = 1.0
    for _ in range(n):
        # classical RK4; the four stages of the affine rhs written out (no call per stage)
        a2 = p1 * x + p2 * y - b * xd + kc * yd + p4 * sg + p0
        a3 = q1 * x + q2 * y - kc * xd - b * yd + q4 * sg + q0
        a4 = r2 * xd + r3 * yd
        bx, by, bxd, byd, bsg = x + h2 * xd, y + h2 * yd, xd + h2 * a2, yd + h2 * a3, sg + h2 * a4
        b2 = p1 * bx + p2 * by - b * bxd + kc * byd + p4 * bsg + p0
        b3 = q1 * bx + q2 * by - kc * bxd - b * byd + q4 * bsg + q0
        b4 = r2 * bxd + r3 * byd
        cx, cy, cxd, cyd, csg = x + h2 * bxd, y + h2 * byd, xd + h2 * b2, yd + h2 * b3, sg + h2 * b4
        c2 = p1 * cx + p2 * cy - b * cxd + kc * cyd + p4 * csg + p0
        c3 = q1 * cx + q2 * cy - kc * cxd - b * cyd + q4 * csg + q0
        c4 = r2 * cxd + r3 * cyd
        dx, dy, dxd, dyd, dsg = x + h * cxd, y + h * cyd, xd + h * c2, yd + h * c3, sg + h * c4
        d2 = p1 * dx + p2 * dy - b * dxd + kc * dyd + p4 * dsg + p0
        d3 = q1 * dx + q2 * dy - kc * dxd - b * dyd + q4 * dsg + q0
        d4 = r2 * dxd + r3 * dyd
        nx = x + h6 * (xd + 2.0 * (bxd + cxd) + dxd)
        ny = y + h6 * (yd + 2.0 * (byd + cyd) + dyd)
        if not (abs(nx) <= half and abs(ny) <= half):  # off the edge (or NaN): freeze here
            on = 0.0
            break
        x, y = nx, ny
        xd += h6 * (a2 + 2.0 * (b2 + c2) + d2)
        yd += h6 * (a3 + 2.0 * (b3 + c3) + d3)
        sg += h6 * (a4 + 2.0 * (b4 + c4) + d4)
    return x, y, xd, yd, sg, on


def _ball_update(s, prev, R, w, a, l, on, started, dt, n, grav, rho, c, b, half):
    """BallOnPlate.update on arrays (what the compiled path calls): advance() on s, in place, while the ball is on; alpha
    and a_O kept in prev (6,); returns on."""
    if on:
        x, y, xd, yd, sg, on = advance(s[0], s[1], s[2], s[3], s[4], R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                       R[2, 0], R[2, 1], R[2, 2], w[0], w[1], w[2], a[0], a[1], a[2],
                                       prev[0], prev[1], prev[2], l[0], l[1], l[2], prev[3], prev[4], prev[5],
                                       started, dt, n, grav, rho, c, b, half)
        s[0], s[1], s[2], s[3], s[4] = x, y, xd, yd, sg
    prev[0], prev[1], prev[2], prev[3], prev[4], prev[5] = a[0], a[1], a[2], l[0], l[1], l[2]
    return on


def _ball_firings(s, prev, R, w, a, l, on, started, dt, n, grav, rho, c, b, half, X, on_out):
    """BallOnPlate over len(X) firings (what over_firings calls): firing k's outputs X[k] and
    on_out[k] from the state, then _ball_update on R[k], w[k], a[k], l[k]; s and prev in place,
    returns on."""
    for k in range(X.shape[0]):
        X[k, 0], X[k, 1], X[k, 2], X[k, 3] = s[0], s[1], s[2], s[3]
        on_out[k] = on
        was_on = on
        on = _ball_update(s, prev, R[k], w[k], a[k], l[k], on, started, dt, n, grav, rho, c, b, half)
        if was_on:
            started = 1.0
    return on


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
        Port("a_O", (3,), "m/s^2", "acceleration of the plate centre in {W}"),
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
             State("prev", (6,), "rad/s^2, m/s^2"), State("started", (), "1", abstract=True))
    feedthrough = {"X": (), "on_plate": ()}

    def setup(self):
        self._c = INERTIA.get(self.inertia, self.c)
        self._half = self.size / 2.0
        self._n = max(1, round(self.dt / self.step))

    def configure(self):
        self._p = (self.dt, self._n, self.g, self.radius, self._c, self.damping, self._half)
        if self.compiled:  # advance() compiled by numba (plateflow.blocks.jit), through the glue below
            from plateflow.blocks import jit

            sig = jit.f(jit.F1, jit.F1, jit.F2, jit.F1, jit.F1, jit.F1, jit.f, jit.f, jit.f, jit.i, jit.f, jit.f, jit.f,
                        jit.f, jit.f)
            self._update, self._f64c = jit.entry(_ball_update, sig, (advance,)), jit.f64c

    def reset(self):
        self.s = np.array(list(np.asarray(self.x0, float)) + [self.spin0])
        self.on = 1.0
        self.prev = np.zeros(6)  # the plate's angular acceleration and a_O one period ago (world axes)
        self.started = 0.0

    def output(self):
        return self.s[:4].copy(), self.on

    def over_firings(self, R_WP, omega, alpha, a_O):
        """Block.over_firings: n firings' outputs (X (n, 4), on_plate (n,)) in one compiled loop (compiled
        on the first call: a run tick by tick never pays for it)."""
        from plateflow.blocks import jit

        f, F1, F2 = jit.f, jit.F1, jit.F2
        firings = jit.entry(_ball_firings, f(F1, F1, jit.F3, F2, F2, F2, f, f, f, jit.i, f, f, f, f, f, F2, F1),
                            (_ball_update, advance))
        f64c = self._f64c
        X, on = np.empty((len(R_WP), 4)), np.empty(len(R_WP))
        was_on = self.on
        self.on = firings(self.s, self.prev, f64c(R_WP), f64c(omega), f64c(alpha), f64c(a_O), self.on, self.started,
                          *self._p, X, on)
        if len(R_WP) and was_on:
            self.started = 1.0
        return X, on

    def update(self, R_WP, omega, alpha, a_O):
        was_on = self.on
        if self.compiled:  # advance() compiled, on the arrays: s and prev in place
            f64c = self._f64c
            self.on = self._update(self.s, self.prev, f64c(R_WP), f64c(omega), f64c(alpha), f64c(a_O), self.on,
                                   self.started, *self._p)
        else:
            if self.on:
                prev = self.prev.tolist()
                *s, self.on = advance(*self.s.tolist(), *R_WP.ravel().tolist(), *omega.tolist(), *alpha.tolist(),
                                      *prev[:3], *a_O.tolist(), *prev[3:], self.started, *self._p)
                self.s = np.array(s)
            self.prev = np.concatenate([alpha, a_O])
        if was_on:
            self.started = 1.0
