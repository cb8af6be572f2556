"""The compiled controller graph against docs/pipeline.md fused by hand, and its run-time safe behaviour."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONTROLLER, POSE_CONTROLLER, Q_HOME, make_block
from handfused import HandFused

import plateflow


def hand_for(graph):
    p = graph.params
    return HandFused(graph.dt, p["kp"], p["ki"], p["kd"], p["i_max"], p["u_max"], p["clip.limit"], p["lowpass.tau"],
                     rcond=p["ik.rcond"])


def test_graph_equals_hand_fused_over_random_ticks():
    # gains and limits chosen so that the integrator clamp, the tilt clip and the joint clip all act
    g = plateflow.load_graph(CONTROLLER, {"kp": 3.0, "ki": 2.0, "i_max": 0.02, "u_max": 0.1, "clip.limit": 0.03})
    hand = hand_for(g)
    rng = np.random.default_rng(7)
    worst, clamped, clipped_u, clipped_dq = 0.0, 0, 0, 0
    X = np.zeros(4)
    for k in range(1500):
        X = 0.9 * X + rng.normal(0, [0.03, 0.03, 0.1, 0.1])  # a wandering ball, with long excursions
        r = rng.normal(0, 0.02, 4) if k % 50 < 25 else np.zeros(4)
        q = Q_HOME + rng.normal(0, 0.15, 6)
        out = g.step({"X": X, "r": r, "q": q})["q_target"]
        ref = hand.step(X, r, q)
        worst = max(worst, np.abs(out - ref).max())
        clamped += abs(g.blocks["pid_x"].I) == 0.02
        clipped_u += abs(g.read("pid_x.u")) == 0.1
        clipped_dq += np.any(np.abs(g.read("clip.y")) == 0.03)
    assert worst <= 1e-12
    assert clamped > 50 and clipped_u > 50 and clipped_dq > 50  # every limit was exercised


def test_no_hidden_delay_first_tick_reacts():
    g = plateflow.load_graph(CONTROLLER)
    out = g.step({"X": np.array([0.1, 0, 0, 0]), "q": Q_HOME})["q_target"]
    assert np.abs(out - Q_HOME).max() > 1e-4  # a tilt is commanded on the very tick the error appears


def test_reset_restores_initial_behaviour():
    g = plateflow.load_graph(CONTROLLER)
    inputs = {"X": np.array([0.05, -0.02, 0.1, 0.0]), "q": Q_HOME}
    first = g.step(inputs)["q_target"].copy()
    for _ in range(10):
        g.step(inputs)
    g.reset()
    np.testing.assert_array_equal(g.step(inputs)["q_target"], first)


def test_missing_input_holds_last_value():
    g = plateflow.load_graph(CONTROLLER)
    h = hand_for(g)
    X = np.array([0.05, 0.01, 0.0, 0.0])
    q = Q_HOME + 0.01
    g.step({"X": X, "q": q})
    h.step(X, np.zeros(4), q)
    out = g.step({})["q_target"]  # nothing new: X, r and q hold
    np.testing.assert_allclose(out, h.step(X, np.zeros(4), q), atol=1e-12)


@pytest.mark.parametrize("bad", [np.array([np.nan, 0.0, 0.0, 0.0]), np.array([np.inf, 0.0, 0.0, 0.0]),
                                 np.array([0.0, -np.inf, 0.0, 0.0]), np.array([np.inf, -np.inf, 0.0, 0.0]),
                                 [0.0, 0.0, np.nan, 0.0], np.array([0.0, 0.0, 0.0, np.nan], np.float32)])
def test_non_finite_input_is_rejected_and_held(bad):
    g = plateflow.load_graph(CONTROLLER)
    h = hand_for(g)
    X = np.array([0.05, 0.01, 0.0, 0.0])
    g.step({"X": X, "q": Q_HOME})
    h.step(X, np.zeros(4), Q_HOME)
    out = g.step({"X": bad, "q": Q_HOME})["q_target"]
    assert np.all(np.isfinite(out)) and g.rejected["X"] == 1
    np.testing.assert_allclose(out, h.step(X, np.zeros(4), Q_HOME), atol=1e-12)  # as if X had held
    assert np.isfinite(g.blocks["pid_x"].I)


def test_wrong_shape_input_raises_value_error():
    g = plateflow.load_graph(CONTROLLER)
    with pytest.raises(ValueError, match=r"input X: shape \[3\], expected \[4\]"):
        g.step({"X": [0.0, 0.0, 0.0]})
    with pytest.raises(KeyError, match="not an input"):
        g.step({"Y": 1.0})


def test_resolved_parameters_and_overrides():
    g = plateflow.load_graph(CONTROLLER, {"kp": 2.5, "pid_y.kd": 0.9})
    assert g.params["kp"] == 2.5 and g.params["pid_x.kp"] == 2.5 and g.params["pid_y.kp"] == 2.5
    assert g.params["pid_y.kd"] == 0.9 and g.params["pid_x.kd"] == g.params["kd"]
    assert g.blocks["pid_y"].kd == 0.9


def test_every_inside_a_subsystem_run_at_another_rate_sets_its_blocks_period(write_graph):
    """sub.yaml at 100 Hz holds a low-pass with every: 2 (50 Hz in its own file); included with
    rate: 50 into a 200 Hz graph, the subsystem runs at 50 Hz and the low-pass at 25 Hz: every
    8 base ticks, dt = 0.04 s, a = 1 - exp(-0.04 / 0.1); its step response at its ticks is
    1 - (1 - a)^k, held between them."""
    import math

    from plateflow.graph import load_graph

    write_graph("name: sub\nrate: 100\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\nblocks:\n"
                "  lp: {type: lowpass, n: 0, tau: 0.1, every: 2}\nconnections: [u -> lp.u, lp.y -> y]\n", "sub.yaml")
    top = write_graph("name: top\nrate: 200\ninputs: {u: {unit: m}}\noutputs: {y: {unit: m}}\nblocks:\n"
                      "  s: {include: sub.yaml, rate: 50}\nconnections: [u -> s.u, s.y -> y]\n", "top.yaml")
    g = load_graph(top)
    assert g.sched.every["s.lp"] == 8 and g.blocks["s.lp"].dt == pytest.approx(0.04)
    set_u, read_y = g.input_setter("u"), g.reader("y")
    a = 1 - math.exp(-0.04 / 0.1)
    ys = []
    for k in range(40):
        set_u(1.0)
        g.step()
        ys.append(read_y())
    want = [1 - (1 - a) ** (k // 8 + 1) for k in range(40)]
    assert ys == pytest.approx(want, rel=1e-12)


# --- the plate-pose controller (graphs/ball_on_plate_pose.yaml, docs/pipeline.md stage 5b) ------

def pose_hand_for(graph):
    p = graph.params
    return HandFused(graph.dt, p["kp"], p["ki"], p["kd"], p["i_max"], p["u_max"], p["clip.limit"], p["lowpass.tau"],
                     pose=True, q_home=Q_HOME)


@pytest.mark.parametrize("compiled", [False, True])
def test_pose_graph_equals_hand_fused_with_a_finite_difference_jacobian(compiled):
    """The pose controller against the hand-fused pipeline whose stage 5b solves a Jacobian made
    by central differences of the forward kinematics: the same targets to the differences'
    error, with the integrator clamp, the tilt clip and the step's scaling all acting."""
    g = plateflow.load_graph(POSE_CONTROLLER, {"kp": 3.0, "ki": 2.0, "i_max": 0.02, "u_max": 0.1, "clip.limit": 0.03},
                             compiled=compiled)
    hand = pose_hand_for(g)
    rng = np.random.default_rng(11)
    worst, scaled = 0.0, 0
    X = np.zeros(4)
    for k in range(300):
        X = 0.9 * X + rng.normal(0, [0.03, 0.03, 0.1, 0.1])
        r = rng.normal(0, 0.02, 4) if k % 50 < 25 else np.zeros(4)
        q = Q_HOME + rng.normal(0, 0.1, 6)
        out = g.step({"X": X, "r": r, "q": q})["q_target"]
        worst = max(worst, np.abs(out - hand.step(X, r, q)).max())
        scaled += np.isclose(np.abs(g.read("clip.y")).max(), 0.03, rtol=0, atol=1e-15)
    assert worst <= 1e-7
    assert scaled > 50  # the scaled step was exercised


