"""The safety gate on its own: bounds against the last command, the start check, the approach,
holds, faults, the run's end, and a property test over any inputs at all.

Ticks of dt = 0.01 s with the defaults: max_step 0.05 rad and max_speed 1.5 rad/s make the
per-tick bound min(0.05, 1.5 * 0.01) = 0.015 rad; approach_speed 0.25 rad/s gives 0.0025 rad.
"""

import logging
import math
import time

import numpy as np
import pytest
from conftest import Q_HOME, make_block
from hypothesis import given, settings
from hypothesis import strategies as st

from plateflow.blocks.ros2.ur_modes import arm_state_problem

DT = 0.01
BOUND = 0.015
LIMITS = np.array([2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi])
KIN = make_block("kinematics", "kin", DT)
UPSIDE_DOWN = Q_HOME * np.array([1, 1, 1, 1, -1, 1])  # wrist_2 at -pi/2


def R(q):
    return KIN.output(np.asarray(q, float))[0].copy()


NAN = float("nan")
NORMAL = (7.0, 1.0, 1.0)  # robot mode RUNNING, safety mode NORMAL, program running


def gate(**params):
    """A gate on the nominal clock, its rate bounds at their values (margin 0: the hand maths of
    these tests; test_the_rate_bounds_keep_their_margin holds the margin), its first command not
    repeated (settle 0: these tests count ticks from it; test_the_first_command_is_sent_again_for_settle
    holds the settle)."""
    return make_block("safety_gate", "gate", DT, **{"send_clock": "nominal", "margin": 0.0, "settle": 0.0, **params})


def tick(g, target, q, joint_age=0.0, ball_age=0.0, status=NORMAL, link=1.0):
    cmd, send, mode, *_ = g.output(np.asarray(target, float), np.asarray(q, float), joint_age, ball_age, *status, link)
    return cmd.copy(), send, mode


def follow(g, target, q, n, **kw):
    """n ticks toward a fixed target with an arm that follows: measured = the last command."""
    out = []
    for _ in range(n):
        out.append(tick(g, target, q, **kw))
        q = out[-1][0]
    return out


def test_waits_then_starts_from_the_measured_pose_and_ramps_within_the_bounds():
    g = gate(ramp=0.5)
    q = Q_HOME + np.array([0.05, 0.05, -0.05, 0.0, 0.0, 0.05])  # off home, the plate still level
    assert tick(g, q, q, joint_age=np.inf)[1:] == (0.0, 0.0)  # no joint states: nothing sent
    cmd, send, mode = tick(g, q + 0.3, q, ball_age=np.inf)  # joints fresh, no ball: hold the measured pose
    np.testing.assert_array_equal(cmd, q)
    assert (send, mode) == (1.0, 2.0)
    target = q + 0.02  # a target the ramp reaches: 0.02 rad over 0.5 s
    ticks = follow(g, target, q, 60)
    assert {(send, mode) for _, send, mode in ticks} == {(1.0, 1.0)}  # running, and sending every tick
    cmds = [c for c, _, _ in ticks]
    np.testing.assert_allclose(cmds[24], q + 0.02 * 25 * DT / 0.5, atol=1e-12)  # half way through the ramp
    np.testing.assert_allclose(cmds[-1], target, atol=1e-12)
    # a far target: the command creeps toward it at the bound, the envelope (0.5 rad around home)
    # caps it; the arm follows (the measured pose one tick behind)
    # a far target (the tilt bound opened): the command speeds up at max_accel (16 rad/s^2: the
    # step grows by 16 DT^2 = 0.0016 rad a tick) to the step bound, the envelope (0.5 rad
    # around home) caps it; the arm follows (the measured pose one tick behind)
    g = gate(ramp=0.0, max_tilt=math.pi, max_centre_shift=10.0)
    tick(g, cmds[-1], cmds[-1])
    far = [c for c, _, _ in follow(g, Q_HOME + 3.0, cmds[-1], 120)]
    steps = np.abs(np.diff([cmds[-1]] + far, axis=0))
    np.testing.assert_allclose(steps[:9, 1], 0.0016 * np.arange(1, 10), atol=1e-12)
    assert steps.max() <= BOUND + 1e-12 and steps.max() == pytest.approx(BOUND)
    np.testing.assert_allclose(far[-1], Q_HOME + 0.5, atol=1e-12)
    assert np.all(np.array(far) <= Q_HOME + 0.5 + 1e-12)  # braked into the envelope's edge, never past it


