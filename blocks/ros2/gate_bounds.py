"""The safety gate's per-tick arithmetic on six joints: the bounded step toward a goal and the
tracking supervision over the histories of commands and measurements (the tilt bound is in
gate_kinematics, beside the kinematics it calls).

Plain functions over indexable sequences, written so that numba compiles them: the gate calls
them on lists of floats, and a graph built compiled (`plateflow run --jit on`, the default for
`--realtime`) calls these same functions compiled for float64 arrays (plateflow.blocks.jit),
IEEE arithmetic in the same order, so the two give the same commands bit for bit
(tests/test_kernels.py). Nothing here is shared with the controller's blocks.

min and max are written as comparisons throughout: on six numbers the builtins' calls were most
of the work, and `x if x < y else y` is what min(x, y) returns for every pair of floats the
gate meets (its goals and histories are finite; the callers make sure).
"""

import math

ENVELOPE, STEP, ACCEL = 1, 2, 4  # bounded_step's flags: the bounds that cut this command
DEVIATION, PATH, STALL = 1, 2, 3  # tracking_fault's findings (0: none)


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
