"""Plant: the UR joint firmware, interpolating streamed targets and servoing the joints."""

import math

import numpy as np

from plateflow.blocks.control.kinematics import Q_HOME
from plateflow.blocks.core import Block, Param, Port, State, register


def servo(q, qd, start, goal, f, ramp, w2, w1, dt, a, v, qn, qdn, qddn):
    """One period dt of the six joint servos (the class docstring's law): qn, qdn, qddn get the
    new positions, speeds and accelerations from q, qd and the set-point at progress f on the
    segment start -> goal, moving at (goal - start) ramp. w2[j] = wn_j^2, w1[j] = 2 wn_j (each
    joint's own bandwidth); a, v the limits.
    The sequences are lists here (Python floats: cheaper than numpy calls on 6-vectors) and
    float64 arrays in the compiled path: plateflow.blocks.jit compiles this same function."""
    for j in range(6):
        qj, vj, s0, s1 = q[j], qd[j], start[j], goal[j]
        if vj == 0.0 and s0 == s1 and s1 == qj:  # at rest on its set-point (a held joint): nothing moves
            qddn[j], qdn[j], qn[j] = 0.0, 0.0, qj
            continue
        acc = w2[j] * (s0 + f * (s1 - s0) - qj) + w1[j] * ((s1 - s0) * ramp - vj)
        acc = a if acc > a else -a if acc < -a else acc
        vn = vj + acc * dt
        vn = v if vn > v else -v if vn < -v else vn
        qddn[j] = (vn - vj) / dt
        qdn[j] = vn
        qn[j] = qj + vn * dt


def _firmware_firings(q, qd, qdd, start, goal, seg, targets, durations, lookahead, w2, w1, dt, a, v, Q, QD, QDD):
    """ArmFirmware over len(Q) firings (what over_firings calls): firing k's outputs Q[k], QD[k],
    QDD[k] from the state, then its update on targets[k] and durations[k] (ArmFirmware._step and
    _new_segment on arrays); q, qd, qdd, start, goal and seg = (t_seg, la) in place."""
    t_seg, la = seg[0], seg[1]
    for k in range(Q.shape[0]):
        Q[k] = q
        QD[k] = qd
        QDD[k] = qdd
        target, differs, finite = targets[k], False, True
        for j in range(6):
            differs = differs or target[j] != goal[j]
            finite = finite and math.isfinite(target[j])
        if differs and finite:  # a new segment from where the set-point is
            f = min(1.0, t_seg / la)
            for j in range(6):
                start[j] = start[j] + f * (goal[j] - start[j])
                goal[j] = target[j]
            if durations[k] > 0.0:
                la = min(1.0, max(dt, durations[k]))
            elif not lookahead:
                la = min(1.0, max(dt, t_seg))
            t_seg = 0.0
        t_seg += dt
        f = min(1.0, t_seg / la)
        ramp = 1.0 / la if f < 1.0 else 0.0
        servo(Q[k], QD[k], start, goal, f, ramp, w2, w1, dt, a, v, q, qd, qdd)
    seg[0], seg[1] = t_seg, la


