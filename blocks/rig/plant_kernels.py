"""The plant's inner loops, compiled: one period of the ball's RK4 and of the joint servo.

Written in the subset numba compiles (scalars and small arrays, no Python objects); `compiled()`
returns them compiled once per machine (numba's on-disk cache), on first use, so that checking
a graph never loads numba. The plain Python functions are what they compile: a test holds one
against the other. The equations are the ones the blocks' docstrings give.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np


def ball_period(s, R, w_W, al_W, al_prev_W, started, dt, n, g, rho, c, b, half):
    """One period dt of the ball: n classical RK4 steps of the affine right-hand side of
    ball_on_plate's docstring, its coefficients at the middle of the period (the plate turned on
    from R by its angular velocity, acceleration and jerk). Returns the new state (x, y, xdot,
    ydot, sigma) and 1.0, or the state where the ball left the plate and 0.0."""
    t = 0.5 * dt
    h2t, h3t = 0.5 * t * t, t * t * t / 6.0
    p = np.empty(3)
    o = np.empty(3)
    a = np.empty(3)
    for i in range(3):
        j = (al_W[i] - al_prev_W[i]) / dt if started else 0.0
        p[i] = t * w_W[i] + h2t * al_W[i] + h3t * j
        o[i] = w_W[i] + t * al_W[i] + h2t * j
        a[i] = al_W[i] + t * j
    # E = Exp(p) by Rodrigues, then Rm = E R: the plate's orientation at the middle of the period
    th2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
    if th2 < 1e-12:
        sa, ca = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        sa, ca = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    E = np.empty((3, 3))
    E[0, 0], E[1, 1], E[2, 2] = 1.0 - ca * (p[1] ** 2 + p[2] ** 2), 1.0 - ca * (p[0] ** 2 + p[2] ** 2), \
        1.0 - ca * (p[0] ** 2 + p[1] ** 2)
    E[0, 1], E[1, 0] = ca * p[0] * p[1] - sa * p[2], ca * p[0] * p[1] + sa * p[2]
    E[0, 2], E[2, 0] = ca * p[0] * p[2] + sa * p[1], ca * p[0] * p[2] - sa * p[1]
    E[1, 2], E[2, 1] = ca * p[1] * p[2] - sa * p[0], ca * p[1] * p[2] + sa * p[0]
    Rm = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Rm[i, j] = E[i, 0] * R[0, j] + E[i, 1] * R[1, j] + E[i, 2] * R[2, j]
    gx, gy = -g * Rm[2, 0], -g * Rm[2, 1]  # g_P = Rm^T (0, 0, -g)
    wx = o[0] * Rm[0, 0] + o[1] * Rm[1, 0] + o[2] * Rm[2, 0]
    wy = o[0] * Rm[0, 1] + o[1] * Rm[1, 1] + o[2] * Rm[2, 1]
    wz = o[0] * Rm[0, 2] + o[1] * Rm[1, 2] + o[2] * Rm[2, 2]
    ax = a[0] * Rm[0, 0] + a[1] * Rm[1, 0] + a[2] * Rm[2, 0]
    ay = a[0] * Rm[0, 1] + a[1] * Rm[1, 1] + a[2] * Rm[2, 1]
    az = a[0] * Rm[0, 2] + a[1] * Rm[1, 2] + a[2] * Rm[2, 2]
    k = 1.0 / (1.0 + c)
    kc = k * (2.0 + c) * wz
    p1, p2, p4 = k * (wy * wy + wz * wz), k * (az - wx * wy), k * c * rho * wx
    q1, q2, q4 = -k * (az + wx * wy), k * (wz * wz + wx * wx), k * c * rho * wy
    p0, q0 = k * gx - rho * (ay + wx * wz), k * gy + rho * (ax - wy * wz)
    r2, r3 = -wx / rho, -wy / rho
    h = dt / n
    h2, h6 = 0.5 * h, h / 6.0
    x, y, xd, yd, sg = s[0], s[1], s[2], s[3], s[4]
    on = 1.0
    for _ in range(n):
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
    out = np.empty(5)
    out[0], out[1], out[2], out[3], out[4] = x, y, xd, yd, sg
    return out, on


def servo_period(q, qd, start, goal, f, ramp, w2, w1, dt, a_max, v_max):
    """One period of arm_firmware's joint servo (its docstring): per joint, the acceleration
    w^2 (set-point - q) + 2 w (set-point speed - qdot), clipped to a_max, the speed to v_max,
    semi-implicit Euler. A joint at rest on its set-point stays. Returns q, qdot, qddot."""
    nq, nqd, nqdd = np.empty(6), np.empty(6), np.empty(6)
    for j in range(6):
        qj, vj, s0, s1 = q[j], qd[j], start[j], goal[j]
        if vj == 0.0 and s0 == s1 and s1 == qj:
            nq[j], nqd[j], nqdd[j] = qj, 0.0, 0.0
            continue
        acc = w2 * (s0 + f * (s1 - s0) - qj) + w1 * ((s1 - s0) * ramp - vj)
        acc = a_max if acc > a_max else (-a_max if acc < -a_max else acc)
        vn = vj + acc * dt
        vn = v_max if vn > v_max else (-v_max if vn < -v_max else vn)
        nqdd[j] = (vn - vj) / dt
        nqd[j] = vn
        nq[j] = qj + vn * dt
    return nq, nqd, nqdd


@cache
def compiled():
    """(ball_period, servo_period) compiled by numba (cached on disk after the first time) and
    called once here, so that a run's first tick does not pay for the compilation."""
    import numba

    ball, servo = numba.njit(cache=True)(ball_period), numba.njit(cache=True)(servo_period)
    z3, z6 = np.zeros(3), np.zeros(6)
    ball(np.zeros(5), np.eye(3), z3, z3, z3, 1.0, 0.002, 2, 9.81, 0.02, 0.4, 0.0, 0.15)
    servo(z6, z6, z6, z6, 0.5, 30.0, 3600.0, 120.0, 0.002, 40.0, math.pi)
    return ball, servo
