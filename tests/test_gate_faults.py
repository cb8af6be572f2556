"""The safety gate under the faults a real rig has: a joint bias or drift, a frozen arm, a
protective stop, the plate's tilt, the command link, the exit's bound, and the sources' checks
of stamps and ball outliers. Every expected value is worked out by hand here or comes from a
second implementation (the kinematics block's pinocchio R_WP for the gate's own DH tilt).

Ticks of dt = 0.01 s on the gate's nominal clock unless a test drives the monotonic one.
"""

import logging
import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import Q_HOME, make_block
from test_safety_gate import DT, NORMAL, follow, gate, tick, tilt_of

from plateflow.blocks.ros2 import safety_gate
from plateflow.blocks.ros2.gate_arithmetic import centre_shift, mount_normal, plate_centre, plate_normal

NAN = float("nan")


@pytest.mark.parametrize("rpy", [[0.0, 0.0, math.pi / 2], [0.3, -0.2, 1.0]])
def test_the_gates_own_kinematics_agree_with_pinocchio(rpy):
    kin = make_block("kinematics", "kin", DT, plate_rpy=rpy)
    n6 = mount_normal(rpy)
    rng = np.random.default_rng(1)
    for q in rng.uniform(-3.0, 3.0, (50, 6)):
        np.testing.assert_allclose(plate_normal(q, n6), kin.output(q)[0][:, 2], atol=1e-12)


