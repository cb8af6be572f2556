"""The safety gate's per-tick arithmetic on six joints, apart from the controller's: the bounded
step toward a goal, the plate's tilt from the gate's own kinematics and the tilt bound, the
histories of the commands sent and the joints measured, the tracking supervision over them, and
a balancing tick (balance_tick) that runs them all.

Plain functions over indexable sequences, written so that numba compiles them: the gate calls
them on lists of floats, and a graph built compiled (`plateflow run --jit on`, the default for
`--realtime`) calls these same functions compiled for float64 arrays (plateflow.blocks.jit),
IEEE arithmetic in the same order, so the two give the same commands bit for bit
(tests/test_kernels.py). Nothing here is shared with the controller's blocks. They are in one
file because a compiled function is cached against its own file only (plateflow.blocks.jit).

min and max are written as comparisons throughout: on six numbers the builtins' calls were most
of the work, and `x if x < y else y` is what min(x, y) returns for every pair of floats the
gate meets (its goals and histories are finite; the callers make sure).

The tilt: the controller's R_WP comes from pinocchio and the URDF; the gate's is the standard DH
table itself, rotations only (positions do not tilt anything). With R_x and R_z the elementary
rotations,
    R_W6(q) = prod_i R_z(q_i) R_x(alpha_i)        (i = 1..6, standard DH)
    n_P^W(q) = R_W6(q) R_rpy(plate_rpy) e_z       (the plate normal in {W})
and R_rpy = R_z(yaw) R_y(pitch) R_x(roll), the URDF convention of the plate mount. The tilt
between two poses is the angle between their normals, acos(n_a . n_b) (rad): a turn of the
plate about its own normal (wrist_3) is no tilt. tests/test_safety_gate.py holds n against the
kinematics block's R_WP[:, 2].

The plate's centre, from the same table with its lengths: a point x in flange axes is, in {W},
    p = T_1 (T_2 ( ... T_6 x)),   T_i x = R_z(q_i) (R_x(alpha_i) x + (a_i, 0, d_i))
and the centre is p(plate_offset). Its shift is |p(q) - p(q_home)| (m). The gate's `normals`
rows: the mount's normal in flange axes, the normal at home, the plate offset, the centre at home.
"""

import math

import numpy as np

from plateflow.blocks.models.urdf_from_dh import ALPHA, A, D

ENVELOPE, STEP, ACCEL = 1, 2, 4  # bounded_step's flags: the bounds that cut this command
DEVIATION, PATH, STALL, TILT_HELD, CENTRE = 1, 2, 3, 4, 5  # tracking_fault's findings (0: none), and supervise's
WITHIN, LEVELLED, BRAKED, HELD = 0, 1, 2, 3  # tilt_bound's outcomes
CUTS = ("step", "accel", "tilt", "envelope")  # count_cuts' counts, in this order: the commands each bound cut
_CA = tuple(math.cos(a) for a in ALPHA)
_SA = tuple(math.sin(a) for a in ALPHA)


def toward_bound(distance, dt, cap, rate):
    """min(distance / dt, cap, v_brake): the largest step rate toward a goal `distance` away (a
    speed under an acceleration bound `rate`, or an acceleration under a jerk bound), where
    v_brake is the largest v that still stops exactly on `distance` when it falls by at most
    rate dt a step: n + 1 steps v, v - r dt, ..., v - n r dt cover (n + 1) v dt - r dt^2 n (n + 1) / 2
    = distance, so v_brake = distance / ((n + 1) dt) + n r dt / 2 with
    n = floor((sqrt(1 + 8 distance / (r dt^2)) - 1) / 2)."""
    m = distance / dt
    if cap < m:
        m = cap
    n = (math.sqrt(1.0 + 8.0 * distance / (rate * dt * dt)) - 1.0) / 2.0
    n -= n % 1.0  # floor(n) for n >= 0, exactly, as a float (numba's math.floor gives an int64)
    brake = distance / ((n + 1.0) * dt) + n * rate * dt / 2.0
    return brake if brake < m else m


