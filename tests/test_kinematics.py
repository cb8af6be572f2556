"""The shipped URDF against the DH table, J_r and the IK against finite differences."""

import numpy as np
import pinocchio as pin
import pytest
from conftest import make_block

from plateflow.blocks.control.kinematics import Q_HOME, UR7E_URDF
from plateflow.blocks.models import urdf_from_dh
from plateflow.registry import block_class

# docs/pipeline.md's standard DH table, written out again here
D = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996]
A = [0, -0.425, -0.3922, 0, 0, 0]
ALPHA = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]


def dh_flange(q):
    T = np.eye(4)
    for th, d, a, al in zip(q, D, A, ALPHA):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    return T


def test_shipped_urdf_is_the_generated_one():
    with open(UR7E_URDF) as f:
        assert f.read() == urdf_from_dh.urdf()


@pytest.mark.parametrize("seed", range(5))
def test_urdf_flange_matches_dh_table(seed):
    q = np.random.default_rng(seed).uniform(-np.pi, np.pi, 6)
    model = pin.buildModelFromUrdf(UR7E_URDF)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    np.testing.assert_allclose(data.oMf[model.getFrameId("tool0")].homogeneous, dh_flange(q), atol=1e-12)


def test_home_plate_is_level_ball_side_up():
    kin = block_class("kinematics")("kin", 0.01)
    R, _, *_ = kin.output(np.array(Q_HOME))
    np.testing.assert_allclose(R, np.eye(3), atol=1e-12)  # so R_ref's default I is R_WP(q_home)
    T = dh_flange(Q_HOME)
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-12)  # flange normal up


def test_plate_offset_moves_along_flange_normal():
    kin = block_class("kinematics")("kin", 0.01, plate_offset=np.array([0.0, 0.0, 0.12]))
    kin.output(np.array(Q_HOME))
    p = kin.data.oMf[kin._fid].translation
    np.testing.assert_allclose(p, dh_flange(Q_HOME)[:3, 3] + [0, 0, 0.12], atol=1e-12)


def rot_fd_jacobian(kin, q, h=1e-6):
    """omega^W per joint rate by central differences: Log(R(q + h e_j) R(q - h e_j)^T) / 2h."""
    J = np.zeros((3, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        Rp, _, *_ = kin.output(q + e)
        Rm, _, *_ = kin.output(q - e)
        J[:, j] = pin.log3(Rp @ Rm.T) / (2 * h)
    return J


@pytest.mark.parametrize("seed", range(4))
def test_rotational_jacobian_matches_finite_differences(seed):
    kin = block_class("kinematics")("kin", 0.01)
    q = np.array(Q_HOME) + np.random.default_rng(seed).normal(0, 0.3, 6)
    _, J, *_ = kin.output(q)
    np.testing.assert_allclose(J, rot_fd_jacobian(kin, q), atol=1e-8)


def test_ik_step_makes_the_requested_rotation():
    kin = block_class("kinematics")("kin", 0.01)
    ik = make_block("wrist_ik", "ik", 0.01)
    q = np.array(Q_HOME) + np.array([0, 0, 0, 0.1, -0.2, 0.3])
    R0, J, *_ = kin.output(q)
    d = np.array([1e-4, -2e-4, 0.5e-4])
    dq = ik.output(d, J)
    assert np.all(dq[:3] == 0)
    R1, _, *_ = kin.output(q + dq)
    np.testing.assert_allclose(pin.log3(R1 @ R0.T), d, atol=1e-8)  # first order: error O(|d|^2)


def test_ik_with_a_free_shoulder_is_minimum_norm():
    kin = block_class("kinematics")("kin", 0.01)
    ik = make_block("wrist_ik", "ik", 0.01, locked=[1, 2])
    q = np.array(Q_HOME) + 0.1
    _, J, *_ = kin.output(q)
    d = np.array([0.01, 0.02, -0.01])
    dq = ik.output(d, J)
    free = [0, 3, 4, 5]
    np.testing.assert_allclose(dq[free], np.linalg.pinv(J[:, free]) @ d, atol=1e-12)
    assert dq[1] == dq[2] == 0


def test_singular_wrist_gives_a_finite_clipped_step():
    kin = block_class("kinematics")("kin", 0.01)
    ik = make_block("wrist_ik", "ik", 0.01)
    clip = block_class("clip")("clip", 0.01, n=6, limit=0.05)
    q = np.array(Q_HOME)
    q[4] = 0.0  # wrist_2 = 0: wrist_1 and wrist_3 axes line up
    _, J, *_ = kin.output(q)
    assert np.linalg.svd(J[:, 3:], compute_uv=False)[-1] < 1e-12
    for d in (np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.0, 1.0]), np.array([1e-3, 0, 0])):
        dq = clip.output(ik.output(d, J))
        assert np.all(np.isfinite(dq)) and np.all(np.abs(dq) <= 0.05)
    # near (not at) the singularity the step is large but finite before the clip
    q[4] = 1e-7
    _, J, *_ = kin.output(q)
    dq = ik.output(np.array([0.1, 0.2, 0.3]), J)
    assert np.all(np.isfinite(dq))


def test_ik_non_finite_residual_gives_zero_step():
    kin = block_class("kinematics")("kin", 0.01)
    _, J, *_ = kin.output(np.array(Q_HOME))
    dq = make_block("wrist_ik", "ik", 0.01).output(np.array([np.nan, 0, 0]), J)
    assert np.all(dq == 0)