def test_the_pose_step_turns_the_plate_by_the_residual_about_its_centre():
    """Steps of the IK from a pose off home (centre 2 cm away, plate tilted) toward a rotation
    goal: each step solves J dq = e exactly, and since the residual is taken from the measured
    pose each time (not summed), the steps are Newton's: the pose error falls quadratically,
    from 2 cm to under 1 mm in one step and to under 1 um in two."""
    kin = make_block("kinematics", "kin", 1 / 30)
    ik = make_block("plate_pose_ik", "ik", 1 / 30)
    q = Q_HOME + np.array([0.03, -0.02, 0.02, 0.01, -0.02, 0.01])
    R, _, _, p, J, p_home = kin.output(q)
    R_goal = pin.exp3(np.array([0.002, -0.003, 0.001])) @ R
    errors = []
    for _ in range(3):
        R, _, _, p, J, p_home = kin.output(q)
        d = pin.log3(R_goal @ R.T)
        errors.append(np.linalg.norm(np.concatenate((p_home - p, d))))
        dq = ik.output(d, J, p, p_home, q)
        np.testing.assert_allclose(J @ dq, np.concatenate((p_home - p, d)), atol=1e-12)  # the exact solve
        q = q + dq
    assert errors[0] > 0.02 and errors[1] < 1e-3 and errors[2] < 1e-6