@pytest.mark.parametrize("offset", [[0.0, 0.0, 0.05], [0.02, -0.01, 0.08]])
def test_the_gates_plate_centre_agrees_with_pinocchio(offset):
    """The gate's DH position of the plate centre against the kinematics block's pinocchio p."""
    kin = make_block("kinematics", "kin", DT, plate_offset=offset)
    rng = np.random.default_rng(2)
    for q in rng.uniform(-3.0, 3.0, (50, 6)):
        np.testing.assert_allclose(plate_centre(q, offset), kin.output(q)[3], atol=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_a_command_that_would_carry_the_centre_past_max_centre_shift_is_braked_at_it(compiled):
    """shoulder_pan turns the plate centre on a circle of radius r about the base axis (r its
    horizontal distance, 0.51 m at home): a target 0.3 rad away asks for 15 cm; the commands
    stop where the chord 2 r sin(dq / 2) reaches max_centre_shift 4 cm, and no command passes it."""
    g, q = running(compiled, ramp=0.0, max_centre_shift=0.04, tilt_fault_s=100.0)
    home = plate_centre(Q_HOME, [0.0, 0.0, 0.05])
    r = math.hypot(home[0], home[1])
    edge = 2 * math.asin(0.04 / (2 * r))  # the pan angle at which the chord is 4 cm
    cmds = [c for c, _, _ in follow(g, Q_HOME + np.array([0.3, 0, 0, 0, 0, 0]), q, 200)]
    shifts = [centre_shift(c, [0.0, 0.0, 0.05], home) for c in cmds]
    assert max(shifts) <= 0.04 + 1e-12
    assert cmds[-1][0] - Q_HOME[0] == pytest.approx(edge, abs=2e-3)  # braked onto the bound, within a step
    assert g.traffic()["cut by tilt"] > 0 and g.mode_ == 1.0  # cut, still balancing


@pytest.mark.parametrize("compiled", [False, True])
def test_a_centre_measured_past_the_bound_is_a_fault(compiled):
    """An arm whose upper joints are biased so the plate centre is 6.2 cm off (past 5 cm + 1 cm)
    while the commands stay at home: the gate stops with the centre fault."""
    g, q = running(compiled, max_deviation=1.0, path_tolerance=1.0)
    bias = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    bias[0] = 2 * math.asin(0.062 / (2 * math.hypot(*plate_centre(Q_HOME, [0.0, 0.0, 0.05])[:2])))
    _, send, mode = tick(g, Q_HOME, q + bias)
    assert (send, mode) == (0.0, 5.0)
    assert "plate centre measured 62.0 mm from home" in g.message


def test_an_envelope_per_joint_caps_each_joint_at_its_own_width():
    """envelope [0.1, 0.1, 0.1, 0.3, 0.3, 0.3]: a far target stops each joint at its own width."""
    g, q = running(ramp=0.0, max_tilt=math.pi, max_centre_shift=10.0, envelope=[0.1, 0.1, 0.1, 0.3, 0.3, 0.3])
    far = [c for c, _, _ in follow(g, Q_HOME + 1.0, q, 400)]
    np.testing.assert_allclose(far[-1] - Q_HOME, [0.1, 0.1, 0.1, 0.3, 0.3, 0.3], atol=1e-12)


def running(compiled: bool = False, **params):
    """A gate balancing at home after two ticks there; compiled: its one-call balancing tick."""
    g = gate(**params)
    if compiled:
        g.compiled = True
        g.configure()
        g.reset()
    q = np.array(Q_HOME)
    tick(g, q, q)
    tick(g, q, q)
    assert g.mode_ == 1.0
    return g, q


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("drift", [0.0, 0.004])
def test_a_controller_asking_for_too_much_tilt_is_braked_below_max_tilt_then_faults(drift, compiled):
    """wrist_1 0.3 rad off home tilts the plate 0.3 rad; the envelope allows it, max_tilt (0.2)
    does not. Asked at once (drift 0), or by a controller that drifts there (the target 0.004 rad
    further each tick, 0.4 rad/s, inside the step and speed bounds). The arm follows; the
    commands approach 0.2 rad, braking, and never pass it (by pinocchio's R_WP); held there for
    tilt_fault_s = 0.5 s, the gate faults."""
    g, q = running(compiled, ramp=0.0)
    sent = []
    for k in range(1, 200):
        want = Q_HOME + np.array([0, 0, 0, min(drift * k, 0.3) if drift else 0.3, 0, 0])
        cmd, send, mode = tick(g, want, q)
        if not send:
            break
        sent.append(cmd)
        q = cmd
    tilts = [tilt_of(c) for c in sent]
    assert max(tilts) <= 0.20 + 1e-9 and max(tilts) > 0.19
    assert g.stopped and "held at max_tilt 11.5 deg" in g.message and g.bounded["tilt"] > 0
    first_at_bound = next(i for i, t in enumerate(tilts) if t > 0.19)
    assert (len(sent) - first_at_bound) * DT == pytest.approx(0.5, abs=0.1)


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("back_to, faults", [(0.195, True), (0.1905, True), (0.1895, False), (0.185, False)])
def test_a_tilt_episode_ends_only_a_hundredth_of_a_radian_inside_max_tilt(back_to, faults, compiled):
    """The controller asks for wrist_1 0.3 rad (a 0.3 rad tilt, past max_tilt 0.2) for 0.2 s, so
    the commands are braked onto the bound, then for `back_to`. An episode at the bound ends
    once a command is 0.01 rad inside it (below 0.19 rad): a controller hovering at 0.195 or
    0.1905 rad is still in it, and faults tilt_fault_s = 0.5 s after it began; one back at
    0.1895 or 0.185 rad ended it, and runs on for 1.5 s."""
    g, q = running(compiled, ramp=0.0, max_centre_shift=10.0)
    sent = []
    for k in range(1, 200):
        want = Q_HOME + np.array([0, 0, 0, 0.3 if k <= 20 else back_to, 0, 0])
        cmd, send, mode = tick(g, want, q)
        if not send:
            break
        sent.append(cmd)
        q = cmd
    tilts = np.array([tilt_of(c) for c in sent])
    assert tilts.max() <= 0.20 + 1e-9 and tilts[-1] == pytest.approx(back_to, abs=1e-6 if not faults else 0.01)
    if faults:
        began = next(i for i, t in enumerate(tilts) if t > 0.19)
        assert g.stopped and "held at max_tilt" in g.message
        assert (len(sent) - began) * DT == pytest.approx(0.5, abs=0.1)
    else:
        assert not g.stopped and len(sent) == 199


@pytest.mark.parametrize("compiled", [False, True])
def test_the_report_counts_each_command_the_step_bound_cut(compiled):
    """shoulder_pan (no tilt) asked 0.095 rad away, max_step 0.01 rad a tick, speed, acceleration
    and jerk out of the way (3 rad/s x 0.01 s = 0.03; a speed of 1 rad/s reached in one tick,
    100 rad/s^2, is within max_accel dt = 10 rad/s and max_jerk dt = 1e5 rad/s^2): commands 0.01,
    0.02, ..., 0.09 (nine cut), then 0.095 and 0.095 (not cut). The report: step 9, accel 9 (a
    command's acceleration that is not the one landing on the goal is flagged, as on every
    command a step cut short), nothing else."""
    g, q = running(compiled, ramp=0.0, max_step=0.01, max_speed=3.0, max_accel=1000.0, max_jerk=1e7)
    target = q + np.array([0.095, 0, 0, 0, 0, 0])
    sent = []
    for _ in range(11):
        cmd, send, mode = tick(g, target, q)
        sent.append(cmd[0] - Q_HOME[0])
        q = cmd
    np.testing.assert_allclose(sent, [0.01 * k for k in range(1, 10)] + [0.095, 0.095], atol=1e-12)
    assert g.bounded == {"envelope": 0, "step": 9, "accel": 9, "tilt": 0} and g.mode_ == 1.0


@pytest.mark.parametrize("bias", [0.05, 0.1, 0.2])
@pytest.mark.parametrize("joint", [3, 4, 5])
def test_a_joint_bias_is_a_path_fault_on_the_first_sample_it_shows_in(joint, bias):
    """The arm reaches each command a tick later; the reading carries the bias. The arm is then
    where no command put it: bias - 0 outside the span of the recent commands > path_tolerance."""
    g, q = running()
    target = q.copy()
    off = np.zeros(6)
    for k in range(40):
        if k == 20:
            off[joint] = bias
        cmd, send, mode = tick(g, target, q + off)
        if g.stopped:
            break
        q = cmd
    assert k == 20 and send == 0.0
    assert f"{safety_gate.JOINT[joint]} measured {bias:.3f} rad outside the commands" in g.message


@pytest.mark.parametrize("joint", [3, 4])
def test_a_bias_toward_zero_right_after_the_start_is_a_path_fault_too(joint):
    """On the first tick after the start, before path_lag s of commands exist, a reading 0.05 rad
    off toward 0 rad (wrist_1 and wrist_2 sit at -pi/2): outside the commands sent, a fault. The
    history holds only the commands sent: empty places counted as commands at 0 rad would let
    such a bias through for the first path_lag."""
    g, q = running()
    off = np.zeros(6)
    off[joint] = 0.05
    cmd, send, mode = tick(g, q, q + off)
    assert g.stopped and send == 0.0
    assert f"{safety_gate.JOINT[joint]} measured 0.050 rad outside the commands" in g.message


def test_a_non_finite_goal_inside_the_bound_resends_the_last_command():
    """The bound itself, given a NaN goal (its callers hold before that): the last command again,
    finite, and the gate's state unpoisoned."""
    g, q = running()
    before = g.last.copy()
    out = g._toward(np.array([NAN, 0, 0, 0, 0, 0]), g.max_speed, g._now(), balancing=True)
    np.testing.assert_array_equal(out, before)
    assert np.all(np.isfinite(g.last)) and np.all(np.isfinite(g.v))


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("age, fault", [(0.0, True), (0.08, False)])
def test_the_path_window_ends_where_the_sample_was_taken(compiled, age, fault):
    """A command moving shoulder_pan at 0.5 rad/s (0.005 rad a tick from tick 1); a healthy arm
    whose reading shows the command of 25 ticks (0.25 s) ago, home until then. Arrived at once
    (age 0), the window is the last 0.15 s and the command before it: 16 ticks back, 0.005 (k - 16)
    rad above home at tick k, so the reading at home leaves it by more than path_tolerance 0.03
    first at k = 23, by 0.035 rad: a fault. The same readings 0.08 s old (fresh: under
    joint_timeout 0.1 - hold_margin 0.015) are checked against the window ending at the sample,
    24 ticks back: at most 0.005 rad outside it, no fault."""
    g, q = running(compiled, ramp=0.0, max_deviation=1.0, max_tilt=math.pi, max_centre_shift=10.0)
    sent = [q.copy()]
    for k in range(1, 60):
        target = Q_HOME + np.array([0.005 * k, 0, 0, 0, 0, 0])
        cmd, send, mode = tick(g, target, sent[max(0, len(sent) - 25)], joint_age=age)
        if g.stopped:
            break
        sent.append(cmd)
    assert np.diff(np.array(sent)[-20:, 0]) == pytest.approx(0.005)  # the command kept its 0.5 rad/s
    if fault:
        assert g.stopped and "shoulder_pan measured 0.035 rad outside the commands of the 0.15 s before" in g.message
        assert len(sent) == 23
    else:
        assert not g.stopped and len(sent) == 60


@pytest.mark.parametrize("lag, fault", [(16, False), (20, True)])
def test_an_arm_on_its_way_from_the_command_before_the_window_is_no_path_fault(lag, fault):
    """shoulder_pan commanded at 1 rad/s (0.01 rad a tick, inside the 0.015 step bound); a reading
    `lag` ticks behind its command, arrived at once. The window holds the last path_lag = 0.15 s
    (15 ticks) and the command before it: lagging 16 ticks the arm is on that command, 0 outside,
    no fault; lagging 20 it is 4 ticks = 0.04 rad below the window, past path_tolerance 0.03."""
    g, q = running(ramp=0.0, max_deviation=1.0, max_tilt=math.pi, max_centre_shift=10.0, max_accel=1e6, max_jerk=1e9)
    sent = [q.copy()]
    for k in range(1, 45):
        target = Q_HOME + np.array([0.01 * k, 0, 0, 0, 0, 0])
        tick(g, target, sent[max(0, len(sent) - lag)])
        if g.stopped:
            break
        sent.append(g.last.copy())
    assert np.diff(np.array(sent)[:, 0]) == pytest.approx(0.01)  # the command moved at 1 rad/s throughout
    assert bool(g.stopped) == fault
    if fault:
        assert "shoulder_pan measured 0.040 rad outside the commands" in g.message


def test_a_reading_within_the_path_tolerance_is_no_fault():
    g, q = running()
    off = np.array([0, 0, 0, 0.02, 0, 0])  # 0.02 < path_tolerance 0.03
    for _ in range(100):
        cmd, send, mode = tick(g, Q_HOME, q + off)
        q = cmd
    assert not g.stopped and mode == 1.0


def test_a_drift_makes_the_command_run_away_and_is_caught_at_the_path_tolerance():
    """A reading drifting at 0.05 rad/s: the controller (target = measured + a correction) runs
    the command after it. The fault comes when the drift has reached path_tolerance (0.03 rad,
    0.6 s) and not before; the tilt never passed max_tilt."""
    g, q = running()
    sent = []
    for k in range(200):
        drift = np.array([0, 0, 0, 0.05 * k * DT, 0, 0])
        measured = q + drift
        cmd, send, mode = tick(g, measured, measured)  # the controller: measured + 0
        if not send:
            break
        sent.append(cmd)
        q = cmd
    assert g.stopped and "outside the commands" in g.message
    assert k * DT == pytest.approx(0.03 / 0.05, abs=0.05)
    assert max(tilt_of(c) for c in sent) < 0.2


def ticks_until_stopped_on_a_frozen_arm(g, q, n: int) -> int:
    """Tick with wrist_1's target swinging 0.02 rad at 1 Hz while the arm reads q throughout; the
    tick at which the gate stopped (or the last)."""
    for k in range(n):
        tick(g, Q_HOME + np.array([0, 0, 0, 0.02 * math.sin(2 * math.pi * k * DT), 0, 0]), q)
        if g.stopped:
            break
    return k


def test_a_frozen_arm_is_a_stall_fault_after_stall_s():
    """Commands moving 0.02 rad over 0.4 s while the measured arm stays still: the stall check
    (span > stall_motion 0.002, moved < a fifth of it) trips once the window holds stall_s."""
    g, q = running(ramp=0.0, path_tolerance=1.0)
    k = ticks_until_stopped_on_a_frozen_arm(g, q, 100)
    assert g.stopped and "wrist_1 commanded over" in g.message and "moved 0.0000 rad" in g.message
    assert 0.5 - 3 * DT <= k * DT <= 0.5 + 2 * DT  # the window's history began 2 ticks before k = 0


@pytest.mark.parametrize("compiled", [False, True])
def test_a_frozen_arm_at_balancing_motion_without_status_topics_faults_within_stall_s(compiled):
    """Balancing commands move millimetres (wrist_1 +-3 mrad at 1.3 Hz, the span the hold shows
    under camera noise), the driver publishes no status (NaN): the arm, frozen from t = 0.3 s,
    faults by the stall check within stall_s + 0.1 s of freezing. The same commands followed by
    a healthy arm (one tick behind) run 10 s without a fault."""
    nan = (NAN, NAN, NAN)
    g, q = running(compiled, ramp=0.0)
    frozen_at, k_fault, measured = 30, None, q.copy()
    for k in range(300):
        cmd, _, _ = tick(g, Q_HOME + np.array([0, 0, 0, 0.003 * math.sin(2 * math.pi * 1.3 * k * DT), 0, 0]),
                         measured, status=nan)
        if g.stopped:
            k_fault = k
            break
        if k < frozen_at:
            measured = cmd
    assert k_fault is not None and "wrist_1 commanded over" in g.message and "the arm is not following" in g.message
    assert (k_fault - frozen_at) * DT <= 0.5 + 0.1
    g, q = running(compiled, ramp=0.0)
    measured = q.copy()
    for k in range(1000):
        measured = tick(g, Q_HOME + np.array([0, 0, 0, 0.003 * math.sin(2 * math.pi * 1.3 * k * DT), 0, 0]), measured,
                        status=nan)[0]
    assert not g.stopped


def test_a_protective_stop_sends_nothing_then_resumes_from_the_measured_pose(caplog):
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    g, q = running()
    stop = (7.0, 3.0, 0.0)
    for _ in range(20):
        cmd, send, mode = tick(g, q + 0.01, q, status=stop)
        assert send == 0.0 and mode == 2.0
    assert "hold: the arm reports safety mode PROTECTIVE_STOP, the robot program is not running" in caplog.text
    settled = q + np.array([0, 0, 0, 0.004, 0, 0])  # settled 4 mrad while stopped, within resume_tolerance 5 mrad
    cmd, send, mode = tick(g, q, settled)
    assert send == 1.0 and mode == 2.0
    np.testing.assert_array_equal(cmd, settled)  # from where the arm is, not where it was told
    assert "resuming from the measured pose" in caplog.text


@pytest.mark.parametrize("joint, moved", [(0, 0.1), (3, 0.1), (5, 0.006), (0, 0.3)])
def test_after_a_stop_an_arm_moved_past_the_resume_tolerance_refuses(joint, moved):
    """Pushed while stopped (freedrive, a collision): 6 mrad on wrist_3 to 0.3 rad on the base,
    past resume_tolerance 5 mrad: refused, with the joint and how far it moved."""
    g, q = running()
    tick(g, q, q, status=(7.0, 5.0, 1.0))  # safeguard stop
    pushed = q.copy()
    pushed[joint] += moved
    cmd, send, mode = tick(g, q, pushed)
    assert (send, mode) == (0.0, 5.0) and g.stopped
    name = safety_gate.JOINT[joint]
    assert "refusing to resume" in g.message and f"{name} moved +{moved:.3f} rad" in g.message


def test_after_a_stop_a_plate_tilted_past_max_tilt_refuses_even_within_the_tolerance():
    g, q = running(resume_tolerance=1.0)
    tick(g, q, q, status=(7.0, 5.0, 1.0))
    pushed = q + np.array([0, 0, 0, 0.24, 0, 0])  # wrist_1 0.24 rad: the plate at 13.8 deg, past 11.5
    tick(g, q, pushed)
    assert g.stopped and "the plate is tilted 13.8 deg (max_tilt 11.5 deg)" in g.message


def test_with_approach_an_arm_moved_while_stopped_goes_home_first(caplog):
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    g, q = running(approach=True)
    tick(g, q, q, status=(7.0, 5.0, 1.0))
    pushed = q + np.array([0, 0, 0, 0.1, 0, 0])
    cmd, send, mode = tick(g, q, pushed)
    assert (send, mode) == (1.0, 3.0) and not g.stopped  # approaching home, from the measured pose
    np.testing.assert_array_equal(cmd, pushed)
    assert "approaching home first" in caplog.text
    for _ in range(300):
        cmd, send, mode = tick(g, q, cmd)
    assert mode == 1.0 and np.abs(cmd - Q_HOME).max() < 1e-9  # home, then balancing again


def test_an_arm_not_running_normally_refuses_to_start():
    g = gate()
    cmd, send, mode = tick(g, Q_HOME, Q_HOME, status=(5.0, 1.0, 1.0))  # robot mode IDLE
    assert (send, mode) == (0.0, 5.0) and "robot mode IDLE" in g.message


def test_nothing_is_sent_before_the_link_and_a_link_that_never_comes_refuses(caplog):
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    g = gate(link_timeout=0.5)
    q = np.array(Q_HOME)
    sends = [tick(g, q, q, link=0.0)[1] for _ in range(60)]
    assert set(sends) == {0.0} and g.stopped and "no reader of the command topic matched in 0.5 s" in g.message
    assert caplog.text.count("waiting for the driver to match the command topic") == 1  # one a second
    g = gate()
    assert tick(g, q, q, link=0.0)[1] == 0.0
    cmd, send, _ = tick(g, q + 0.1, q)
    assert send == 1.0 and np.array_equal(cmd, q)  # the first command, once linked: the measured pose


def test_a_pose_outside_the_joint_limits_refuses_even_with_approach():
    q = np.array(Q_HOME)
    q[2] = 3.2  # the elbow past pi
    g = gate(approach=True)
    cmd, send, mode = tick(g, q, q)
    assert (send, mode) == (0.0, 5.0) and "elbow is at +3.200 rad, outside its limits +-3.142" in g.message


def upside_down_approach(**params):
    g = gate(approach=True, **params)
    q = Q_HOME * np.array([1, 1, 1, 1, -1, 1])
    tick(g, q, q)
    assert g.mode_ == 3.0
    return g, q


def test_ctrl_c_while_approaching_levels_at_home():
    """approach_speed 1.5 rad/s: the approach takes 1.875 pi / 1.5 = 3.9 s; stopped at 2 s,
    wrist_2 is about half way, and the exit levels it home (T = 1.875 d / 0.25 > 8 s, so at up
    to exit_speed: 8 s if 1.875 d / 8 <= 1.5)."""
    g, q = upside_down_approach(approach_speed=1.5, exit_speed=1.5)
    for c, _, _ in follow(g, Q_HOME, q, 200):
        q = c
    g.finish()
    assert g.finishing
    n = 0
    while g.finishing and n < 2000:
        q = tick(g, Q_HOME, q)[0]
        n += 1
    np.testing.assert_allclose(q, Q_HOME, atol=1e-9)
    assert n * DT <= 8.0 + 2 * DT


def test_an_exit_that_cannot_level_within_exit_limit_holds_where_it_is(caplog):
    caplog.set_level(logging.WARNING, logger="plateflow.safety")
    g, q = upside_down_approach()  # wrist_2 pi from home: 1.875 pi / 0.5 = 11.8 s at exit_speed > 8 s
    q = tick(g, Q_HOME, q)[0]
    g.finish()
    assert "levelling would take 11.8 s at exit_speed 0.5 rad/s, more than exit_limit 8 s: holding" in caplog.text
    cmd, send, mode = tick(g, Q_HOME, q)
    assert (send, mode) == (1.0, 4.0) and not g.finishing
    np.testing.assert_array_equal(cmd, q)


def test_finish_then_stale_joints_holds_the_last_command_and_ends():
    g, q = running()
    q = follow(g, q + 0.02, q, 50)[-1][0]
    g.finish()
    moved = tick(g, q, q)[0]
    cmd, send, mode = tick(g, q, moved, joint_age=1.0)
    assert (send, mode) == (1.0, 4.0) and not g.finishing
    np.testing.assert_array_equal(cmd, moved)


def test_speed_is_bounded_on_the_actual_send_times(monkeypatch):
    """At 30 Hz (period 33.3 ms) commands sent every 28 ms: the step bound is max_speed, less
    the default 5 % margin, times the time since the last send (0.95 * 1.5 * 0.028 = 0.0399
    rad), not times the period (0.05); each command's interval is those 28 ms."""
    clock = [100.0]
    monkeypatch.setattr(safety_gate.time, "monotonic", lambda: clock[0])
    g = make_block("safety_gate", "gate", 1 / 30, settle=0.0, ramp=0.0, max_tilt=math.pi, max_centre_shift=10.0, max_accel=1e6, max_jerk=1e9,
                   path_tolerance=10.0, stall_motion=10.0)
    q = np.array(Q_HOME)
    cmds = []
    intervals = []
    for k in range(12):
        cmd, send, mode, _, interval = g.output(Q_HOME + 0.4, q, 0.0, 0.0, *NORMAL, 1.0)
        cmds.append(cmd.copy())
        intervals.append(interval)
        q = cmd
        clock[0] += 0.028
    steps = np.abs(np.diff(cmds, axis=0)).max(axis=1)
    np.testing.assert_allclose(steps[2:8], 0.95 * 1.5 * 0.028, rtol=1e-9)
    np.testing.assert_allclose(intervals[1:], 0.028, rtol=1e-9)


@pytest.mark.parametrize("path", ["hold level", "approach", "exit"])
def test_the_paths_home_are_bounded_on_the_actual_send_times(monkeypatch, path):
    """At 30 Hz (period 33.3 ms) commands sent every 45 ms (late ticks), margin 0: on each path
    home (the hold's levelling, the approach, the exit's levelling) a step is at most
    approach_speed times the time since the last send, 0.25 * 0.045 = 0.01125 rad, and at the
    path's peak it is that (on the tick period it would be held to 0.25 / 30 = 0.0083 rad)."""
    clock = [100.0]
    monkeypatch.setattr(safety_gate.time, "monotonic", lambda: clock[0])
    params = dict(settle=0.0, ramp=0.0, margin=0.0, max_centre_shift=10.0, path_tolerance=10.0, stall_motion=10.0)
    if path == "hold level":
        g = make_block("safety_gate", "gate", 1 / 30, hold="level", **params)
        q, want, ball_age = Q_HOME + np.array([0, 0, 0, 0.04, 0, 0]), None, 1.0  # no ball: hold, level
    elif path == "approach":
        g = make_block("safety_gate", "gate", 1 / 30, approach=True, **params)
        q, want, ball_age = Q_HOME * np.array([1, 1, 1, 1, -1, 1]), None, 0.0
    else:
        g = make_block("safety_gate", "gate", 1 / 30, **params)
        q, want, ball_age = np.array(Q_HOME), Q_HOME + np.array([0.3, 0, 0, 0, 0, 0]), 0.0
    cmds = []
    for k in range(700):  # the approach turns wrist_2 by pi: 1.875 pi / 0.25 = 23.6 s
        if path == "exit" and k == 60:
            g.finish()
        if path == "exit" and k > 60 and not g.finishing:
            break
        cmd, send, mode, _, interval = g.output(want if want is not None else q, q, 0.0, ball_age, *NORMAL, 1.0)
        if path == "exit" and k >= 60 or path != "exit":
            cmds.append(cmd.copy())
        q = cmd
        clock[0] += 0.045
    steps = np.abs(np.diff(cmds, axis=0)).max(axis=1)
    assert steps.max() <= 0.25 * 0.045 + 1e-12 and steps.max() > 0.98 * 0.25 * 0.045
    np.testing.assert_allclose(q, Q_HOME, atol=1e-9)  # and home at the end


def test_jerk_bounds_how_fast_the_acceleration_builds():
    """max_jerk 100 rad/s^3 at dt 0.01: the acceleration rises by at most J dt = 1 rad/s^2 a
    tick, so from rest it is 1, 2, 3, ... rad/s^2 until max_accel, and the command's third
    difference over dt^3 stays within J."""
    g, q = running(ramp=0.0, max_jerk=100.0, max_tilt=math.pi, max_centre_shift=10.0)
    cmds = [q, q]  # at rest
    for c, _, _ in follow(g, Q_HOME + 0.3, q, 60):
        cmds.append(c)
    c = np.array(cmds)[:, 1]
    jerk = np.diff(c, 3) / DT ** 3
    accel = np.diff(c, 2) / DT ** 2
    assert np.abs(jerk).max() <= 100.0 * (1 + 1e-9) and np.abs(accel).max() <= 16.0 * (1 + 1e-9)
    np.testing.assert_allclose(accel[:5], [1, 2, 3, 4, 5], rtol=1e-9)  # J dt per tick, from rest


# --- the sources: stamps and ball outliers --------------------------------------------------
def joint_msg(q, stamp):
    from plateflow.blocks.control.kinematics import UR_JOINTS

    sec = int(stamp)
    return SimpleNamespace(name=list(UR_JOINTS), position=list(q), velocity=[0.0] * 6,
                           header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=int((stamp - sec) * 1e9))))