def test_stale_data_and_nan_targets_hold_then_a_ramp_resumes():
    g = gate(ramp=0.5)
    q = np.array(Q_HOME)
    tick(g, q, q)
    last = q
    for _ in range(60):  # the arm follows, one tick behind
        last = tick(g, q + 0.01, last)[0]
    q = last
    for ages in ((0.2, 0.0), (0.0, 0.3), (np.nan, 0.0)):  # joints old, ball old, joint age NaN
        cmd, send, mode = tick(g, q + 0.04, q, *ages)
        assert (send, mode) == (1.0, 2.0)
        np.testing.assert_array_equal(cmd, last)
    assert tick(g, q * np.nan, q)[2] == 2.0
    cmd, _, mode = tick(g, q + 0.04, q)  # fresh again: a ramp from the held command
    assert mode == 1.0
    np.testing.assert_allclose(cmd, last + (q + 0.04 - last) * DT / 0.5, atol=1e-12)


def test_refuses_to_start_upside_down_naming_the_joint_and_the_tilt(caplog):
    caplog.set_level(logging.ERROR, logger="plateflow.safety")
    g = gate()
    cmd, send, mode = tick(g, UPSIDE_DOWN, UPSIDE_DOWN)
    assert (send, mode) == (0.0, 5.0) and g.stopped
    assert "wrist_2 is -3.14 rad from home" in g.message
    assert "the plate is tilted 180.0 deg from level" in g.message
    assert "--approach" in g.message and g.message in caplog.text
    for _ in range(5):  # stays stopped, whatever comes
        assert tick(g, Q_HOME, Q_HOME)[1:] == (0.0, 5.0)


def test_start_tolerances_per_joint_and_tilt():
    q = np.array(Q_HOME)
    q[0] += 0.3  # shoulder_pan 0.3 rad off: the plate stays level, the joint check catches it
    g = gate()
    tick(g, q, q)
    assert g.stopped and "shoulder_pan is +0.30 rad from home" in g.message and "tilted" not in g.message
    q = np.array(Q_HOME)
    q[3] += 0.2  # wrist_1 0.2 rad: inside 0.25 per joint but the plate tilts 0.2 rad > 0.15
    g = gate()
    tick(g, q, q)
    assert g.stopped and "the plate is tilted 11.5 deg from level" in g.message
    g = gate(start_tilt=0.25)
    assert tick(g, q, q)[2] == 2.0  # within both tolerances: it starts


def test_approach_moves_home_on_a_minimum_jerk_path_then_balances():
    """From the upside-down pose: wrist_2 travels pi; T = 1.875 pi / 0.25 = 23.56 s; the peak
    speed of s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 is 1.875 / T per unit travel = 0.25 rad/s."""
    g = gate(approach=True)
    cmds = [tick(g, UPSIDE_DOWN, UPSIDE_DOWN)[0]]
    assert g.mode_ == 3.0
    q = UPSIDE_DOWN
    T = 1.875 * math.pi / 0.25
    for _ in range(int(T / DT) + 5):
        cmd, send, mode = tick(g, Q_HOME + 0.3, q)  # the controller's target is ignored while approaching
        q = cmd  # the arm follows
        cmds.append(cmd)
        if mode == 2.0:
            break
    assert mode == 2.0 and len(cmds) == pytest.approx(T / DT, abs=3)
    np.testing.assert_allclose(cmds[-1], Q_HOME, atol=1e-9)
    speed = np.abs(np.diff(cmds, axis=0)).max(axis=0) / DT
    assert speed[4] == pytest.approx(0.25, rel=1e-3) and speed[[0, 1, 2, 3, 5]].max() < 1e-9
    half = cmds[round(T / 2 / DT)]
    assert half[4] == pytest.approx(0.0, abs=2e-3)  # half way in time is half way in travel


def test_a_measured_pose_far_from_the_command_is_a_fault_that_stops_everything(caplog):
    g = gate()
    q = np.array(Q_HOME)
    tick(g, q, q)
    tick(g, q, q)
    jumped = q.copy()
    jumped[3] += 1.0  # wrist_1 reported 1 rad away from where it was commanded
    cmd, send, mode = tick(g, jumped, jumped)
    assert (send, mode) == (0.0, 5.0) and g.stopped
    assert "fault: wrist_1 measured +1.000 rad from the last command" in g.message
    np.testing.assert_array_equal(cmd, q)  # nothing new, and nothing sent


