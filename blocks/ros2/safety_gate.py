"""Between the controller and the arm: hold on stale or bad data, joint limits, a ramp at start."""

import logging

import numpy as np

from ..control.kinematics import Q_HOME
from ..core import Block, Param, Port, State, register

log = logging.getLogger("plateflow.safety")
UR_Q_MAX = [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]  # rad (elbow held to +-pi)
WAIT, RUN, HOLD = 0.0, 1.0, 2.0


@register("safety_gate")
class SafetyGate(Block):
    """q_cmd = what may go to the arm, and `send` whether anything may.

    - Before the first fresh joint state nothing is sent (the pose is unknown).
    - Joint states older than joint_timeout, ball data older than ball_timeout, or a target
      that is not finite: hold. No new corrections go out; the arm is commanded to the last
      target that was sent (`hold: last`) or to q_level (`hold: level`). One log line says why.
    - When data is fresh again, the command ramps from where it was held (or, at the start,
      from the measured pose) to the controller's target over `ramp` s, then follows it.
    - Every command is clipped to the joint limits [-q_max, q_max].
    `mode`: 0 waiting, 1 running, 2 holding.
    """

    inputs = (
        Port("q_target", (6,), "rad", "the controller's target"),
        Port("q", (6,), "rad", "measured joints"),
        Port("joint_age", (), "s", "age of the joint states"),
        Port("ball_age", (), "s", "age of the ball data"),
    )
    outputs = (
        Port("q_cmd", (6,), "rad", "target for the arm"),
        Port("send", (), "1", "1: publish q_cmd"),
        Port("mode", (), "1", "0 waiting, 1 running, 2 holding"),
    )
    params = (
        Param("joint_timeout", "float", 0.1, "joint states older than this hold the arm (s)", lo=0.0, open_lo=True),
        Param("ball_timeout", "float", 0.25, "ball data older than this hold the arm (s)", lo=0.0, open_lo=True),
        Param("ramp", "float", 1.0, "ramp time from the measured or held pose to the target (s)", lo=0.0),
        Param("hold", "str", "last", "hold at the last sent target or at q_level", choices=("last", "level")),
        Param("q_level", "vector", list(Q_HOME), "the level pose for hold: level (rad)", size=6),
        Param("q_max", "vector", UR_Q_MAX, "joint limits, symmetric (rad)", size=6, lo=0.0),
    )
    state = (State("mode_", (), "1", abstract=True), State("held", (6,), "rad"), State("start", (6,), "rad"),
             State("t_ramp", (), "s", abstract=True))
    feedthrough = None

    def setup(self):
        self._lim = np.asarray(self.q_max, float)
        self._level = np.asarray(self.q_level, float)

    def reset(self):
        self.mode_ = WAIT
        self.held = self._level.copy()
        self.start = self.held.copy()
        self.t_ramp = 0.0
        self._why = "no joint states yet"

    def _stale(self, q_target, joint_age, ball_age):
        if not joint_age <= self.joint_timeout:  # also NaN and inf
            return f"joint states {joint_age:.3g} s old" if np.isfinite(joint_age) else "no joint states"
        if not ball_age <= self.ball_timeout:
            return f"ball data {ball_age:.3g} s old" if np.isfinite(ball_age) else "no ball data"
        if not np.all(np.isfinite(q_target)):
            return "non-finite target"
        return None

    def output(self, q_target, q, joint_age, ball_age):
        why = self._stale(q_target, joint_age, ball_age)
        lim = self._lim
        if self.mode_ == WAIT and joint_age <= self.joint_timeout:
            self.held = np.clip(q, -lim, lim)  # the pose is known: hold it until the loop may run
            self.mode_ = HOLD
        if self.mode_ == WAIT:
            return self.held, 0.0, WAIT
        if why is not None:
            if self.mode_ == RUN:
                log.warning("%s: hold (%s)", self.name, why)
                if self.hold == "level":
                    self.held = np.clip(self._level, -lim, lim)
            elif why != self._why:
                log.warning("%s: still holding (%s)", self.name, why)
            self._why = why
            self.mode_ = HOLD
            return self.held, 1.0, HOLD
        if self.mode_ == HOLD:
            log.warning("%s: %s (fresh data: ramping to the controller's target in %g s)", self.name,
                        "resume" if self._why not in ("no joint states yet", "no ball data") else "start", self.ramp)
            self.start, self.t_ramp, self.mode_ = self.held.copy(), 0.0, RUN
            self._why = None
        self.t_ramp += self.dt
        target = np.clip(q_target, -lim, lim)
        f = 1.0 if self.ramp == 0.0 else min(1.0, self.t_ramp / self.ramp)
        cmd = self.start + f * (target - self.start)
        self.held = cmd
        return cmd, 1.0, RUN