@register("arm_firmware")
class ArmFirmware(Block):
    """Streamed joint targets in, actual joint motion out (rad, rad/s, rad/s^2).

    A target that differs from the last one starts a new segment, as a new JointTrajectory
    message replaces the running one: the set-point moves linearly from where it is to the
    target over `lookahead` s, then holds (`lookahead: 0`: over the time since the previous new
    target, what a client streaming with time_from_start = its period asks for; with
    `time_from_start: input`, over the message's own time_from_start, the `time_from_start`
    input, as the driver's trajectory controller does: a target that arrived late, right after
    the one before, still moves at the speed its sender asked for). Segments last dt to 1 s. A joint servo
    tracks the set-point,

        qdd = clip(wn^2 (q_sp - q) + 2 wn (qd_sp - qd), +-a_max),  qd = clip(qd + qdd dt, +-v_max)

    (critically damped, bandwidth wn per joint: a UR's shoulder, upper arm and elbow drive far
    more inertia than its wrist and follow slower; one number gives every joint the same),
    integrated semi-implicitly at the block's period. Outputs
    depend on state only. UR publishes no joint acceleration limit (the joints are torque
    limited); the default a_max is 40 rad/s^2, the bound the ur_rtde client library enforces on
    joint-space moves.
    Streamed targets join linear segments, so the set-point speed steps at every target and the
    servo asks for large short accelerations: with the 5-10 rad/s^2 that MoveIt configurations
    use for planning, the balancer's tilt loop at 30 Hz lags and goes unstable.
    """

    inputs = (Port("q_target", (6,), "rad", "streamed joint target"),)
    outputs = (
        Port("q", (6,), "rad", "actual joints"),
        Port("qdot", (6,), "rad/s", "actual joint velocity"),
        Port("qddot", (6,), "rad/s^2", "actual joint acceleration"),
    )
    params = (
        Param("lookahead", "float", 1.0 / 30.0, "time_from_start of each streamed target (s); 0: the streaming period",
              lo=0.0),
        Param("bandwidth", "vector", 60.0, "joint servo bandwidth wn (rad/s): one for every joint, or one per joint",
              size=6, scalar_ok=True, lo=0.0, open_lo=True),
        Param("v_max", "float", np.pi, "joint speed limit (rad/s)", lo=0.0, open_lo=True),
        Param("a_max", "float", 40.0, "joint acceleration limit (rad/s^2)", lo=0.0, open_lo=True),
        Param("q0", "vector", list(Q_HOME), "initial joints (rad)", size=6),
        Param("time_from_start", "str", "lookahead", "each segment's time: `lookahead`, or the `time_from_start` "
              "input (the streamed message's own)", choices=("lookahead", "input")),
    )
    state = (State("q", (6,), "rad"), State("qd", (6,), "rad/s"), State("qdd", (6,), "rad/s^2"),
             State("start", (6,), "rad"), State("goal", (6,), "rad"), State("t_seg", (), "s", abstract=True),
             State("la", (), "s", abstract=True))
    feedthrough = {"q": (), "qdot": (), "qddot": ()}

    def setup(self):
        if self.time_from_start == "input":
            self.inputs = (*type(self).inputs, Port("time_from_start", (), "s", "the target's time_from_start "
                                                    "(not finite or <= 0: the period the targets arrive at)"))
            self.update = self._update_timed

    def configure(self):
        self._servo = servo
        if self.compiled:  # numba's compilation of servo(), the same arithmetic
            from plateflow.blocks import jit

            arm_servo = jit.entry(servo, jit.void(*[jit.F1] * 4, jit.f, jit.f, jit.F1, jit.F1, *[jit.f] * 3,
                                                  *[jit.F1] * 3))

            self._servo = arm_servo
        wn = np.broadcast_to(np.asarray(self.bandwidth, float), (6,))
        w2, w1 = wn * wn, 2.0 * wn
        self._gains = ((w2, w1) if self.compiled else (w2.tolist(), w1.tolist())) + (self.dt, self.a_max, self.v_max)

    def reset(self):
        self.q = np.array(self.q0, float)
        self.qd = np.zeros(6)
        self.qdd = np.zeros(6)
        self.start = self.q.copy()
        self.goal = self.q.copy()
        self.la = self.lookahead or 1.0 / 30.0  # auto: until two targets have been seen
        self.t_seg = self.la
        self._seen = None

    def output(self):
        return self.q, self.qd, self.qdd

    def _new_segment(self, q_target, duration):
        """A new target: the segment restarts from where the set-point is now and lasts
        `duration` s (0: the period the targets arrive at), from one tick to 1 s."""
        f = min(1.0, self.t_seg / self.la)  # progress on the running segment
        self.start = self.start + f * (self.goal - self.start)
        self.goal = np.array(q_target, float)
        if duration > 0.0:
            self.la = min(1.0, max(self.dt, duration))
        elif not self.lookahead:  # auto: the period the targets arrive at
            self.la = min(1.0, max(self.dt, self.t_seg))
        self.t_seg = 0.0

    def over_firings(self, q_target, time_from_start=None):
        """Block.over_firings: n firings' outputs (q, qdot, qddot, each (n, 6)) in one compiled loop
        (compiled on the first call: a run tick by tick never pays for it)."""
        from plateflow.blocks import jit

        F1, F2, f = jit.F1, jit.F2, jit.f
        firings = jit.entry(_firmware_firings, jit.void(*[F1] * 6, F2, F1, f, F1, F1, f, f, f, F2, F2, F2), (servo,))
        n = len(q_target)
        durations = np.zeros(n) if time_from_start is None else np.nan_to_num(
            np.asarray(time_from_start, float), nan=0.0, posinf=0.0, neginf=0.0)
        Q, QD, QDD = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
        q, qd, qdd, seg = self.q.copy(), self.qd.copy(), self.qdd.copy(), np.array([self.t_seg, self.la])
        firings(q, qd, qdd, self.start, self.goal, seg, jit.f64c(q_target), durations, float(self.lookahead),
                *self._gains, Q, QD, QDD)
        self.q, self.qd, self.qdd, (self.t_seg, self.la) = q, qd, qdd, seg.tolist()
        return Q, QD, QDD

    def update(self, q_target):
        self._step(q_target, 0.0)

    def _update_timed(self, q_target, time_from_start):
        self._step(q_target, time_from_start if math.isfinite(time_from_start) else 0.0)

    def _step(self, q_target, duration):
        if q_target is not self._seen:  # a new sample (the controller streams a new array per tick)
            self._seen = q_target
            if (q_target != self.goal).any() and np.isfinite(q_target).all():
                self._new_segment(q_target, duration)
        self.t_seg += self.dt
        f = min(1.0, self.t_seg / self.la)
        ramp = 1.0 / self.la if f < 1.0 else 0.0
        if self.compiled:  # float64 arrays, new every tick: a reader may keep the last ones
            q, qd, qdd = np.empty(6), np.empty(6), np.empty(6)
            self._servo(self.q, self.qd, self.start, self.goal, f, ramp, *self._gains, q, qd, qdd)
            self.q, self.qd, self.qdd = q, qd, qdd
        else:
            q, qd, qdd = [0.0] * 6, [0.0] * 6, [0.0] * 6
            self._servo(self.q.tolist(), self.qd.tolist(), self.start.tolist(), self.goal.tolist(), f, ramp, *self._gains,
                        q, qd, qdd)
            self.q, self.qd, self.qdd = np.array(q), np.array(qd), np.array(qdd)

    def saturation(self, q_target):
        active = []
        if np.any(np.abs(self.qd) >= self.v_max):
            active.append(f"joint speed limit {self.v_max:g} rad/s")
        if np.any(np.abs(self.qdd) >= self.a_max * (1 - 1e-12)):
            active.append(f"joint acceleration limit {self.a_max:g} rad/s^2")
        return "; ".join(active) or None