def test_a_joint_state_stamped_in_the_future_is_rejected_and_poisons_nothing():
    src = make_block("ros2_joint_states", "joints", 0.002)
    now = time.time()
    q = np.array(Q_HOME)
    assert not isinstance(src._parse(joint_msg(q, now - 0.004), 1.0), str)
    ahead = q + np.array([0, 0, 0, 0.2, 0, 0])
    why = src._parse(joint_msg(ahead, now + 1000.0), 1.002)
    assert isinstance(why, str) and "s ahead of this machine's clock (stamp_tolerance 0.1 s)" in why
    got = src._parse(joint_msg(q, now - 0.002), 1.004)  # the next good one: judged against the last good one
    assert not isinstance(got, str)
    np.testing.assert_array_equal(got[0], q)
    back = src._parse(joint_msg(q, now - 0.003), 1.006)
    assert isinstance(back, str) and "not increasing" in back


def ball_msg(x, y, stamp, frame="plate") -> bytes:
    """A PointStamped as the tracker's DDS writer sends it (CDR)."""
    from plateflow.blocks.ros2.messages import message

    sec = int(stamp)
    header = message("std_msgs/msg/Header")(stamp=message("builtin_interfaces/msg/Time")(
        sec=sec, nanosec=int((stamp - sec) * 1e9)), frame_id=frame)
    return message("geometry_msgs/msg/PointStamped")(header=header, point=message("geometry_msgs/msg/Point")(
        x=x, y=y, z=0.0)).serialize(use_version_2=False)