def test_run_end_levels_the_plate_at_home_slowly():
    """A minimum-jerk path home: 0.02 rad at approach_speed 0.25 rad/s takes T = 1.875 * 0.02 /
    0.25 = 0.15 s, its peak speed 0.25 rad/s half way, s(0.5) = 1/2."""
    g = gate()
    q = np.array(Q_HOME)
    tick(g, q, q)
    last = follow(g, q + 0.02, q, 100)[-1][0]
    np.testing.assert_allclose(last, q + 0.02, atol=1e-9)
    g.finish()
    assert g.finishing and g.mode_ == 4.0
    cmds = [last]
    while g.finishing and len(cmds) < 100:
        cmds.append(tick(g, q + 0.2, cmds[-1])[0])
    np.testing.assert_allclose(cmds[-1], Q_HOME, atol=1e-12)
    steps = np.abs(np.diff(cmds, axis=0))
    assert steps.max() <= 0.25 * DT + 1e-12 and steps.max() == pytest.approx(0.25 * DT, rel=0.06)  # 15 samples of the peak
    assert len(cmds) - 1 == pytest.approx(0.15 / DT, abs=2)
    tau = np.clip((np.arange(len(cmds)) - 1) * DT / 0.15, 0.0, 1.0)  # the path starts at the first exit tick
    path = last + np.outer(tau ** 3 * (10 - 15 * tau + 6 * tau ** 2), Q_HOME - last)
    np.testing.assert_allclose(cmds, path, atol=1e-3)  # the closed form, within the limiter's lag (under half a tick)


def test_run_end_hold_sends_the_last_command_once():
    g = gate(on_exit="hold")
    q = np.array(Q_HOME)
    tick(g, q, q)
    last = tick(g, q + 0.01, q)[0]
    g.finish()
    cmd, send, mode = tick(g, q + 0.3, q)
    assert (send, mode) == (1.0, 4.0) and not g.finishing
    np.testing.assert_array_equal(cmd, last)


def test_nothing_to_finish_before_the_start_or_after_a_stop():
    g = gate()
    g.finish()
    assert not g.finishing
    tick(g, UPSIDE_DOWN, UPSIDE_DOWN)
    g.finish()
    assert not g.finishing


joint = st.one_of(st.floats(-7.0, 7.0), st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e300]))
target = st.one_of(st.lists(joint, min_size=6, max_size=6),
                   st.lists(st.floats(-0.2, 0.2), min_size=6, max_size=6).map(lambda d: list(Q_HOME + d)))
measured = st.one_of(
    st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6).map(lambda d: list(Q_HOME + d)),  # near home
    st.lists(joint, min_size=6, max_size=6),  # anything: jumps, NaN, huge
)
age = st.one_of(st.floats(0.0, 0.4), st.sampled_from([float("nan"), float("inf"), 0.0]))


status = st.one_of(st.just(NORMAL), st.just((NAN, NAN, NAN)),
                   st.tuples(st.sampled_from([7.0, 5.0, NAN]), st.sampled_from([1.0, 3.0, 6.0, NAN]),
                             st.sampled_from([1.0, 0.0, NAN])))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(target, measured, age, age, status, st.sampled_from([1.0, 1.0, 0.0]), st.booleans()),
                min_size=1, max_size=60),
       st.booleans(), st.sampled_from(["last", "level"]))
def test_whatever_comes_in_consecutive_commands_stay_inside_the_bounds(ticks, approach, hold):
    """For any sequence of controller targets, measured states (jumps, NaN, inf, huge), ages
    (stale, NaN), arm states, command links and a run end at any tick: every command sent is
    finite, inside the joint limits, within the per-tick bound of the one sent before; while
    balancing it tilts the plate no further than max_tilt (or the last command did), and a
    moving command changes its speed by at most max_accel dt; the first one is the pose
    measured then, exactly; nothing is sent without the link or while the arm is not normal;
    the gate runs only on fresh data."""
    g = gate(approach=approach, hold=hold)
    last_sent = None
    sent, modes, gap = [], [], True  # the commands sent on consecutive ticks; gap: the tick before sent nothing
    for tgt, q, joint_age, ball_age, arm, link, end in ticks:
        q = np.asarray(q, float)
        was_waiting = g.mode_ == 0.0
        cmd, send, mode = tick(g, tgt, q, joint_age, ball_age, arm, link)
        if not send:
            sent, modes, gap = [], [], True
            continue
        assert np.all(np.isfinite(cmd)) and np.all(np.abs(cmd) <= LIMITS + 1e-12)
        assert link == 1.0 or not was_waiting
        assert arm_state_problem(*arm) is None
        if was_waiting:
            np.testing.assert_array_equal(cmd, q)  # the first command is the measured pose, exactly (not clipped)
        elif gap and last_sent is not None and np.abs(cmd - last_sent).max() > BOUND + 1e-12:
            np.testing.assert_array_equal(cmd, q)  # after the arm's own stop: from the measured pose only
        elif sent:
            assert np.abs(cmd - sent[-1]).max() <= BOUND + 1e-12
            if mode == 1.0 and modes[-1] == 1.0:
                assert tilt_of(cmd) <= max(0.20, tilt_of(sent[-1])) + 1e-9
            if len(sent) >= 2 and mode == modes[-1] == modes[-2] and np.any(cmd != sent[-1]):
                dv = (cmd - 2 * sent[-1] + sent[-2]) / DT
                assert np.abs(dv).max() <= 16.0 * DT * (1 + 1e-9)
        sent.append(cmd.copy())
        modes.append(mode)
        last_sent, gap = cmd.copy(), False
        fresh = joint_age <= 0.085 and ball_age <= 0.25 and np.all(np.isfinite(tgt)) and np.all(np.isfinite(q))
        assert mode != 1.0 or fresh  # running only on fresh, finite data
        if end:
            g.finish()


