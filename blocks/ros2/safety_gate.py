"""The last block before the arm: it bounds every command and trusts nothing upstream."""

import logging
import math
import time

import numpy as np

from plateflow.blocks.control.kinematics import Q_HOME, UR_JOINTS
from plateflow.blocks.core import Block, Param, Port, State, register
from plateflow.blocks.models.urdf_from_dh import PLATE_OFFSET, PLATE_RPY

from . import gate_arithmetic as ga
from .gate_arithmetic import BRAKED, CENTRE, DEVIATION, HELD, LEVELLED, PATH, STALL, TILT_HELD, WITHIN, count_cuts, history_add
from .ur_modes import arm_state_problem

log = logging.getLogger("plateflow.safety")
UR_Q_MAX = [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]  # rad (elbow held to +-pi)
WAIT, RUN, HOLD, APPROACH, EXIT, STOPPED = 0.0, 1.0, 2.0, 3.0, 4.0, 5.0
MODES = {WAIT: "waiting", RUN: "running", HOLD: "holding", APPROACH: "approaching home", EXIT: "leaving the arm safe",
         STOPPED: "stopped"}
JOINT = [n.removesuffix("_joint") for n in UR_JOINTS]
HISTORY_S = 2.0  # the longest window (path_lag, stall_s) the command history may cover


def _floats(x) -> list:
    """x (an array or a sequence of floats) as a list of floats."""
    return x.tolist() if type(x) is np.ndarray else x


def _finite(x) -> bool:
    """Every element of x (an array or a sequence) finite: on floats, numpy's isfinite().all()
    costs more than six comparisons."""
    return all(map(math.isfinite, _floats(x)))