def test_the_pose_ik_damps_at_the_wrist_singularity_and_is_exact_away_from_it():
    """Below sigma_min the step is J^T (J J^T + lambda^2 I)^-1 e with lambda^2 = (1 - (s6 /
    sigma_min)^2) damping^2 (computed here by numpy.linalg.solve, no SVD): finite and bounded at
    wrist_2 = 0; above it lambda = 0 and J dq = e."""
    kin = make_block("kinematics", "kin", 1 / 30)
    ik = make_block("plate_pose_ik", "ik", 1 / 30, sigma_min=0.05, damping=0.05)
    e_rot = np.array([0.01, 0.02, -0.01])
    for wrist_2, singular in ((0.0, True), (0.004, True), (np.pi / 2, False)):
        q = Q_HOME.copy()
        q[4] = wrist_2
        _, _, _, p, J, p_home = kin.output(q)
        e = np.concatenate((p_home - p, e_rot))
        s6 = np.linalg.svd(J, compute_uv=False)[-1]
        assert (s6 < 0.05) == singular
        lam2 = (1 - (s6 / 0.05) ** 2) * 0.05 ** 2 if singular else 0.0
        want = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
        dq = ik.output(e_rot, J, p, p_home, q)
        np.testing.assert_allclose(dq, want, atol=1e-10)
        assert np.all(np.isfinite(dq)) and np.abs(dq).max() < 1.0


def test_the_pose_ik_stops_a_joint_at_its_limit_margin_and_gives_zero_on_nan():
    kin = make_block("kinematics", "kin", 1 / 30)
    ik = make_block("plate_pose_ik", "ik", 1 / 30, margin=0.05)
    q = Q_HOME.copy()
    q[2] = np.pi - 0.06  # the elbow 0.01 rad inside its margin
    _, _, _, p, J, p_home = kin.output(q)
    free = ik.output(np.zeros(3), J, p + np.array([0.0, 0.0, 0.05]), p_home, q)  # asks the elbow to move
    assert free[2] <= 0.01 + 1e-15
    q[2] = np.pi - 0.01  # past the margin: not moved further out
    _, _, _, p, J, p_home = kin.output(q)
    dq = ik.output(np.zeros(3), J, p + np.array([0.0, 0.0, 0.05]), p_home, q)
    assert dq[2] <= 0.0
    assert not ik.output(np.array([np.nan, 0, 0]), J, p, p_home, q).any()


def test_the_compiled_pose_ik_solves_as_the_python_one():
    """The same LAPACK dgesdd (scipy's, which numba calls too) and the same loops: the same step
    to the bit, near the wrist singularity too; a replay in Python reproduces a compiled run."""
    from test_kernels import pair

    py, jit = pair("plate_pose_ik", 1 / 30)
    kin = make_block("kinematics", "kin", 1 / 30)
    rng = np.random.default_rng(5)
    for k in range(200):
        q = Q_HOME + rng.normal(0, 0.3, 6)
        if k % 10 == 0:
            q[4] = rng.normal(0, 0.02)  # near the wrist singularity: damped
        _, _, _, p, J, p_home = kin.output(q)
        d = rng.normal(0, 0.05, 3)
        np.testing.assert_array_equal(jit.output(d, J, p, p_home, q), py.output(d, J, p, p_home, q))  # to the bit
    J = np.full((6, 6), np.nan)
    assert not jit.output(np.zeros(3), J, p, p_home, q).any()