def tilt_of(q):
    """The plate's tilt from level (rad), from the kinematics block's R_WP: a second implementation."""
    return math.acos(min(1.0, R(q)[2, 2]))


def test_joint_limits_per_joint_are_the_ur7e_ones():
    """With every other bound opened wide (a 1 s tick, the speed bound pi), a target far out is
    clipped to +-2 pi on every joint but the elbow's +-pi."""
    g = make_block("safety_gate", "gate", 1.0, settle=0.0, max_step=100.0, max_speed=math.pi, envelope=100.0, max_accel=1e6,
                   max_jerk=1e9, max_tilt=math.pi, max_centre_shift=10.0, max_deviation=100.0, start_tolerance=100.0, start_tilt=math.pi,
                   ramp=0.0, send_clock="nominal", path_tolerance=100.0)
    q = np.array(Q_HOME)
    tick(g, q, q)
    for sign in (1, -1):
        for _ in range(10):
            cmd, _, _ = tick(g, sign * np.full(6, 50.0), q)
            q = cmd
        np.testing.assert_allclose(cmd, sign * LIMITS, atol=1e-12)


def test_ramp_zero_goes_to_the_target_at_the_bound():
    g = gate(ramp=0.0)
    q = np.array(Q_HOME)
    tick(g, q, q)
    cmds = [c for c, _, mode in follow(g, q + 0.01, q, 20)]
    # no ramp: straight at the bounds, speeding up at max_accel (0.0016 rad, then 0.0032 rad more)
    # and braking so as to stop on the target, not past it
    np.testing.assert_allclose(cmds[0] - q, 0.0016, atol=1e-12)
    np.testing.assert_allclose(cmds[1] - q, 0.0048, atol=1e-12)
    assert np.all(np.diff(np.array(cmds)[:, 0]) >= -1e-15) and np.all(np.array(cmds) <= q + 0.01 + 1e-12)
    np.testing.assert_allclose(cmds[-1], q + 0.01, atol=1e-9)


def test_stale_joints_pause_the_approach_and_keep_sending_the_held_command():
    g = gate(approach=True)
    tick(g, UPSIDE_DOWN, UPSIDE_DOWN)
    moving = tick(g, Q_HOME, UPSIDE_DOWN)[0]
    cmd, send, mode = tick(g, Q_HOME, UPSIDE_DOWN, joint_age=0.5)
    assert (send, mode) == (1.0, 3.0)
    np.testing.assert_array_equal(cmd, moving)


def test_hold_messages_say_why_once_per_reason(caplog):
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    g = gate()
    q = np.array(Q_HOME)
    tick(g, q, q)
    tick(g, q, q)  # running
    for _ in range(3):
        tick(g, q, q, ball_age=0.4)
    for _ in range(3):
        tick(g, q, q, ball_age=np.inf)
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs.count("gate: hold (ball data 0.4 s old)") == 1
    assert msgs.count("gate: still holding (no ball data)") == 1
    assert not any("joint states" in m for m in msgs)
    tick(g, q, q, joint_age=0.2)
    tick(g, q, q, joint_age=np.inf)
    msgs = [r.getMessage() for r in caplog.records]
    assert "gate: still holding (joint states 0.2 s old)" in msgs and "gate: still holding (no joint states)" in msgs


@pytest.mark.parametrize("name", ["joint_timeout", "ball_timeout", "max_step", "max_speed", "envelope",
                                  "max_deviation", "approach_speed"])
def test_bounds_that_must_be_positive_refuse_zero(name):
    from plateflow.registry import block_class

    with pytest.raises(ValueError, match="expected > 0"):
        block_class("safety_gate").param(name).validate(0.0, {})