def bounded_step(goal, last, v0, a0, lim, lo, hi, balancing, dt, bound, acc, jerk, cmd, v_out):
    """The next command toward a finite `goal` (rad) from the last one sent, `dt` s ago, at speed
    v0 and acceleration a0: the goal clamped to the joint limits +-lim (and while balancing to
    the envelope [lo, hi]); then per joint the speed toward it from which braking at `acc`, a
    step of dt at a time, still stops on it, capped at bound / dt (bound = min(max_step, speed
    dt)); the acceleration toward that speed from which `jerk` still brings it to zero there,
    within a0 +- jerk dt; v = v0 + a dt within +-bound / dt (the step bound wins where the
    command turns back hard); c = last + v dt inside the limits (and the envelope). Writes cmd
    and v_out (rad, rad/s); returns the flags of the bounds that cut it (ENVELOPE, STEP, ACCEL)."""
    flags = 0
    v_max, jerk_dt = bound / dt, jerk * dt
    for j in range(6):
        g, m = goal[j], lim[j]
        g = (m if m < g else g) if not -m > g else (m if m < -m else -m)  # min(max(g, -m), m)
        if balancing:
            a, b = lo[j], hi[j]
            inside = (b if b < g else g) if not a > g else (b if b < a else a)
            if inside != g:
                flags |= ENVELOPE
            g = inside
        x = g - last[j]
        if abs(x) > bound:
            flags |= STEP
        m = toward_bound(abs(x), dt, v_max, acc)
        v_goal = m if x > 0.0 else (-m if x < 0.0 else 0.0)
        w = v_goal - v0[j]
        m = toward_bound(abs(w), dt, acc, jerk)
        a_goal = m if w > 0.0 else (-m if w < 0.0 else 0.0)
        a = a0[j] - jerk_dt  # a_goal within a0 -+ jerk dt
        if not a > a_goal:
            a = a_goal
        if a0[j] + jerk_dt < a:
            a = a0[j] + jerk_dt
        if a != (x / dt - v0[j]) / dt:
            flags |= ACCEL
        v = v0[j] + a * dt
        if -v_max > v:
            v = -v_max
        if v_max < v:
            v = v_max
        c = last[j] + v * dt
        if -lim[j] > c:
            c = -lim[j]
        if lim[j] < c:
            c = lim[j]
        if balancing:
            if lo[j] > c:
                c = lo[j]
            if hi[j] < c:
                c = hi[j]
        cmd[j] = c
        v_out[j] = v
    return flags


def spans(x, a, end, lo, hi):
    """lo[j], hi[j] = the least and the greatest of x[j, a:end] (a < end): numpy's reductions
    here; the compiled gate uses spans_loop in their place (min and max are exact, so the two
    agree on the finite entries the histories hold)."""
    window = x[:, a:end]
    lo[:] = window.min(axis=1).tolist()
    hi[:] = window.max(axis=1).tolist()


def spans_loop(x, a, end, lo, hi):
    """spans() as loops, for numba."""
    for j in range(x.shape[0]):
        least = greatest = x[j, a]
        for i in range(a + 1, end):
            v = x[j, i]
            if v < least:
                least = v
            if v > greatest:
                greatest = v
        lo[j] = least
        hi[j] = greatest


def tracking_fault(q, last, commands, path_from, stall_from, end, measured, moved_from, moved_end,
                   max_deviation, path_tolerance, stall_motion, lo, hi, m_lo, m_hi, found):
    """The tracking supervision on fresh joints q against the commands sent (joint-major
    histories `commands` and `measured`, columns in time order), first finding first:
      DEVIATION  |q_j - last_j| > max_deviation (the largest; found = j, q_j - last_j);
      PATH       q_j outside [min, max] of commands[j, path_from:end] by more than path_tolerance
                 (path_from < 0: no window; found = j, the distance outside);
      STALL      over commands[:, stall_from:end] (stall_from < 0: not a whole window) a joint's
                 commands span w > stall_motion while measured[j, moved_from:moved_end] spans
                 less than w / 5 (moved_from < 0: fewer than two, no motion; found = j, w, moved).
    lo, hi, m_lo and m_hi are six floats of work space each; returns the finding (0: none)."""
    best, j_best = -1.0, 0
    for j in range(6):
        d = abs(q[j] - last[j])
        if d > best:
            best, j_best = d, j
    if best > max_deviation:
        found[0], found[1] = j_best, q[j_best] - last[j_best]
        return DEVIATION
    if path_from >= 0:
        spans(commands, path_from, end, lo, hi)
        best, j_best = -math.inf, 0
        for j in range(6):
            above, below = q[j] - hi[j], lo[j] - q[j]
            out = below if below > above else above
            if out > best:
                best, j_best = out, j
        if best > path_tolerance:
            found[0], found[1] = j_best, best
            return PATH
    if stall_from >= 0:
        spans(commands, stall_from, end, lo, hi)
        if moved_from >= 0:
            spans(measured, moved_from, moved_end, m_lo, m_hi)
        best, j_best, moved = 0.0, 0, 0.0
        for j in range(6):
            w = hi[j] - lo[j]
            m = m_hi[j] - m_lo[j] if moved_from >= 0 else 0.0
            if w > stall_motion and m < 0.2 * w and w > best:
                best, j_best, moved = w, j, m
        if best > 0.0:
            found[0], found[1], found[2] = j_best, best, moved
            return STALL
    return 0