def test_ball_samples_off_the_plate_or_too_fast_are_rejected(monkeypatch):
    from plateflow.blocks.ros2 import ball, dds
    from plateflow.blocks.ros2.fastmsg import Decoder
    from plateflow.blocks.ros2.messages import message

    src = make_block("ros2_ball", "ball", 1 / 30)
    src._decode = Decoder(ball.MSG, message(ball.MSG))
    now = time.time()
    feed = []
    monkeypatch.setattr(dds, "take_raw", lambda block, reader, n=16: feed)
    src._arrivals.last = time.monotonic()
    samples = [ball_msg(0.01, 0.02, now - 0.1), ball_msg(5.0, 0.0, now - 0.066),  # off the plate
               ball_msg(1e300, 0.0, now - 0.05), ball_msg(0.10, 0.02, now - 0.033),  # 90 mm in 67 ms: 1.35 m/s
               ball_msg(0.10, 0.16, now - 0.02)]  # 140 mm in 13 ms: 10.8 m/s
    seen = []
    for m in samples:
        feed[:] = [m]
        seen.append(src.output()[0].copy())
    assert src.count == 2 and src.rejected == 3
    np.testing.assert_array_equal(seen[-1], [0.10, 0.02])
    assert ball.BallSource.param("plate_size").default == 0.30