def test_the_robot_graph_loads_with_the_gate_wired_as_declared():
    """Every port of the gate, every parameter default validated, in the graph that uses it."""
    from conftest import ROOT

    from plateflow.compile import load_scheduled

    sched = load_scheduled(ROOT / "graphs" / "robot_ros2.yaml")
    gate_block = next(b for b in sched.blocks if b.type_name == "safety_gate")
    assert gate_block.exit_status == 3 and gate_block.can_stop
    assert {w.dst for w in sched.wires.values() if w.dst.startswith("gate.")} == {
        "gate.q_target", "gate.q", "gate.joint_age", "gate.ball_age", "gate.robot_mode", "gate.safety_mode",
        "gate.program_running", "gate.link"}


def test_hold_level_moves_to_home_at_the_approach_speed_while_the_joints_are_fresh():
    g = gate(hold="level")
    q = Q_HOME + np.array([0.0, 0.0, 0.0, 0.04, 0.0, 0.0])  # wrist_1 0.04 rad off: inside the start check
    tick(g, q, q)
    cmds = [c for c, _, _ in follow(g, q, q, 30, ball_age=1.0)]  # no ball: hold, level
    steps = np.diff(np.vstack([q, *cmds]), axis=0)
    # toward home at approach_speed, 0.0025 rad a tick, after speeding up at max_accel (0.0016 rad first)
    assert steps[0, 3] == pytest.approx(-0.0016, abs=1e-12) and np.all(steps[1:12, 3] == pytest.approx(-0.0025))
    assert np.all(steps[:, 3] <= 1e-15) and np.abs(steps[:, [0, 1, 2, 4, 5]]).max() == 0.0
    assert cmds[-1][3] == pytest.approx(Q_HOME[3], abs=1e-12)  # there, braked (0.04 rad: some 17 ticks)
    cmd, _, mode = tick(g, q, q, joint_age=1.0, ball_age=1.0)  # and not blind: stale joints hold still
    assert mode == 2.0
    np.testing.assert_array_equal(cmd, cmds[-1])


def test_a_sample_exactly_as_old_as_the_timeout_is_still_fresh():
    g = gate()
    q = np.array(Q_HOME)
    tick(g, q, q)
    assert tick(g, q, q, joint_age=0.085, ball_age=0.25)[2] == 1.0  # joint_timeout 0.1 less hold_margin 0.015
    assert tick(g, q, q, joint_age=0.0850001)[2] == 2.0


def test_a_new_or_reset_gate_is_not_stopped(caplog):
    g = gate()
    assert not g.stopped and g.message == ""
    tick(g, UPSIDE_DOWN, UPSIDE_DOWN)
    assert g.stopped
    g.reset()
    assert not g.stopped and g.mode_ == 0.0


@pytest.mark.parametrize("on_exit, line", [("level", "gate: run ended: moving the plate level at home"),
                                            ("hold", "gate: run ended: holding the last command")])
def test_the_run_end_says_what_it_does(caplog, on_exit, line):
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    g = gate(on_exit=on_exit)
    q = np.array(Q_HOME)
    tick(g, q, q)
    g.finish()
    assert line in caplog.text


def test_the_rate_bounds_keep_their_margin_and_each_command_says_its_interval():
    """margin 0.05: a far target's command speeds up at 0.95 max_accel to 0.95 max_speed (the
    step bound opened), and `interval` is the time each step was sized on, so step / interval,
    the speed the driver is asked for, stays within 0.95 max_speed. On the monotonic clock a
    late tick (3 periods) gives a bigger step and an interval to match: the speed it asks for is
    no higher."""
    g = make_block("safety_gate", "gate", DT, settle=0.0, send_clock="nominal", ramp=0.0, max_step=1.0, max_tilt=math.pi,
                   max_centre_shift=10.0)
    q = np.array(Q_HOME)
    tick(g, q, q)
    cmds, intervals = [], []
    for _ in range(200):
        cmd, send, mode, t_send, interval = g.output(Q_HOME + 0.4, q, 0.0, 0.0, *NORMAL, 1.0)
        cmds.append(cmd.copy())
        intervals.append(interval)
        q = cmd.copy()
    v = np.abs(np.diff([Q_HOME] + cmds, axis=0)) / np.array(intervals)[:, None]
    assert intervals[5] == pytest.approx(DT, rel=1e-12) and v.max() == pytest.approx(0.95 * 1.5, rel=1e-9)
    a = np.abs(np.diff(v, axis=0))[:10] / DT
    assert a.max() == pytest.approx(0.95 * 16.0, rel=1e-9)
    g = make_block("safety_gate", "gate", DT, settle=0.0, ramp=0.0, max_step=1.0, max_tilt=math.pi, max_centre_shift=10.0)
    q = np.array(Q_HOME)
    g.output(q, q, 0.0, 0.0, *NORMAL, 1.0)
    t0 = time.monotonic()
    last, asked = q, []
    for k in range(40):
        while time.monotonic() < t0 + (k + 1) * DT + (0.02 if k >= 20 else 0.0):  # tick 20 late by two periods
            time.sleep(0.0005)
        cmd, send, mode, t_send, interval = g.output(Q_HOME + 0.4, last, 0.0, 0.0, *NORMAL, 1.0)
        asked.append(np.abs(cmd - last).max() / interval)
        last = cmd.copy()
    assert max(asked) <= 0.95 * 1.5 * (1 + 1e-12)


