"""Plant: the UR joint firmware, interpolating streamed targets and servoing the joints."""

import numpy as np

from .core import Block, Param, Port, State, register
from .kinematics import Q_HOME


@register("arm_firmware")
class ArmFirmware(Block):
    """Streamed joint targets in, actual joint motion out (rad, rad/s, rad/s^2).

    A target that differs from the last one starts a new segment, as a new JointTrajectory
    message replaces the running one: the set-point moves linearly from where it is to the
    target over `lookahead` s, then holds. A joint servo tracks the set-point,

        qdd = clip(wn^2 (q_sp - q) + 2 wn (qd_sp - qd), +-a_max),  qd = clip(qd + qdd dt, +-v_max)

    (critically damped, bandwidth wn), integrated semi-implicitly at the block's period. Outputs
    depend on state only. UR publishes no joint acceleration limit; the default a_max is a
    conservative 8 rad/s^2 (well under what the e-Series joints reach, well over what a ball
    balancer asks).
    """

    inputs = (Port("q_target", (6,), "rad", "streamed joint target"),)
    outputs = (
        Port("q", (6,), "rad", "actual joints"),
        Port("qdot", (6,), "rad/s", "actual joint velocity"),
        Port("qddot", (6,), "rad/s^2", "actual joint acceleration"),
    )
    params = (
        Param("lookahead", "float", 1.0 / 30.0, "time_from_start of each streamed target (s)", lo=0.0, open_lo=True),
        Param("bandwidth", "float", 60.0, "joint servo bandwidth wn (rad/s)", lo=0.0, open_lo=True),
        Param("v_max", "float", np.pi, "joint speed limit (rad/s)", lo=0.0, open_lo=True),
        Param("a_max", "float", 8.0, "joint acceleration limit (rad/s^2)", lo=0.0, open_lo=True),
        Param("q0", "vector", list(Q_HOME), "initial joints (rad)", size=6),
    )
    state = (State("q", (6,), "rad"), State("qd", (6,), "rad/s"), State("qdd", (6,), "rad/s^2"),
             State("start", (6,), "rad"), State("goal", (6,), "rad"), State("t_seg", (), "s"))
    feedthrough = {"q": (), "qdot": (), "qddot": ()}

    def reset(self):
        self.q = np.array(self.q0, float)
        self.qd = np.zeros(6)
        self.qdd = np.zeros(6)
        self.start = self.q.copy()
        self.goal = self.q.copy()
        self.t_seg = self.lookahead

    def output(self):
        return self.q.copy(), self.qd.copy(), self.qdd.copy()

    def setpoint(self):
        f = min(1.0, self.t_seg / self.lookahead)
        speed = (self.goal - self.start) / self.lookahead if f < 1.0 else np.zeros(6)
        return self.start + f * (self.goal - self.start), speed

    def update(self, q_target):
        if not np.array_equal(q_target, self.goal) and np.all(np.isfinite(q_target)):
            self.start = self.setpoint()[0]
            self.goal = np.array(q_target, float)
            self.t_seg = 0.0
        self.t_seg += self.dt
        sp, spd = self.setpoint()
        wn, dt = self.bandwidth, self.dt
        qdd = np.clip(wn * wn * (sp - self.q) + 2.0 * wn * (spd - self.qd), -self.a_max, self.a_max)
        qd = np.clip(self.qd + qdd * dt, -self.v_max, self.v_max)
        self.qdd = (qd - self.qd) / dt
        self.qd = qd
        self.q = self.q + qd * dt