@register("safety_gate")
class SafetyGate(Block):
    """q_cmd = what may go to the arm, `send` whether anything may, `mode` what the gate does.

    Bounds on every command sent, whatever the controller or the measurements say, evaluated on
    the actual send times (monotonic clock; `send_clock: nominal` takes the tick period):
      step    |c[n] - c[n-1]| <= min(max_step, max_speed dt) per joint, against the last command
              sent, never the measurement;
      accel   |v[n] - v[n-1]| <= max_accel dt and jerk |a[n] - a[n-1]| <= max_jerk dt, with
              v[n] = (c[n] - c[n-1]) / dt[n] and a[n] = (v[n] - v[n-1]) / dt[n] (ros2_control's
              joint_limits names): the command's speed ramps up and down;
      place   inside the joint limits (+-q_max) and, once balancing, within `envelope` of q_home
              (one value, or one per joint);
      tilt    the plate's tilt at the command, from the gate's own kinematics (DH, not the
              controller's pinocchio), within `max_tilt` of its tilt at q_home, and the plate
              centre's position at the command (the same DH table with its lengths, the mount's
              `plate_offset`) within `max_centre_shift` of its home position: a command beyond
              either is not sent (the last one is, braked), and held there longer than
              `tilt_fault_s` is a fault.
    The rate bounds (speed, acceleration, jerk, the approach and exit speeds) are kept `margin`
      inside their values: a command is written, and arrives, a little after the gate decided it,
      and its arrival times must keep them too. `interval` is the time a command's step was sized
      on; the command sink sends it as the command's time_from_start, so the driver moves at the
      speed the gate bounded, whatever a late tick did to the period.
    Start: the first command is the measured pose exactly; a pose outside the joint limits, a
      joint more than `start_tolerance` from q_home or the plate tilted more than `start_tilt`
      refuses (nothing is sent, exit status 3), unless `approach`: then the arm first moves to
      q_home on a minimum-jerk path at `approach_speed`. Nothing is sent before `link` says the
      command writer has matched the driver, and the first command is sent again, unchanged, for
      `settle` s: DDS discovery is asymmetric (the writer can match the driver's reader before
      that reader knows the writer, and a sample sent then is dropped), so the first command the
      driver takes is the measured pose even when the very first is lost.
    Hold (the last command is sent again; `hold: level` moves to q_home at approach_speed while
      the joints are fresh): joint states older than joint_timeout - hold_margin, ball data
      older than ball_timeout, or a non-finite target. The arm's own state (robot mode,
      safety mode, program running from the UR driver): anything but running, normal and
      running sends nothing until it is normal again, and resumes only with every joint within
      resume_tolerance of the last command and the plate within max_tilt (else it refuses, or
      with `approach` moves home first). NaN: not published.
      When fresh again the command ramps from where it was to the controller's target in `ramp` s.
    Faults (commands stop at once, the run ends with exit status 3), on fresh joint states:
      deviation  a joint measured more than max_deviation from the last command;
      path       a joint measured outside the span of the commands sent over the `path_lag` s
                 before the sample (its joint_age before now; and the command before them),
                 widened by `path_tolerance`: the arm is
                 where no recent command put it (a joint bias makes the controller's command
                 run away: the arm then leads the command, which no healthy arm does);
      stall      over `stall_s`, a joint's commands span more than `stall_motion` while the
                 measured joint moves less than a fifth of that (a frozen arm);
      centre     while balancing or holding, the plate centre measured more than max_centre_shift +
                 centre_fault from home (every command then keeps it within max_centre_shift: the
                 arm is not where it was told);
      tilt       held at max_tilt for longer than tilt_fault_s.
    Exit (finish): `on_exit: level` moves to q_home on a minimum-jerk path at approach_speed,
      faster (up to exit_speed) if that would take longer than `exit_limit`; where even
      exit_speed cannot make it, or the levelling runs past exit_limit, it holds where it is.
      `hold` sends the last command once more.
    One log line per event. mode: 0 waiting, 1 running, 2 holding, 3 approaching home,
    4 leaving the arm safe, 5 stopped (refused or faulted).
    """

    inputs = (
        Port("q_target", (6,), "rad", "the controller's target"),
        Port("q", (6,), "rad", "measured joints"),
        Port("joint_age", (), "s", "age of the joint states"),
        Port("ball_age", (), "s", "age of the ball data"),
        Port("robot_mode", (), "1", "the UR driver's robot mode (7 running; NaN: not published)"),
        Port("safety_mode", (), "1", "the UR driver's safety mode (1 normal; NaN: not published)"),
        Port("program_running", (), "1", "1: the External Control program runs (NaN: not published)"),
        Port("link", (), "1", "1: the command writer has matched the driver's reader"),
    )
    outputs = (
        Port("q_cmd", (6,), "rad", "target for the arm"),
        Port("send", (), "1", "1: publish q_cmd"),
        Port("mode", (), "1", "0 waiting, 1 running, 2 holding, 3 approaching, 4 leaving safe, 5 stopped"),
        Port("t_send", (), "s", "the clock the bounds were evaluated on, at this command (NaN: nothing sent)"),
        Port("interval", (), "s", "the time this command's step was sized on: its time_from_start (NaN: nothing sent)"),
    )
    params = (
        Param("joint_timeout", "float", 0.1, "joint states older than this hold the arm, at the arm (s)", lo=0.0,
              open_lo=True),
        Param("hold_margin", "float", 0.015, "the hold is decided this much before joint_timeout, for the tick's "
              "compute and the send (s)", lo=0.0),
        Param("ball_timeout", "float", 0.25, "ball data older than this hold the arm (s)", lo=0.0, open_lo=True),
        Param("ramp", "float", 1.0, "ramp time from the held pose to the controller's target (s)", lo=0.0),
        Param("hold", "str", "last", "hold at the last command, or move to q_home", choices=("last", "level")),
        Param("q_home", "vector", list(Q_HOME), "the graph's home pose: plate level, ball side up (rad)", size=6),
        Param("plate_rpy", "vector", list(PLATE_RPY), "the plate's orientation on the flange (rad), for the tilt",
              size=3),
        Param("plate_offset", "vector", list(PLATE_OFFSET), "flange to plate centre, flange axes (m), for the centre",
              size=3),
        Param("q_max", "vector", UR_Q_MAX, "joint limits, symmetric (rad)", size=6, lo=0.0),
        Param("max_step", "float", 0.05, "largest change of a joint's command in one tick (rad)", lo=0.0, open_lo=True),
        Param("max_speed", "float", 1.5, "largest joint speed a command may ask for (rad/s; the UR7e's limit is pi)",
              lo=0.0, hi=math.pi, open_lo=True),
        Param("max_accel", "float", 16.0, "largest change of a command's joint speed (rad/s^2)", lo=0.0, open_lo=True),
        Param("max_jerk", "float", 10000.0, "largest change of a command's joint acceleration (rad/s^3)", lo=0.0,
              open_lo=True),
        Param("envelope", "vector", 0.5, "while balancing, each joint's command stays within this of q_home (rad; one "
              "value, or one per joint)", size=6, scalar_ok=True, lo=0.0, open_lo=True),
        Param("max_tilt", "float", 0.20, "no command tilts the plate more than this from its tilt at q_home (rad)",
              lo=0.0, open_lo=True),
        Param("max_centre_shift", "float", 0.05, "no command puts the plate centre farther than this from its home "
              "position (m; the wrist alone, tilting 0.2 rad about its axes 0.15 m below, moves it 3 cm)", lo=0.0,
              open_lo=True),
        Param("centre_fault", "float", 0.01, "the centre measured this much beyond max_centre_shift: fault (m)", lo=0.0),
        Param("tilt_fault_s", "float", 0.5, "held at max_tilt (or max_centre_shift) this long: fault (s)", lo=0.0),
        Param("max_deviation", "float", 0.25, "measured joints this far from the last command: fault (rad)",
              lo=0.0, open_lo=True),
        Param("path_tolerance", "float", 0.03, "a joint measured this far outside its recent commands: fault (rad)",
              lo=0.0, open_lo=True),
        Param("path_lag", "float", 0.15, "the commands a measured joint may still be following (s)", lo=0.0,
              hi=HISTORY_S, open_lo=True),
        Param("stall_s", "float", 0.5, "commands moving, the arm not, this long: fault (s)", lo=0.0, hi=HISTORY_S,
              open_lo=True),
        Param("stall_motion", "float", 0.002, "the commands' span over stall_s that the arm must follow (rad; balancing "
              "at rest under 1 mm of camera noise moves the wrist 6.6-12 mrad per 0.5 s)", lo=0.0, open_lo=True),
        Param("start_tolerance", "float", 0.25, "at the start, each joint within this of q_home (rad)", lo=0.0),
        Param("resume_tolerance", "float", 0.005, "after the arm reported a stop, each joint within this of the last "
              "command to resume (rad; else refuse, or approach home)", lo=0.0),
        Param("start_tilt", "float", 0.15, "at the start, the plate within this of level (rad)", lo=0.0),
        Param("approach", "bool", False, "outside the start tolerances, move to q_home first instead of refusing"),
        Param("approach_speed", "float", 0.25, "peak joint speed moving to q_home: approach, hold level, exit (rad/s)",
              lo=0.0, open_lo=True),
        Param("on_exit", "str", "level", "when the run ends: move to q_home (plate level), or hold the last command",
              choices=("level", "hold")),
        Param("exit_limit", "float", 8.0, "the levelling on exit ends within this (s; below docker's 10 s stop timeout)",
              lo=0.0, open_lo=True),
        Param("exit_speed", "float", 0.5, "the levelling's peak joint speed may rise to this to end in time (rad/s)",
              lo=0.0, open_lo=True),
        Param("settle", "float", 0.1, "after the first command, the same command again this long before any other "
              "(s): a first command a just-matched driver dropped is followed by the same pose", lo=0.0, hi=1.0),
        Param("link_timeout", "float", 10.0, "joint states in, but no reader of the commands this long: refuse (s)",
              lo=0.0, open_lo=True),
        Param("margin", "float", 0.05, "the speed, acceleration and jerk bounds (max_speed, max_accel, max_jerk, "
              "approach_speed, exit_speed) are kept this fraction inside their values: room for when a command is "
              "written and arrives", lo=0.0, hi=0.5),
        Param("send_clock", "str", "monotonic", "the send times the bounds are evaluated on: measured (monotonic), "
              "or the tick period (nominal)", choices=("monotonic", "nominal")),
    )
    state = (State("mode_", (), "1", abstract=True), State("last", (6,), "rad"), State("start", (6,), "rad"),
             State("v", (6,), "rad/s"), State("a", (6,), "rad/s^2"),
             State("t_ramp", (), "s", abstract=True), State("t_path", (), "s", abstract=True),
             State("stopped", (), "1", abstract=True))
    feedthrough = None
    can_stop = True  # the runner ends the run when `stopped` is set (see runners.fixedrate.run)
    exit_status = 3

    def setup(self):
        self._lim = np.asarray(self.q_max, float)
        self._home = np.asarray(self.q_home, float)
        self._env_lo = np.maximum(self._home - self.envelope, -self._lim)
        self._env_hi = np.minimum(self._home + self.envelope, self._lim)
        self._n6 = ga.mount_normal(self.plate_rpy)
        self._n_home = ga.plate_normal(self._home, self._n6)
        self._offset = tuple(float(x) for x in self.plate_offset)
        self._p_home = ga.plate_centre(self._home, self._offset)
        # the arithmetic (gate_arithmetic) on lists of floats; compiled for float64 arrays in configure()
        self._bounded_step, self._tilt_at, self._tilt_bound_at = ga.bounded_step, ga.tilt_at, ga.tilt_bound
        self._supervise, self._balance_tick, self._ramp_step = ga.supervise, ga.balance_tick, ga.ramp_step
        self._seq = _floats  # what the functions take
        self._box = [self._lim.tolist(), self._env_lo.tolist(), self._env_hi.tolist()]
        self._normals = [self._n6, self._n_home, self._offset, self._p_home]
        self._k = 1.0 - self.margin  # the rate bounds, this far inside their values
        inside = ("max_speed", "max_accel", "max_jerk")
        self._p = [float(getattr(self, name)) * (self._k if name in inside else 1.0) for name in ga.PARAMS]
        self._work, self._found, self._ramped = [[0.0] * 6 for _ in range(4)], [0.0] * 3, [0.0] * 3  # work space, outputs
        self._out = [[0.0] * 6 for _ in range(3)]  # bounded_step's and tilt_bound's commands (_toward)
        # the histories hold the longest window and the entries just before it: the wall clock skips
        # missed deadlines, so a window of W s holds at most W / dt + 1 ticks
        self._ring = math.ceil(max(self.path_lag + self.joint_timeout, self.stall_s) / self.dt) + 4

    def configure(self):
        """The arithmetic (gate_arithmetic) compiled for float64 arrays in a compiled graph: the
        balancing tick, and the bounded step and the tilt for the other modes (a tick that is not
        balancing, rare or slow, supervises and resumes in Python, on the same arrays)."""
        if self.compiled:
            from plateflow.blocks import jit

            F1, F2, F3, I1, f, i = jit.F1, jit.F2, jit.F3, jit.I1, jit.f, jit.i
            tilt = (ga.tilt_at, ga.plate_normal, ga.tilt, ga.centre_shift, ga.plate_centre)
            self._bounded_step = jit.entry(ga.bounded_step, i(*[F1] * 7, jit.boolean, f, f, f, f, F1, F1), (ga.toward_bound,))
            self._tilt_at = jit.entry(ga.tilt_at, f(F1, F1, F1), tilt[1:])
            self._tilt_bound_at = jit.entry(ga.tilt_bound, i(*[F1] * 4, F2, f, f, f, f, jit.boolean, F1), tilt)
            self._balance_tick = jit.entry(ga.balance_tick,
                                           i(*[F1] * 6, F2, F2, F1, F2, F3, I1, f, f, f, f, f, F2, F2, F1, F1, I1),
                                           (ga.supervise, ga.history_since, ga.tracking_fault, ("spans", ga.spans_loop),
                                            ga.ramp_step, ga.count_cuts, ga.history_add, ("compact", ga.compact_loop),
                                            ga.bounded_step, ga.toward_bound, ga.tilt_bound, *tilt))
            self._seq = jit.f64c
            self._box, self._normals, self._p = np.array(self._box), np.array(self._normals), np.array(self._p)
            self._work, self._found, self._ramped = np.zeros((4, 6)), np.zeros(3), np.zeros(3)
            self._out = tuple(np.zeros(6) for _ in range(3))

    def reset(self):
        self.mode_ = WAIT
        self.last = self._home.copy()
        self.start = self._home.copy()
        self.v, self.a = np.zeros(6), np.zeros(6)
        self.t_ramp = self.t_path = 0.0
        self.stopped = 0.0
        self.message = ""
        self._cuts = np.zeros(len(ga.CUTS), np.int64) if self.compiled else [0] * len(ga.CUTS)  # count_cuts
        self._why = "no joint states yet"
        self._finishing = False
        self._t_send = None  # the clock at the last command sent
        self._t_first = -math.inf  # the clock at the first command sent (settle; none yet: -inf)
        self._interval = self.dt  # the time the last command's step was sized on
        self._clock = 0.0  # the nominal clock (send_clock: nominal), s
        # the commands sent (0) and the measured joints (1), with their times (gate_arithmetic.history_add)
        self._t_hist, self._x_hist = np.zeros((2, 2 * self._ring)), np.zeros((2, 6, 2 * self._ring))
        self._ends = np.zeros(4, np.int64)
        self._t_tilted = None  # since when the commands are held at max_tilt
        self._arm = None  # the arm's reported state while it is not normal (a line), else None
        self._exit_path = None
        self._exit_t0 = 0.0  # when finish() began the exit (s, the gate's clock)
        self._t_link = None  # since when the joint states are in and the command link is not
        self._link_lines = 0.0

    # --- time -------------------------------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic() if self.send_clock == "monotonic" else self._clock

    # --- the checks -------------------------------------------------------------------------
    def _tilt(self, q) -> float:
        return self._tilt_at(self._seq(q), self._normals[0], self._normals[1])

    def start_problems(self, q) -> list[str]:
        """What keeps the arm at q from starting to balance: joints outside their limits or off
        home, the plate off level (its normal at q_home)."""
        out = [f"{JOINT[j]} is at {q[j]:+.3f} rad, outside its limits +-{self._lim[j]:.3f}" for j in range(6)
               if not abs(q[j]) <= self._lim[j]]
        if out:
            return out
        off = [(JOINT[j], float(q[j] - self._home[j])) for j in range(6) if abs(q[j] - self._home[j]) > self.start_tolerance]
        problems = [f"{name} is {d:+.2f} rad from home" for name, d in off]
        t = self._tilt(q)
        if not t <= self.start_tilt:
            problems.append(f"the plate is tilted {math.degrees(t):.1f} deg from level")
        shift = ga.centre_shift(self._seq(q), self._offset, self._p_home)
        if not shift <= self.max_centre_shift:
            problems.append(f"the plate centre is {shift * 1e3:.0f} mm from home (max_centre_shift "
                            f"{self.max_centre_shift * 1e3:g} mm)")
        return problems

    def _stale(self, q_target, q, joint_age, ball_age):
        if not joint_age <= self.joint_timeout - self.hold_margin:  # also NaN and inf
            return f"joint states {joint_age:.3g} s old" if np.isfinite(joint_age) else "no joint states"
        if not _finite(q):
            return "non-finite joint state"
        if not ball_age <= self.ball_timeout:
            return f"ball data {ball_age:.3g} s old" if np.isfinite(ball_age) else "no ball data"
        if not _finite(q_target):
            return "non-finite target"
        return None

    def _tilted_since(self) -> float:
        return math.nan if self._t_tilted is None else self._t_tilted

    def _fault(self, q, age, now) -> str | None:
        """The tracking supervision on fresh joint states `age` s old (gate_arithmetic.supervise): deviation,
        path, stall, the centre (while balancing or holding: approach and exit paths are not
        bounded by it), tilt held."""
        balancing = self.mode_ in (RUN, HOLD)
        shift_fault = self.max_centre_shift + self.centre_fault if balancing else math.inf
        kind = self._supervise(self._seq(q), self._seq(self.last), now, age, self._t_hist, self._x_hist, self._ends, self.path_lag,
                               self.stall_s, self.max_deviation, self.path_tolerance, self.stall_motion,
                               self._tilted_since(), self.tilt_fault_s, self._normals, shift_fault, self._work, self._found)
        return self._fault_line(kind, now)

    def _fault_line(self, kind: int, now: float) -> str | None:
        """What supervise's finding `kind` (0: none) is, in a line."""
        found = self._found
        j = int(found[0])
        if kind == DEVIATION:
            return (f"fault: {JOINT[j]} measured {found[1]:+.3f} rad from the last command "
                    f"(max_deviation {self.max_deviation:g} rad): a protective stop, a collision or a wrong driver")
        if kind == PATH:
            return (f"fault: {JOINT[j]} measured {found[1]:.3f} rad outside the commands of the "
                    f"{self.path_lag:g} s before the sample (path_tolerance {self.path_tolerance:g} rad): a joint bias or a drift "
                    "(the arm is where no command put it)")
        if kind == STALL:
            return (f"fault: {JOINT[j]} commanded over {found[1]:.3f} rad in the last {self.stall_s:g} s but moved "
                    f"{found[2]:.4f} rad (stall_motion {self.stall_motion:g} rad): the arm is not following "
                    "(a protective stop or a frozen arm)")
        if kind == CENTRE:
            return (f"fault: the plate centre measured {found[0] * 1e3:.1f} mm from home (max_centre_shift "
                    f"{self.max_centre_shift * 1e3:g} mm, centre_fault {self.centre_fault * 1e3:g} mm): the arm is "
                    "where no command put it (a joint bias, a wrong plate_offset, or a collision)")
        if kind == TILT_HELD:
            return (f"fault: the commands were held at max_tilt {math.degrees(self.max_tilt):.1f} deg or "
                    f"max_centre_shift {self.max_centre_shift * 1e3:g} mm for {now - self._t_tilted:.2f} s "
                    f"(tilt_fault_s {self.tilt_fault_s:g} s): the controller keeps asking for more")
        return None

    def _stop(self, what: str):
        self.mode_, self.stopped, self.message = STOPPED, 1.0, what
        log.error("%s: %s", self.name, what)
        return self.last, 0.0, STOPPED

    # --- the bounded command ----------------------------------------------------------------
    def _dt(self, now) -> float:
        """The time since the last command was sent (the tick period before the first)."""
        return self.dt if self._t_send is None else max(now - self._t_send, 1e-4)

    def _toward(self, goal, speed, now, balancing):
        """The next command toward goal (gate_arithmetic.bounded_step): the joint limits (and while
        balancing the envelope), the step and speed bound, the acceleration and jerk limits, then
        (balancing) the tilt bound (gate_arithmetic.tilt_bound): the command, the last one braked,
        or the last one."""
        goal = [float(g) for g in goal]
        if not all(map(math.isfinite, goal)):  # the callers hold on a non-finite target; never a NaN command
            return self._resend(now)
        dt = self._dt(now)
        seq, (cmd, v, braked) = self._seq, self._out  # written by the step and the tilt bound, copied by _sent
        lim, lo, hi = self._box
        # a bound below the joints' speed (the approach's or the levelling's after balancing) comes
        # down at max_accel: the speed cap falls by max_accel dt a tick until it reaches it
        cap = max(speed * self._k, float(np.abs(self.v).max()) - self._p[ga.MAX_ACCEL] * dt)
        cut = self._bounded_step(seq(goal), seq(self.last), seq(self.v), seq(self.a), lim, lo, hi, balancing, dt,
                                 min(self.max_step, cap * dt), self._p[ga.MAX_ACCEL], self._p[ga.MAX_JERK], cmd, v)
        bound = WITHIN
        if balancing:
            bound = self._tilt_bound_at(cmd, v, seq(self.last), seq(self.v), self._normals, self.max_tilt,
                                        self.max_centre_shift, self._p[ga.MAX_ACCEL], dt, self._t_tilted is not None, braked)
            cmd = braked if bound == BRAKED else self.last.copy() if bound == HELD else cmd
        count_cuts(cut, bound, self._cuts)
        if bound != WITHIN:
            self._tilt_episode(bound, now)
        self._sent(cmd, dt, now)
        return self.last

    def _ramp(self, q_target, now):
        """The balancing command toward a finite target (gate_arithmetic.ramp_step)."""
        new, seq = np.empty((3, 6)), self._seq
        self._ramp_step(seq(q_target), seq(self.start), seq(self.last), seq(self.v), seq(self.a), self._box, self._normals,
                        self._p, self._t_hist, self._x_hist, self._ends, now, self._dt(now), self.t_ramp,
                        self._tilted_since(), new, self._work, self._ramped, self._cuts)
        return self._ramped_to(new, now)

    def _ramped_to(self, new, now):
        """Bookkeeping for ramp_step's command `new` (with its speed and acceleration), sent now
        (ramp_step counted it)."""
        t_ramp, _, bound = _floats(self._ramped)
        self.t_ramp = t_ramp
        if bound != WITHIN:
            self._tilt_episode(int(bound), now)
        self.last, self.v, self.a = new[0], new[1], new[2]  # indexed: unpacking iterates, 10 us more cold
        self._interval = self._dt(now)
        self._t_send = now
        return self.last

    @property
    def bounded(self) -> dict:
        """How many commands each bound cut (gate_arithmetic.count_cuts), by name."""
        return dict(zip(ga.CUTS, _floats(self._cuts)))

    def _tilt_episode(self, bound: int, now: float) -> None:
        """tilt_bound's outcome other than WITHIN: an episode at the tilt bound starts (logged) or
        ends 0.01 rad inside (LEVELLED)."""
        if bound == LEVELLED:
            self._t_tilted = None
        elif self._t_tilted is None:
            self._t_tilted = now
            log.warning("%s: the controller asks for more than max_tilt %.1f deg or max_centre_shift %g mm: braking, "
                        "commands held there", self.name, math.degrees(self.max_tilt), self.max_centre_shift * 1e3)

    def _sent(self, cmd, dt, now):
        """Bookkeeping for a command that goes out now: its speed and acceleration, the history.
        A joint whose command stands still is at rest, its acceleration 0: a hold stops at once,
        and the jerk bound starts again from rest after it (not from the stop's -v / dt, which at
        500 Hz would send the next command backwards)."""
        cmd = np.array(cmd, float)
        v = (cmd - self.last) / dt
        self.a = np.where(v == 0.0, 0.0, (v - self.v) / dt) if self._t_send is not None else np.zeros(6)
        self.v = v if self._t_send is not None else np.zeros(6)
        self.last = cmd
        self._interval = dt
        self._t_send = now
        history_add(self._t_hist, self._x_hist, self._ends, 0, now, cmd)

    def _resend(self, now):
        """The last command once more (a hold stops the command where it is: the one place where
        stopping comes before the acceleration bound)."""
        if self._t_send is not None:
            self._sent(self.last, self._dt(now), now)
        return self.last

    def _measured(self, q, now):
        history_add(self._t_hist, self._x_hist, self._ends, 1, now, q)

    def _clear_history(self):
        self._ends[:] = 0
        self.v, self.a = np.zeros(6), np.zeros(6)

    @staticmethod
    def _min_jerk(start, goal, T, t):
        """s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 from start to goal over T s: the peak speed is
        1.875 |goal - start| / T, speed and acceleration zero at both ends."""
        tau = 1.0 if T <= 0.0 else min(1.0, t / T)
        return start + (tau ** 3 * (10 - 15 * tau + 6 * tau * tau)) * (goal - start), tau >= 1.0

    def _approach_time(self) -> float:
        return 1.875 * float(np.abs(self._home - self.start).max()) / (self.approach_speed * self._k)

    # --- one tick ---------------------------------------------------------------------------
    def output(self, q_target, q, joint_age, ball_age, robot_mode, safety_mode, program_running, link):
        cmd, send, mode = self._decide(q_target, q, joint_age, ball_age, robot_mode, safety_mode, program_running, link)
        if send and self._t_send is not None:
            return cmd, send, mode, self._t_send, self._interval
        return cmd, send, mode, math.nan, math.nan

    def _decide(self, q_target, q, joint_age, ball_age, robot_mode, safety_mode, program_running, link):
        now = self._now()
        self._clock += self.dt
        mode = self.mode_
        if mode == STOPPED:
            return self.last, 0.0, STOPPED
        if (mode == RUN and self._arm is None and joint_age <= self.joint_timeout - self.hold_margin
                and ball_age <= self.ball_timeout and arm_state_problem(robot_mode, safety_mode, program_running) is None):
            # balancing, on fresh data, the arm normal: the tick below in one call (gate_arithmetic.balance_tick)
            new, seq = np.empty((3, 6)), self._seq
            kind = self._balance_tick(seq(q), seq(q_target), seq(self.start), seq(self.last), seq(self.v), seq(self.a),
                                      self._box, self._normals, self._p, self._t_hist, self._x_hist, self._ends, now,
                                      joint_age, self._dt(now), self.t_ramp, self._tilted_since(), new, self._work, self._found,
                                      self._ramped, self._cuts)
            if kind == 0:
                return self._ramped_to(new, now), 1.0, RUN
            if kind > 0:
                return self._stop(self._fault_line(kind, now) + "; commands stopped")
            # q or the target not finite (nothing changed): the tick below holds
        joints_fresh = joint_age <= self.joint_timeout - self.hold_margin and _finite(q)
        if joints_fresh:
            self._measured(q, now)
        if mode == WAIT:
            return self._wait(q, joints_fresh, link, robot_mode, safety_mode, program_running, now)
        arm = arm_state_problem(robot_mode, safety_mode, program_running)
        if arm is not None or self._arm is not None:
            return self._arm_state(arm, q, joints_fresh, now)
        if joints_fresh:
            why = self._fault(q, joint_age, now)
            if why is not None:
                return self._stop(why + "; commands stopped")
        if mode == EXIT:
            return self._exit_tick(joints_fresh, now)
        if now - self._t_first < self.settle:  # the first command once more (settle)
            return self._resend(now), 1.0, mode
        if mode == APPROACH:
            if not joints_fresh:
                return self._resend(now), 1.0, APPROACH  # paused: the path resumes from where it stopped
            self.t_path += self._dt(now)
            goal, done = self._min_jerk(self.start, self._home, self._approach_time(), self.t_path)
            self._toward(goal, self.approach_speed, now, balancing=False)  # a command behind its path catches up no faster
            if done and np.abs(self.last - self._home).max() <= 1e-9 and not self.start_problems(q):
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
                return self._toward(self._home, self.approach_speed, now, balancing=True), 1.0, HOLD
            return self._resend(now), 1.0, HOLD
        if mode == HOLD:
            first = self._why in ("no joint states yet", "no ball data")
            log.warning("%s: %s (fresh data: ramping to the controller's target in %g s)", self.name,
                        "running" if first else "resume", self.ramp)
            self.start, self.t_ramp, self.mode_ = self.last.copy(), 0.0, RUN
            self._why = None
        return self._ramp(q_target, now), 1.0, RUN

    def _wait(self, q, joints_fresh, link, robot_mode, safety_mode, program_running, now):
        if not joints_fresh:
            return self.last, 0.0, WAIT
        if not link >= 1.0:
            if self._t_link is None:
                self._t_link = now
            waited = now - self._t_link
            if waited > self.link_timeout:
                return self._stop(f"refusing to start: no reader of the command topic matched in {self.link_timeout:g} s "
                                  "(is the driver's trajectory controller running, on this ROS_DOMAIN_ID?)")
            if waited >= self._link_lines:
                log.warning("%s: joint states are in; waiting for the driver to match the command topic before "
                            "sending (%.0f s)", self.name, waited)
                self._link_lines += 1.0
            return self.last, 0.0, WAIT
        problems = self.start_problems(q)
        arm = arm_state_problem(robot_mode, safety_mode, program_running)
        if arm is not None:
            return self._stop(f"refusing to start: {arm}")
        if problems and (not self.approach or "outside its limits" in problems[0]):
            return self._stop("refusing to start: the arm is not at the graph's home pose: " + "; ".join(problems)
                              + f" (tolerances {self.start_tolerance:g} rad per joint, plate "
                                f"{math.degrees(self.start_tilt):.1f} deg). Move the arm to home, or start with "
                                f"--approach to move it there at {self.approach_speed:g} rad/s")
        unseen = [name for name, x in (("robot mode", robot_mode), ("safety mode", safety_mode),
                                       ("program state", program_running)) if math.isnan(x)]
        if unseen:
            names = unseen[0] if len(unseen) == 1 else ", ".join(unseen[:-1]) + " or " + unseen[-1]
            log.warning("%s: the driver publishes no %s (an older driver?): %s seen only by the stall and path checks",
                        self.name, names, "a protective stop is" if len(unseen) == 3 else "what it would say is")
        self._clear_history()
        self._sent(np.array(q, float), self.dt, now)  # the first command is the measured pose, exactly
        self._t_first = now
        self.v, self.a = np.zeros(6), np.zeros(6)
        if problems:
            log.warning("%s: approaching home first (%s), at most %g rad/s", self.name, "; ".join(problems),
                        self.approach_speed)
            self.start, self.t_path, self.mode_ = self.last.copy(), 0.0, APPROACH
            return self.last, 1.0, APPROACH
        self.mode_ = HOLD
        return self.last, 1.0, HOLD

    def _arm_state(self, arm, q, joints_fresh, now):
        """While the arm reports a state other than normal and running: nothing is sent. When it
        is normal again: resume from the measured pose (this tick's command) if every joint is within
        resume_tolerance of the last command and the plate within max_tilt; else refuse, or with
        `approach` move home from the measured pose first (an arm moved while it was stopped, in
        freedrive say, is not one to balance on from where it stands)."""
        if arm is not None:
            if arm != self._arm:
                log.warning("%s: hold: %s: sending nothing until it is normal again", self.name, arm)
                self._arm = arm
            self._t_send = None  # the next command starts at rest
            self._t_tilted = None
            self._finishing = False  # a run that ends now leaves the arm where its controller stopped it
            return self.last, 0.0, self.mode_ if self.mode_ != RUN else HOLD
        if not joints_fresh:
            return self.last, 0.0, HOLD
        off = np.abs(q - self.last)
        j = int(np.argmax(off))
        moved = []
        if off[j] > self.resume_tolerance:
            moved.append(f"{JOINT[j]} moved {q[j] - self.last[j]:+.3f} rad from the last command while it was "
                         f"stopped (resume_tolerance {self.resume_tolerance:g} rad)")
        tilt = self._tilt(q)
        if not tilt <= self.max_tilt:
            moved.append(f"the plate is tilted {math.degrees(tilt):.1f} deg (max_tilt {math.degrees(self.max_tilt):.1f} deg)")
        self._arm = None
        self._clear_history()
        inside = all(abs(q[k]) <= self._lim[k] for k in range(6))
        if moved and not (self.approach and inside and self.mode_ in (RUN, HOLD, APPROACH)):
            return self._stop("refusing to resume: the arm reports normal again, but " + "; ".join(moved)
                              + ". Move it back, or run with --approach to move it home from where it is")
        self._sent(np.array(q, float), self.dt, now)  # this tick's command is the measured pose, exactly
        self.v, self.a = np.zeros(6), np.zeros(6)
        if moved:
            log.warning("%s: the arm reports normal again, but %s: approaching home first, at most %g rad/s", self.name,
                        "; ".join(moved), self.approach_speed)
            self.start, self.t_path, self.mode_ = self.last.copy(), 0.0, APPROACH
            return self.last, 1.0, APPROACH
        log.warning("%s: the arm reports normal and running again: resuming from the measured pose", self.name)
        if self.mode_ in (RUN, HOLD):
            self.mode_, self._why = HOLD, "the arm's state"
        return self.last, 1.0, self.mode_

    def _exit_tick(self, joints_fresh, now):
        if self.on_exit == "hold" or not joints_fresh or self._exit_path is None:
            self._finishing = False  # one last command: the one sent before (the arm holds there)
            return self._resend(now), 1.0, EXIT
        start, T = self._exit_path
        goal, done = self._min_jerk(start, self._home, T, now - self._exit_t0)
        peak = 1.875 * float(np.abs(self._home - start).max()) / (T * self._k) if T > 0.0 else self.exit_speed
        self._toward(goal, min(peak, self.exit_speed), now, balancing=False)  # the path's own speed, catching up too
        if done and np.abs(self.last - self._home).max() <= 1e-9:
            log.warning("%s: plate level at home", self.name)
            self._finishing = False
        elif now - self._exit_t0 > self.exit_limit:
            log.warning("%s: the levelling did not end within exit_limit %g s: holding where it is", self.name,
                        self.exit_limit)
            self._finishing = False
        return self.last, 1.0, EXIT

    # --- the run's end ----------------------------------------------------------------------
    def finish(self) -> None:
        """The run is ending: leave the arm safe over the next ticks (see on_exit)."""
        if self.mode_ not in (RUN, HOLD, APPROACH) or self._arm is not None:
            return
        self.mode_, self._finishing, self._exit_path = EXIT, True, None
        self._exit_t0 = self._now()
        if self.on_exit == "hold":
            log.warning("%s: run ended: holding the last command", self.name)
            return
        d = float(np.abs(self._home - self.last).max())
        T = 1.875 * d / (self.approach_speed * self._k)
        if T > self.exit_limit:
            T = 1.875 * d / (self.exit_speed * self._k)
            if T > self.exit_limit:
                log.warning("%s: run ended: levelling would take %.1f s at exit_speed %g rad/s, more than exit_limit "
                            "%g s: holding where it is", self.name, T, self.exit_speed, self.exit_limit)
                return
            T = self.exit_limit
        log.warning("%s: run ended: moving the plate level at home (%.1f s)", self.name, T)
        self._exit_path = (self.last.copy(), T)

    def traffic(self):
        """How many commands each bound cut (for the run report)."""
        return {f"cut by {k}": v for k, v in self.bounded.items() if v}

    @property
    def finishing(self) -> bool:
        return self._finishing