@pytest.mark.parametrize("rate", [30.0, 500.0])
def test_the_first_command_is_sent_again_for_settle_then_the_ramp_begins(rate):
    """settle 0.1 s (the default): the first command, the measured pose, goes out again unchanged
    on every tick of the first 0.1 s after it (nominal clock: ticks 1 .. ceil(0.1 rate) - 1),
    whatever the target and however the measured joints move within the noise; on the next tick
    the ramp toward the target begins. A driver whose reader dropped the very first command (DDS
    discovery is asymmetric) still takes the measured pose first."""
    dt = 1.0 / rate
    g = make_block("safety_gate", "gate", dt, send_clock="nominal", margin=0.0)
    rng = np.random.default_rng(0)
    q0 = np.array(Q_HOME) + rng.normal(0, 1e-4, 6)
    target = np.array(Q_HOME) + 0.05
    first, send, _ = tick(g, target, q0)
    assert send == 1.0 and np.array_equal(first, q0)
    n_settle = math.ceil(0.1 * rate - 1e-9)  # ticks k with k dt < 0.1
    for k in range(1, n_settle):
        cmd, send, _ = tick(g, target, q0 + rng.normal(0, 1e-4, 6))
        assert send == 1.0 and np.array_equal(cmd, q0), k
    cmd, send, mode = tick(g, target, q0)
    assert send == 1.0 and mode == 1.0 and not np.array_equal(cmd, q0)  # ramping
    assert np.all(np.sign(cmd - q0) == np.sign(target - q0))


@pytest.mark.parametrize("approach, compiled", [(True, False), (False, False), (False, True)])
def test_after_a_hold_the_next_command_starts_again_from_rest_toward_the_goal(approach, compiled):
    """A hold stops the command at once (its speed 0); the commands after it start from rest:
    at 500 Hz the jerk bound's step, max_jerk dt = 20 rad/s^2, exceeds max_accel, so a gate that
    kept the stop's own acceleration, -v / dt, as the start of its jerk bound sent the next
    command backwards (v = (a0 + jerk dt) dt, -0.196 rad/s after 0.2375). Here: while
    approaching (wrist_1 0.3 rad from home: T = 1.875 0.3 / 0.25 = 2.25 s, 0.155 rad/s at
    0.6 s) and while balancing (a target moving at 0.25 rad/s, ramp 0), the first command after the
    hold moves toward the goal at max_accel dt (0.032 rad/s), and every speed change after it is
    within max_accel dt. Compiled: the balancing tick in one compiled call (gate_arithmetic)."""
    dt = 0.002
    g = make_block("safety_gate", "gate", dt, send_clock="nominal", margin=0.0, settle=0.0, approach=approach, ramp=0.0,
                   max_step=1.0, max_tilt=math.pi, max_centre_shift=10.0)
    if compiled:
        g.compiled = True
        g.configure()
        g.reset()
    q = Q_HOME + (np.array([0, 0, 0, 0.3, 0, 0]) if approach else 0.0)
    g.output(Q_HOME, q, 0.0, 0.0, *NORMAL, 1.0)
    cmds = []
    for k in range(400):  # 0.8 s: well under way; tick 300 sees a stale joint state and holds
        age = 0.5 if k == 300 else 0.0
        cmd, send, mode, *_ = g.output(Q_HOME + (0.0 if approach else 0.25 * k * dt), q, age, 0.0, *NORMAL, 1.0)
        assert send == 1.0 and mode == (3.0 if approach else 2.0 if k == 300 else 1.0)  # 2: holding
        cmds.append(cmd.copy())
        q = cmd.copy()
    j = 3 if approach else 0  # the joint that travels: wrist_1 home, or each joint with the target
    v = np.diff(np.array(cmds)[:, j]) / dt
    direction = np.sign(v[250])
    assert v[250] * direction > 0.1 and v[299] == 0.0  # under way, then the hold (command 300 = command 299)
    assert v[300] * direction == pytest.approx(16.0 * dt, rel=1e-9)  # from rest, at max_accel, toward the goal
    assert np.all(v[300:] * direction > 0.0)
    assert np.abs(np.diff(v[300:])).max() <= 16.0 * dt * (1 + 1e-9)