@pytest.mark.parametrize("limit, T, atol", [(1.5, 1.5, 3e-3), (1.875 * 0.3 / 0.5, 1.875 * 0.3 / 0.5, 6e-3),
                                             (8.0, 1.875 * 0.3 / 0.25, 1e-3)])
def test_an_exit_that_approach_speed_would_overrun_takes_exactly_exit_limit(limit, T, atol):
    """Finished 0.5 s into the run, 0.3 rad from home on shoulder_pan (no tilt; the centre's bound
    opened: the turn carries the plate 15 cm). At approach_speed 0.25 rad/s the levelling takes
    1.875 * 0.3 / 0.25 = 2.25 s; at exit_speed 0.5 rad/s it could take 1.125 s. With exit_limit
    1.5 s it takes exactly 1.5 s (peak speed 1.875 * 0.3 / 1.5 = 0.375 rad/s), not the 1.125 s
    exit_speed could; with exit_limit 1.125 s, exactly that (exit_speed, on its edge); with the
    default 8 s, the approach_speed's 2.25 s, longer than the run before it. Each on the
    closed-form path s(tau) over its own T (the faster ones trail the moving goal by a few mm:
    the command brakes onto each point at max_accel)."""
    g, q = running(ramp=0.0, max_centre_shift=10.0, exit_limit=limit)
    for c, _, _ in follow(g, Q_HOME + np.array([0.3, 0, 0, 0, 0, 0]), q, 48):
        q = c
    start = q.copy()
    g.finish()
    cmds = []
    while g.finishing and len(cmds) < 1000:
        q = tick(g, Q_HOME, q)[0]
        cmds.append(q[0])
    tau = np.clip(np.arange(len(cmds)) * DT / T, 0, 1)
    path = start[0] + (tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)) * (Q_HOME[0] - start[0])
    np.testing.assert_allclose(cmds, path, atol=atol)  # T 1.125 s in place of 1.5 s would be 47 mm off
    assert abs(len(cmds) - 1 - round(T / DT)) <= 3 and cmds[-1] == pytest.approx(Q_HOME[0], abs=1e-9)
    assert np.abs(np.diff(cmds)).max() / DT <= 1.875 * 0.3 / T + 1e-9  # the path's own peak speed


