"""The last block before the arm: it bounds every command and trusts nothing upstream."""

import logging
import math

import numpy as np

from ..control.kinematics import Q_HOME, UR_JOINTS
from ..core import Block, Param, Port, State, register

log = logging.getLogger("plateflow.safety")
UR_Q_MAX = [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]  # rad (elbow held to +-pi)
WAIT, RUN, HOLD, APPROACH, EXIT, STOPPED = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0
MODES = {WAIT: "waiting", RUN: "running", HOLD: "holding", APPROACH: "approaching home", EXIT: "leaving the arm safe",
         STOPPED: "stopped"}
JOINT = [n.removesuffix("_joint") for n in UR_JOINTS]


@register("safety_gate")
class SafetyGate(Block):
    """q_cmd = what may go to the arm, `send` whether anything may, `mode` what the gate does.

    Bounds, whatever the controller or the measurements say (ros2_control's joint limiters):
      |q_cmd[n] - q_cmd[n-1]| <= min(max_step, max_speed dt) per joint, against the last command
      sent, never the measurement; q_cmd inside the joint limits (+-q_max) and, once balancing,
      within `envelope` of q_home; q_cmd finite. The first command is the measured pose.
    Start: at the first fresh joint state the arm must be within `start_tolerance` of q_home on
      every joint and the plate within `start_tilt` of level; otherwise the gate refuses (nothing
      is sent, the run ends, exit status 3) naming the joints, unless `approach` is set: then it
      first moves the arm to q_home on a minimum-jerk path at `approach_speed`.
    Hold: joint states older than joint_timeout (from their arrival), ball data older than
      ball_timeout, or a non-finite target: no new corrections; the last command is sent again
      (`hold: level` moves to q_home at approach_speed while the joints are fresh). When data is
      fresh again the command ramps from where it was to the controller's target over `ramp` s.
    Fault: measured joints more than max_deviation from the last command (a protective stop, a
      collision, a wrong driver): commands stop at once and the run ends (exit status 3).
    Exit (finish): `on_exit: level` moves to q_home at approach_speed before the process ends;
      `hold` sends the last command once more.
    One log line per event. mode: 0 waiting, 1 running, 2 holding, 3 approaching home,
    4 leaving the arm safe, 5 stopped (refused or faulted).
    """

    inputs = (
        Port("q_target", (6,), "rad", "the controller's target"),
        Port("q", (6,), "rad", "measured joints"),
        Port("joint_age", (), "s", "age of the joint states"),
        Port("ball_age", (), "s", "age of the ball data"),
        Port("R_WP", (3, 3), "1", "plate orientation at the measured joints"),
    )
    outputs = (
        Port("q_cmd", (6,), "rad", "target for the arm"),
        Port("send", (), "1", "1: publish q_cmd"),
        Port("mode", (), "1", "0 waiting, 1 running, 2 holding, 3 approaching, 4 leaving safe, 5 stopped"),
    )
    params = (
        Param("joint_timeout", "float", 0.1, "joint states older than this hold the arm (s)", lo=0.0, open_lo=True),
        Param("ball_timeout", "float", 0.25, "ball data older than this hold the arm (s)", lo=0.0, open_lo=True),
        Param("ramp", "float", 1.0, "ramp time from the held pose to the controller's target (s)", lo=0.0),
        Param("hold", "str", "last", "hold at the last command, or move to q_home", choices=("last", "level")),
        Param("q_home", "vector", list(Q_HOME), "the graph's home pose: plate level, ball side up (rad)", size=6),
        Param("q_max", "vector", UR_Q_MAX, "joint limits, symmetric (rad)", size=6, lo=0.0),
        Param("max_step", "float", 0.05, "largest change of a joint's command in one tick (rad)", lo=0.0, open_lo=True),
        Param("max_speed", "float", 1.5, "largest joint speed a command may ask for (rad/s; the UR7e's limit is pi)",
              lo=0.0, hi=math.pi, open_lo=True),
        Param("envelope", "float", 0.5, "while balancing, each joint's command stays within this of q_home (rad)",
              lo=0.0, open_lo=True),
        Param("max_deviation", "float", 0.25, "measured joints this far from the last command: fault (rad)",
              lo=0.0, open_lo=True),
        Param("start_tolerance", "float", 0.25, "at the start, each joint within this of q_home (rad)", lo=0.0),
        Param("start_tilt", "float", 0.15, "at the start, the plate within this of level (rad)", lo=0.0),
        Param("approach", "bool", False, "outside the start tolerances, move to q_home first instead of refusing"),
        Param("approach_speed", "float", 0.25, "peak joint speed moving to q_home: approach, hold level, exit (rad/s)",
              lo=0.0, open_lo=True),
        Param("on_exit", "str", "level", "when the run ends: move to q_home (plate level), or hold the last command",
              choices=("level", "hold")),
    )
    state = (State("mode_", (), "1", abstract=True), State("last", (6,), "rad"), State("start", (6,), "rad"),
             State("t_ramp", (), "s", abstract=True), State("t_path", (), "s", abstract=True),
             State("stopped", (), "1", abstract=True))
    feedthrough = None
    can_stop = True  # the runner ends the run when `stopped` is set (see runners.run)
    exit_status = 3

    def setup(self):
        self._lim = np.asarray(self.q_max, float)
        self._home = np.clip(np.asarray(self.q_home, float), -self._lim, self._lim)
        self._env_lo = np.maximum(self._home - self.envelope, -self._lim)
        self._env_hi = np.minimum(self._home + self.envelope, self._lim)
        self._bound = min(self.max_step, self.max_speed * self.dt)
        self._slow = min(self._bound, self.approach_speed * self.dt)

    def reset(self):
        self.mode_ = WAIT
        self.last = self._home.copy()
        self.start = self._home.copy()
        self.t_ramp = self.t_path = 0.0
        self.stopped = 0.0
        self.message = ""
        self._why = "no joint states yet"
        self._finishing = False

    # --- the checks -----------------------------------------------------------------------
    def start_problems(self, q, R_WP) -> list[str]:
        """What keeps the arm at q from starting to balance: joints off home, plate off level."""
        off = [(JOINT[j], float(q[j] - self._home[j])) for j in range(6) if abs(q[j] - self._home[j]) > self.start_tolerance]
        problems = [f"{name} is {d:+.2f} rad from home" for name, d in off]
        tilt = math.acos(min(1.0, max(-1.0, float(R_WP[2, 2]))))  # plate normal against the world's z
        if not tilt <= self.start_tilt:
            problems.append(f"the plate is tilted {math.degrees(tilt):.1f} deg from level")
        return problems

    def _stale(self, q_target, q, joint_age, ball_age):
        if not joint_age <= self.joint_timeout:  # also NaN and inf
            return f"joint states {joint_age:.3g} s old" if np.isfinite(joint_age) else "no joint states"
        if not np.all(np.isfinite(q)):
            return "non-finite joint state"
        if not ball_age <= self.ball_timeout:
            return f"ball data {ball_age:.3g} s old" if np.isfinite(ball_age) else "no ball data"
        if not np.all(np.isfinite(q_target)):
            return "non-finite target"
        return None

    def _stop(self, what: str):
        self.mode_, self.stopped, self.message = STOPPED, 1.0, what
        log.error("%s: %s", self.name, what)
        return self.last, 0.0, STOPPED

    def _toward(self, goal, bound):
        """One bounded step of the command toward goal (inside the joint limits)."""
        step = np.clip(np.clip(goal, -self._lim, self._lim) - self.last, -bound, bound)
        self.last = np.clip(self.last + step, -self._lim, self._lim)
        return self.last

    def _path(self, t):
        """Minimum-jerk path from `start` to q_home: s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,
        duration T = 1.875 max|dq| / approach_speed (so the peak joint speed is approach_speed)."""
        d = self._home - self.start
        T = 1.875 * float(np.abs(d).max()) / self.approach_speed
        tau = 1.0 if T == 0.0 else min(1.0, t / T)
        return self.start + (tau ** 3 * (10 - 15 * tau + 6 * tau * tau)) * d, tau >= 1.0

    # --- one tick -------------------------------------------------------------------------
    def output(self, q_target, q, joint_age, ball_age, R_WP):
        mode = self.mode_
        if mode == STOPPED:
            return self.last, 0.0, STOPPED
        joints_fresh = joint_age <= self.joint_timeout and bool(np.all(np.isfinite(q)))
        if mode == WAIT:
            if not joints_fresh:
                return self.last, 0.0, WAIT
            problems = self.start_problems(q, R_WP)
            if problems and not self.approach:
                return self._stop("refusing to start: the arm is not at the graph's home pose: " + "; ".join(problems)
                                  + f" (tolerances {self.start_tolerance:g} rad per joint, plate "
                                    f"{math.degrees(self.start_tilt):.1f} deg). Move the arm to home, or start with "
                                    f"--approach to move it there at {self.approach_speed:g} rad/s")
            self.last = np.clip(q, -self._lim, self._lim)  # the first command is the measured pose
            if problems:
                log.warning("%s: approaching home first (%s), at most %g rad/s", self.name, "; ".join(problems),
                            self.approach_speed)
                self.start, self.t_path, self.mode_ = self.last.copy(), 0.0, APPROACH
                return self.last, 1.0, APPROACH
            self.mode_ = HOLD
            return self.last, 1.0, HOLD
        if joints_fresh and np.abs(q - self.last).max() > self.max_deviation:
            j = int(np.argmax(np.abs(q - self.last)))
            return self._stop(f"fault: {JOINT[j]} measured {q[j] - self.last[j]:+.3f} rad from the last command "
                              f"(max_deviation {self.max_deviation:g} rad): a protective stop, a collision or a wrong "
                              "driver; commands stopped")
        if mode == EXIT:
            return self._exit_tick(joints_fresh)
        if mode == APPROACH:
            if not joints_fresh:
                return self.last, 1.0, APPROACH  # paused: the path resumes from where it stopped
            self.t_path += self.dt
            goal, done = self._path(self.t_path)
            self._toward(goal, self._bound)
            if done and not self.start_problems(q, R_WP):
                log.warning("%s: at home", self.name)
                self.mode_ = HOLD
                return self.last, 1.0, HOLD
            return self.last, 1.0, APPROACH

        why = self._stale(q_target, q, joint_age, ball_age)
        if why is not None:
            if mode == RUN:
                log.warning("%s: hold (%s)", self.name, why)
            elif why != self._why:
                log.warning("%s: still holding (%s)", self.name, why)
            self._why = why
            self.mode_ = HOLD
            if self.hold == "level" and joints_fresh:
                self._toward(self._home, self._slow)
            return self.last, 1.0, HOLD
        if mode == HOLD:
            first = self._why in ("no joint states yet", "no ball data")
            log.warning("%s: %s (fresh data: ramping to the controller's target in %g s)", self.name,
                        "running" if first else "resume", self.ramp)
            self.start, self.t_ramp, self.mode_ = self.last.copy(), 0.0, RUN
            self._why = None
        self.t_ramp += self.dt
        target = np.clip(q_target, self._env_lo, self._env_hi)
        f = 1.0 if self.ramp == 0.0 else min(1.0, self.t_ramp / self.ramp)
        return self._toward(self.start + f * (target - self.start), self._bound), 1.0, RUN

    def _exit_tick(self, joints_fresh):
        if self.on_exit == "hold" or not joints_fresh:
            self._finishing = False  # one last command: the one sent before (the arm holds there)
            return self.last, 1.0, EXIT
        self._toward(self._home, self._slow)
        if np.abs(self.last - self._home).max() <= 1e-12:
            log.warning("%s: plate level at home", self.name)
            self._finishing = False
        return self.last, 1.0, EXIT

    # --- the run's end --------------------------------------------------------------------
    def finish(self) -> None:
        """The run is ending: leave the arm safe over the next ticks (see on_exit)."""
        if self.mode_ in (RUN, HOLD, APPROACH):
            log.warning("%s: run ended: %s", self.name,
                        "moving the plate level at home" if self.on_exit == "level" else "holding the last command")
            self.mode_, self._finishing = EXIT, True

    @property
    def finishing(self) -> bool:
        return self._finishing