def test_a_lower_speed_bound_after_a_faster_command_comes_down_at_max_accel():
    """Balancing at 500 Hz toward a target moving at 1 rad/s, then the run's end: the levelling's
    bound (approach_speed 0.25 rad/s) is below the joints' speed, and the commands brake to it at
    max_accel (16 rad/s^2: 0.032 rad/s a tick), never by more: a speed bound that fell at once
    asked for 0.11 rad/s in one 6.6 ms tick (16.4 rad/s^2) once in CI. Every speed change within
    max_accel dt; the speed down to 0.25 after (1 - 0.25) / 16 s = 24 ticks, and no higher after."""
    dt = 0.002
    g = make_block("safety_gate", "gate", dt, send_clock="nominal", margin=0.0, settle=0.0, ramp=0.0, max_step=1.0,
                   max_tilt=math.pi, max_centre_shift=10.0)
    q = np.array(Q_HOME)
    g.output(q, q, 0.0, 0.0, *NORMAL, 1.0)
    cmds = []
    for k in range(150):  # 0.3 s: the joints at 1 rad/s behind the target
        cmd, *_ = g.output(Q_HOME + 1.0 * k * dt, q, 0.0, 0.0, *NORMAL, 1.0)
        cmds.append(cmd.copy())
        q = cmd.copy()
    g.finish()
    for _ in range(60):
        cmd, send, mode, *_ = g.output(Q_HOME, q, 0.0, 0.0, *NORMAL, 1.0)
        assert (send, mode) == (1.0, 4.0)
        cmds.append(cmd.copy())
        q = cmd.copy()
    v = np.diff(np.array(cmds), axis=0) / dt
    assert v[148, 0] == pytest.approx(1.0, rel=1e-6)  # balancing at the target's speed
    assert np.abs(np.diff(v, axis=0)).max() <= 16.0 * dt * (1 + 1e-9)
    assert np.abs(v[149 + 24:]).max() <= 0.25 * (1 + 1e-9)


class ReferenceBounds:
    """The gate's bounds as its docstring states them, written again plainly and on their own
    (no gate_arithmetic, no DH table: the plate's tilt and centre from the kinematics block's
    pinocchio model), for the defaults at DT: per joint, between commands sent on consecutive
    ticks, the step within min(max_step, max_speed DT) = 0.015 rad; a joint that moves on three
    consecutive commands in one mode changes its speed by at most max_accel DT and, on four, its
    acceleration by at most max_jerk DT; every command inside the joint limits; while balancing,
    within `envelope` (0.5 rad) of q_home, and the plate's tilt within max_tilt (0.20 rad) and its
    centre within max_centre_shift (0.05 m) of home, or no further out than the command before
    (braking from there)."""

    STEP, ACCEL, JERK, ENVELOPE, TILT, SHIFT = 0.015, 16.0, 10000.0, 0.5, 0.20, 0.05

    def __init__(self):
        out = KIN.output(np.asarray(Q_HOME, float))
        self.p_home = [float(v) for v in out[3]]

    def tilt_and_shift(self, c):
        out = KIN.output(np.asarray(c, float))
        return math.acos(min(1.0, float(out[0][2, 2]))), math.dist([float(v) for v in out[3]], self.p_home)

    def violations(self, run: list) -> list[str]:
        """What breaks the bounds in a run of (command, mode) sent on consecutive ticks."""
        bad = []
        for n, (c, mode) in enumerate(run):
            for j in range(6):
                if not abs(c[j]) <= LIMITS[j] + 1e-12:
                    bad.append(f"{n}: joint {j} at {c[j]} outside its limit")
                if mode == 1.0 and not abs(c[j] - Q_HOME[j]) <= self.ENVELOPE + 1e-12:
                    bad.append(f"{n}: joint {j} {c[j] - Q_HOME[j]:+.4f} rad from home while balancing")
            if n == 0:
                continue
            prev, prev_mode = run[n - 1]
            for j in range(6):
                if not abs(c[j] - prev[j]) <= self.STEP + 1e-12:
                    bad.append(f"{n}: joint {j} stepped {c[j] - prev[j]:+.5f} rad")
            if mode == prev_mode == 1.0:
                (t, s), (t0, s0) = self.tilt_and_shift(c), self.tilt_and_shift(prev)
                if not t <= max(self.TILT, t0) + 1e-9:
                    bad.append(f"{n}: tilt {t:.4f} rad")
                if not s <= max(self.SHIFT, s0) + 1e-9:
                    bad.append(f"{n}: centre {s * 1e3:.2f} mm from home")
            same = [m for _, m in run[max(0, n - 3):n + 1]]
            for j in range(6):
                v = [(run[i][0][j] - run[i - 1][0][j]) / DT for i in range(max(1, n - 2), n + 1)]
                if n >= 2 and len(set(same[-3:])) == 1 and c[j] != prev[j] and \
                        not abs(v[-1] - v[-2]) <= self.ACCEL * DT * (1 + 1e-9) + 1e-12:
                    bad.append(f"{n}: joint {j} speed changed {v[-1] - v[-2]:+.4f} rad/s in a tick")
                if n >= 3 and len(set(same)) == 1 and c[j] != prev[j] and run[n - 1][0][j] != run[n - 2][0][j]:
                    a = [(v[i] - v[i - 1]) / DT for i in (1, 2)]
                    if not abs(a[1] - a[0]) <= self.JERK * DT * (1 + 1e-9) + 1e-9:
                        bad.append(f"{n}: joint {j} acceleration changed {a[1] - a[0]:+.2f} rad/s^2 in a tick")
        return bad


