"""The plate's normal from the joints, written apart from the controller's kinematics.

The safety gate bounds the plate's tilt with arithmetic the controller does not share: the
controller's R_WP comes from pinocchio and the URDF; this is the standard DH table itself,
rotations only (positions do not tilt anything). With R_x and R_z the elementary rotations,
    R_W6(q) = prod_i R_z(q_i) R_x(alpha_i)        (i = 1..6, standard DH)
    n_P^W(q) = R_W6(q) R_rpy(plate_rpy) e_z       (the plate normal in {W})
and R_rpy = R_z(yaw) R_y(pitch) R_x(roll), the URDF convention of the plate mount. The tilt
between two poses is the angle between their normals, acos(n_a . n_b) (rad): a turn of the
plate about its own normal (wrist_3) is no tilt. tests/test_safety_gate.py holds n against
the kinematics block's R_WP[:, 2]. The gate's tilt bound is here too, beside what it calls (a
compiled gate compiles these same functions: plateflow.blocks.jit).
"""

import math

from plateflow.blocks.models.urdf_from_dh import ALPHA

WITHIN, LEVELLED, BRAKED, HELD = 0, 1, 2, 3  # tilt_bound's outcomes
_CA = tuple(math.cos(a) for a in ALPHA)
_SA = tuple(math.sin(a) for a in ALPHA)


def mount_normal(plate_rpy) -> tuple[float, float, float]:
    """R_rpy e_z: the plate normal in flange axes for a mount (roll, pitch, yaw) in rad."""
    r, p, _ = (float(v) for v in plate_rpy)
    # R_z(y) R_y(p) R_x(r) e_z = R_z(y) (sin p cos r, -sin r, cos p cos r); the yaw turns it about z
    x, y, z = math.sin(p) * math.cos(r), -math.sin(r), math.cos(p) * math.cos(r)
    yaw = float(plate_rpy[2])
    return math.cos(yaw) * x - math.sin(yaw) * y, math.sin(yaw) * x + math.cos(yaw) * y, z


def plate_normal(q, n6) -> tuple[float, float, float]:
    """n_P^W(q) for joints q (rad) and the mount's normal n6 in flange axes (mount_normal)."""
    x, y, z = n6
    for i in range(5, -1, -1):  # R_z(q_i) R_x(alpha_i) applied from the flange inwards
        c, s = _CA[i], _SA[i]
        y, z = c * y - s * z, s * y + c * z
        cq, sq = math.cos(q[i]), math.sin(q[i])
        x, y = cq * x - sq * y, sq * x + cq * y
    return x, y, z


def tilt(n, n_ref) -> float:
    """The angle between two unit normals (rad), in [0, pi]."""
    d = n[0] * n_ref[0] + n[1] * n_ref[1] + n[2] * n_ref[2]
    return math.acos(max(-1.0, min(1.0, d)))


def tilt_at(q, n6, n_ref) -> float:
    """tilt(plate_normal(q, n6), n_ref): the plate's tilt at joints q from the normal n_ref (rad)."""
    return tilt(plate_normal(q, n6), n_ref)


def tilt_bound(cmd, v, last, v_last, n6, n_home, max_tilt, acc, dt, tilted, out):
    """The tilt bound on a command cmd at speed v (rad, rad/s) after `last` at v_last: cmd's
    stopping point cmd + v |v| / (2 acc) tilts the plate (gate_kinematics, normal n6 in flange
    axes, n_home at home) within max_tilt, or no further than `last` does: WITHIN, or LEVELLED
    if an episode at the bound was on (`tilted`) and cmd is 0.01 rad inside it. Else the last
    command braked at acc, last + (v_last + clamp(-v_last / dt, +-acc) dt) dt, if that one is
    within the bound or no further than `last` (BRAKED; out = it), else HELD (the last command)."""
    stop = [0.0] * 6
    for j in range(6):
        stop[j] = cmd[j] + v[j] * abs(v[j]) / (2 * acc)
    t_stop = tilt_at(stop, n6, n_home)
    t_last = tilt_at(last, n6, n_home) if not t_stop <= max_tilt else 0.0  # wanted past max_tilt only
    if t_stop <= max_tilt or t_stop <= t_last:
        if tilted and tilt_at(cmd, n6, n_home) < max_tilt - 0.01:
            return LEVELLED
        return WITHIN
    for j in range(6):
        s = v_last[j]
        x = -s / dt
        x = -acc if -acc > x else x  # min(max(-s / dt, -acc), acc)
        x = acc if acc < x else x
        out[j] = last[j] + (s + x * dt) * dt
    t_braked = tilt_at(out, n6, n_home)
    return BRAKED if t_braked <= max_tilt or t_braked <= t_last else HELD