# --- the tilt ------------------------------------------------------------------------------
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


def plate_centre(q, offset) -> tuple[float, float, float]:
    """p(q): the point `offset` (flange axes, m) in {W} for joints q (rad), by the DH table."""
    x, y, z = offset[0], offset[1], offset[2]
    for i in range(5, -1, -1):  # T_i applied from the flange inwards
        c, s = _CA[i], _SA[i]
        y, z = c * y - s * z, s * y + c * z
        x += A[i]
        z += D[i]
        cq, sq = math.cos(q[i]), math.sin(q[i])
        x, y = cq * x - sq * y, sq * x + cq * y
    return x, y, z


def centre_shift(q, offset, home) -> float:
    """|p(q) - home|: how far the plate centre is from its home position (m)."""
    x, y, z = plate_centre(q, offset)
    dx, dy, dz = x - home[0], y - home[1], z - home[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


def tilt_at(q, n6, n_ref) -> float:
    """tilt(plate_normal(q, n6), n_ref): the plate's tilt at joints q from the normal n_ref (rad)."""
    return tilt(plate_normal(q, n6), n_ref)


def tilt_bound(cmd, v, last, v_last, normals, max_tilt, max_shift, acc, dt, tilted, out):
    """The tilt and centre bound on a command cmd at speed v (rad, rad/s) after `last` at
    v_last: cmd's stopping point cmd + v |v| / (2 acc) tilts the plate (plate_normal; normals
    as the module docstring says) within max_tilt, or no further than `last` does, and puts its
    centre within max_shift of home (centre_shift, m), or no further than `last` does: WITHIN,
    or LEVELLED if an episode at the bound was on (`tilted`) and cmd is 0.01 rad and 1 mm inside
    both. Else the last command braked at acc, last + (v_last + clamp(-v_last / dt, +-acc) dt) dt,
    if that one keeps both conditions (BRAKED; out = it), else HELD (the last command)."""
    n6, n_home, offset, home = normals[0], normals[1], normals[2], normals[3]
    stop = [0.0] * 6
    for j in range(6):
        stop[j] = cmd[j] + v[j] * abs(v[j]) / (2 * acc)
    t_stop, c_stop = tilt_at(stop, n6, n_home), centre_shift(stop, offset, home)
    t_last, c_last = 0.0, 0.0
    if not (t_stop <= max_tilt and c_stop <= max_shift):  # wanted past a bound only
        t_last, c_last = tilt_at(last, n6, n_home), centre_shift(last, offset, home)
    if (t_stop <= max_tilt or t_stop <= t_last) and (c_stop <= max_shift or c_stop <= c_last):
        if tilted and tilt_at(cmd, n6, n_home) < max_tilt - 0.01 and centre_shift(cmd, offset, home) < max_shift - 0.001:
            return LEVELLED
        return WITHIN
    for j in range(6):
        s = v_last[j]
        x = -s / dt
        x = -acc if -acc > x else x  # min(max(-s / dt, -acc), acc)
        x = acc if acc < x else x
        out[j] = last[j] + (s + x * dt) * dt
    t_b, c_b = tilt_at(out, n6, n_home), centre_shift(out, offset, home)
    return BRAKED if (t_b <= max_tilt or t_b <= t_last) and (c_b <= max_shift or c_b <= c_last) else HELD


# --- the histories ------------------------------------------------------------------------
# Two histories, h = 0 the commands sent and h = 1 the joints measured: times t[h, :] (s) and
# joints x[h, :, :] (rad, joint major: a window's reduction per joint runs over contiguous
# memory), in a buffer twice the `size` entries kept, compacted when full; ends[2 h] is the end
# of the entries and ends[2 h + 1] how many are kept (at most size), so that the entries in time
# order are columns ends[2 h] - ends[2 h + 1] to ends[2 h]. The entries since a time are a slice.

def compact(t, x, h, end, keep):
    """History h's `keep` entries before column `end` moved to its front (keep <= end / 2: the
    columns moved and the ones they land on do not overlap): numpy's slices here; the compiled
    gate uses compact_loop (numba compiles a slice assignment 20 times slower than a loop)."""
    t[h, :keep] = t[h, end - keep:end]
    x[h, :, :keep] = x[h, :, end - keep:end]


def compact_loop(t, x, h, end, keep):
    """compact() as loops, for numba."""
    for i in range(keep):
        t[h, i] = t[h, end - keep + i]
        for j in range(x.shape[1]):
            x[h, j, i] = x[h, j, end - keep + i]


def history_add(t, x, ends, h, now, q):
    """Appends (now, q) to history h; when the buffer is full, first keeps the newest size - 1
    entries at its front."""
    size = t.shape[1] // 2
    end, n = ends[2 * h], ends[2 * h + 1]
    if end == 2 * size:
        keep = size - 1
        compact(t, x, h, end, keep)
        end = keep
        n = n if n < keep else keep
    t[h, end] = now
    for j in range(6):
        x[h, j, end] = q[j]
    ends[2 * h] = end + 1
    ends[2 * h + 1] = n + 1 if n + 1 < size else size


def history_since(t, ends, h, when):
    """The column of history h's first entry at or after `when` (its end when there is none)."""
    end = ends[2 * h]
    first = end - ends[2 * h + 1]
    return first + np.searchsorted(t[h, first:end], when)


def supervise(q, last, now, age, t, x, ends, path_lag, stall_s, max_deviation, path_tolerance, stall_motion,
              tilted_since, tilt_fault_s, normals, shift_fault, work, found):
    """The tracking supervision on fresh joints q (rad), measured `age` s before `now` (s),
    against the last command and the histories: tracking_fault over the commands of the
    path_lag s before the measurement (now - age - path_lag on: a sample that waited in a
    loaded PC shows the arm following older commands) and the one before them (the arm may
    still be on its way from it), over a whole stall_s window of
    commands and the joints measured over it; then CENTRE if the measured plate centre is more
    than shift_fault from home (m; found = the shift), then TILT_HELD if the commands have been
    held at max_tilt since `tilted_since` (NaN: not held) for more than tilt_fault_s. work: four
    rows of six floats of work space; returns the finding (0: none; found as tracking_fault's)."""
    end = ends[0]
    first = end - ends[1]
    a = history_since(t, ends, 0, now - age - path_lag)
    path_from = (a - 1 if a - 1 > first else first) if a < end else -1
    a = history_since(t, ends, 0, now - stall_s)
    stall_from = a if end - a >= 2 and a > first else -1
    b = history_since(t, ends, 1, now - stall_s)
    moved_from = b if ends[2] - b >= 2 else -1
    kind = tracking_fault(q, last, x[0], path_from, stall_from, end, x[1], moved_from, ends[2], max_deviation,
                          path_tolerance, stall_motion, work[0], work[1], work[2], work[3], found)
    if kind != 0:
        return kind
    shift = centre_shift(q, normals[2], normals[3])
    if not shift <= shift_fault:
        found[0] = shift
        return CENTRE
    if tilted_since == tilted_since and now - tilted_since > tilt_fault_s:
        return TILT_HELD
    return 0


# --- a tick of balancing --------------------------------------------------------------------
# p: the gate's parameters that balance_tick reads, as floats in this order
PARAMS = ("ramp", "max_step", "max_speed", "max_accel", "max_jerk", "max_tilt", "tilt_fault_s", "max_deviation",
          "path_tolerance", "path_lag", "stall_s", "stall_motion", "max_centre_shift", "centre_fault")
RAMP, MAX_STEP, MAX_SPEED, MAX_ACCEL, MAX_JERK, MAX_TILT, TILT_FAULT_S, MAX_DEVIATION, PATH_TOLERANCE, PATH_LAG, \
    STALL_S, STALL_MOTION, MAX_CENTRE_SHIFT, CENTRE_FAULT = range(len(PARAMS))


def balance_tick(q, target, start, last, v0, a0, box, normals, p, t, x, ends, now, age, dt, t_ramp, tilted_since, new,
                 work, found, out, counts):
    """One tick of a balancing gate, with fresh joint states q (`age` s old) and ball data and the arm normal:
    -1 (and nothing changed) if q or the target is not finite; else q joins the measurements
    and the supervision runs (supervise, on the commands' history and last, tilted_since and
    work; its finding, > 0, ends the tick); else the command (ramp_step). Returns 0 then."""
    for j in range(6):
        if not (math.isfinite(q[j]) and math.isfinite(target[j])):
            return -1
    history_add(t, x, ends, 1, now, q)
    kind = supervise(q, last, now, age, t, x, ends, p[PATH_LAG], p[STALL_S], p[MAX_DEVIATION], p[PATH_TOLERANCE],
                     p[STALL_MOTION], tilted_since, p[TILT_FAULT_S], normals, p[MAX_CENTRE_SHIFT] + p[CENTRE_FAULT],
                     work, found)
    if kind != 0:
        return kind
    ramp_step(target, start, last, v0, a0, box, normals, p, t, x, ends, now, dt, t_ramp, tilted_since, new, work, out,
              counts)
    return 0


def count_cuts(flags, bound, counts):
    """One command counted against each bound that cut it (CUTS: counts[0] step, [1] accel,
    [2] tilt, [3] envelope), from bounded_step's flags and tilt_bound's outcome (braked or held)."""
    if flags & STEP:
        counts[0] += 1
    if flags & ACCEL:
        counts[1] += 1
    if bound == BRAKED or bound == HELD:
        counts[2] += 1
    if flags & ENVELOPE:
        counts[3] += 1


def ramp_step(target, start, last, v0, a0, box, normals, p, t, x, ends, now, dt, t_ramp, tilted_since, new, work, out,
              counts):
    """The balancing command toward a finite target, `dt` s after the last command (last, sent
    at speed v0 and acceleration a0):
      goal   start + f (clamp(target, envelope) - start), f = min(1, t_ramp / ramp) after
             t_ramp += dt (the ramp from the pose `start` where balancing resumed);
      c      bounded_step toward it, then tilt_bound (the commands held at the bound since
             tilted_since, NaN: not held): c, the last command braked, or the last command
             (a non-finite goal sends the last command again);
    new[0] = c, new[1] = (c - last) / dt, new[2] = (new[1] - v0) / dt (the command, its speed and
    acceleration; 0 for a joint that stands still: at rest); c joins the commands sent. box: the joint limits, the envelope's low and
    high ends (rows, rad); normals: as the module docstring says; p: the
    parameters (PARAMS); work: three rows of six floats; out = (t_ramp, bounded_step's flags,
    tilt_bound's outcome), and the command counted in counts (count_cuts)."""
    t_ramp += dt
    ramp = p[RAMP]
    f = 1.0
    if ramp != 0.0:
        f = t_ramp / ramp
        if not f < 1.0:
            f = 1.0
    lim, env_lo, env_hi = box[0], box[1], box[2]
    goal, c, v, braked = work[0], new[0], work[1], work[2]
    vel, acc = new[1], new[2]
    finite = True
    for j in range(6):
        g, lo, hi, s = target[j], env_lo[j], env_hi[j], start[j]
        g = lo if lo > g else g
        g = hi if hi < g else g
        goal[j] = s + f * (g - s)
        finite = finite and math.isfinite(goal[j])
    flags, bound = 0, WITHIN
    if finite:
        step = p[MAX_SPEED] * dt
        step = p[MAX_STEP] if not step < p[MAX_STEP] else step
        flags = bounded_step(goal, last, v0, a0, lim, env_lo, env_hi, True, dt, step, p[MAX_ACCEL], p[MAX_JERK], c, v)
        bound = tilt_bound(c, v, last, v0, normals, p[MAX_TILT], p[MAX_CENTRE_SHIFT], p[MAX_ACCEL], dt,
                           tilted_since == tilted_since, braked)
    for j in range(6):
        if not finite or bound == HELD:
            c[j] = last[j]
        elif bound == BRAKED:
            c[j] = braked[j]
        vel[j] = (c[j] - last[j]) / dt
        acc[j] = (vel[j] - v0[j]) / dt if vel[j] != 0.0 else 0.0  # standing still: at rest (see SafetyGate._sent)
    history_add(t, x, ends, 0, now, c)
    out[0], out[1], out[2] = t_ramp, flags, bound
    count_cuts(flags, bound, counts)