def test_the_reference_bounds_catch_what_they_state():
    """The reference itself: a run inside every bound passes; each bound broken by hand is named."""
    ref = ReferenceBounds()
    home = np.array(Q_HOME)
    ok = [(home + 0.0001 * k * k * np.eye(6)[3], 1.0) for k in range(5)]  # wrist_1 accelerating at 2 rad/s^2
    assert ref.violations(ok) == []
    step = [(home, 1.0), (home + 0.016 * np.eye(6)[0], 1.0)]
    assert ref.violations(step) == ["1: joint 0 stepped +0.01600 rad"]
    jolt = [(home, 1.0), (home, 1.0), (home + 0.002 * np.eye(6)[1], 1.0)]  # 0 to 0.2 rad/s in a tick: 20 rad/s^2
    assert ref.violations(jolt) == ["2: joint 1 speed changed +0.2000 rad/s in a tick"]
    far = [(home + 0.51 * np.eye(6)[5], 1.0)]
    assert ref.violations(far) == ["0: joint 5 +0.5100 rad from home while balancing"]
    assert ref.violations([(home + 0.51 * np.eye(6)[5], 2.0)]) == []  # holding: the envelope is the balancing's


far = st.lists(st.floats(-0.6, 0.6), min_size=6, max_size=6).map(lambda d: list(Q_HOME + d))  # past the bounds
spin = st.floats(-0.6, 0.6).map(lambda d: list(Q_HOME + d * np.eye(6)[5]))  # wrist_3 alone: no tilt, no shift, the envelope
segment = st.tuples(st.one_of(target, far, spin), st.one_of(st.just(None), measured), st.one_of(st.just(0.0), age),
                    st.one_of(st.just(0.0), age), st.one_of(st.just(NORMAL), status), st.sampled_from([1.0, 1.0, 1.0, 0.0]),
                    st.integers(1, 40))


@settings(max_examples=200, deadline=None)
@given(st.lists(segment, min_size=1, max_size=8), st.booleans(), st.sampled_from(["last", "level"]), st.booleans(),
       st.sampled_from([0.0, 0.0, 1.0]))
def test_the_gate_keeps_the_reference_bounds_whatever_comes_in(segments, approach, hold, end, ramp):
    """For any sequence of segments, each a target (anything; up to 0.6 rad from home on each
    joint, past the step, tilt and centre bounds; or on wrist_3 alone, which turns the plate
    about its normal through its centre, past the envelope), an arm that follows the commands
    (None) or a measurement (anything), ages, arm states and a link held for 1 to 40 ticks, and
    the run ended after the first segment or not, the start's ramp 0 (the bounds reached at once)
    or 1 s: the commands the gate sends on consecutive
    ticks keep ReferenceBounds. A bug in the arithmetic that the gate's Python and compiled paths
    share is caught here, as their parity test cannot catch it. A run restarts after a tick that
    sends nothing, and after the arm's own stop (a command that is the measured pose)."""
    g = gate(approach=approach, hold=hold, ramp=ramp)
    ref, run, last = ReferenceBounds(), [], np.array(Q_HOME)
    for i, (tgt, measured_q, joint_age, ball_age, arm, link, n) in enumerate(segments):
        for _ in range(n):
            q = last if measured_q is None else np.asarray(measured_q, float)
            cmd, send, mode = tick(g, tgt, q, joint_age, ball_age, arm, link)
            if not send:
                run = []
                continue
            if run and np.abs(cmd - run[-1][0]).max() > ReferenceBounds.STEP + 1e-12 and np.array_equal(cmd, q):
                run = []  # started again from the measured pose (the first command, or after the arm's own stop)
            run.append((cmd, mode))
            last = cmd
            assert not ref.violations(run[-4:]), ref.violations(run[-4:])
        if end and i == 0:
            g.finish()