def test_finishing_at_home_ends_on_the_next_tick_and_nothing_was_cut():
    g, q = running()
    assert g.traffic() == {}  # a fresh run: no bound has cut a command
    g.finish()
    assert g.finishing
    cmd, send, mode = tick(g, q, q)
    assert (send, mode) == (1.0, 4.0) and not g.finishing  # T = 0: at home already
    np.testing.assert_array_equal(cmd, Q_HOME)


def test_a_protective_stop_while_approaching_keeps_the_approach_mode_and_sends_nothing():
    g, q = upside_down_approach()
    q = tick(g, Q_HOME, q)[0]
    cmd, send, mode = tick(g, Q_HOME, q, status=(7.0, 3.0, 0.0))
    assert (send, mode) == (0.0, 3.0)
    cmd, send, mode = tick(g, Q_HOME, q)  # normal again, the arm where it was: the approach goes on
    assert send == 1.0 and mode == 3.0


def test_a_stall_window_as_long_as_the_history_allows_still_faults():
    """stall_s at its upper bound (HISTORY_S, 2 s): the command history holds a whole window, so a
    frozen arm is still a fault, after 2 s and not before."""
    g, q = running(ramp=0.0, path_tolerance=1.0, stall_s=safety_gate.HISTORY_S)
    k = ticks_until_stopped_on_a_frozen_arm(g, q, 400)
    assert g.stopped and "commanded over" in g.message
    assert safety_gate.HISTORY_S - 3 * DT <= k * DT <= safety_gate.HISTORY_S + 2 * DT


def test_an_exit_the_limiter_lags_behind_ends_only_at_home():
    """max_accel 0.5 rad/s^2 against a 0.56 s path home that asks for 5.5 rad/s^2: the command
    trails the path, and the levelling goes on until the command is home, past the path's end."""
    g, q = running(ramp=0.0, max_accel=0.5, approach_speed=1.0, max_centre_shift=10.0)
    for c, _, _ in follow(g, Q_HOME + np.array([0.3, 0, 0, 0, 0, 0]), q, 300):
        q = c
    g.finish()
    n = 0
    while g.finishing and n < 2000:
        q = tick(g, Q_HOME, q)[0]
        n += 1
    assert n * DT > 1.875 * 0.3 / 1.0 + 0.2  # well past the path's own end
    np.testing.assert_allclose(q, Q_HOME, atol=1e-9)
