"""Plate pose (R_WP(q), the centre's position p(q)) and the plate frame's Jacobian from a URDF, in one pinocchio pass."""

from importlib import resources

import numpy as np
import pinocchio as pin

from plateflow.blocks.core import Block, Param, Port, register
from plateflow.blocks.models import urdf_from_dh

LWA = pin.LOCAL_WORLD_ALIGNED
UR7E_URDF = str(resources.files("plateflow.blocks.models") / "ur7e.urdf")
UR_JOINTS = tuple(f"{name}_joint" for name in urdf_from_dh.JOINTS)
# Home: upper arm at (0, -pi/2, pi/2), flange z up; the shipped plate frame is level there with
# R_WP(Q_HOME) = I, ball side up, and the wrist is far from its singularities (wrist_2 = pi/2).
Q_HOME = (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, 0.0)


def load_arm(urdf: str = UR7E_URDF, frame: str = "plate", flange: str = "tool0",
             plate_offset=None, plate_rpy=None) -> tuple[pin.Model, int]:
    """The pinocchio model and the plate frame id; the plate placement is optionally reset
    to (plate_offset m, plate_rpy rad) relative to the flange frame."""
    model = pin.buildModelFromUrdf(urdf)
    if not model.existFrame(frame):
        raise ValueError(f"frame {frame!r} is not in {urdf}")
    fid = model.getFrameId(frame)
    if plate_offset is not None or plate_rpy is not None:
        if not model.existFrame(flange):
            raise ValueError(f"frame {flange!r} is not in {urdf}")
        old = model.frames[fid].placement
        f = model.frames[model.getFrameId(flange)]
        rel = f.placement.inverse() * old
        rot = rel.rotation if plate_rpy is None else pin.rpy.rpyToMatrix(*np.asarray(plate_rpy, float))
        pos = rel.translation if plate_offset is None else np.asarray(plate_offset, float)
        frame_obj = model.frames[fid]
        frame_obj.placement = f.placement * pin.SE3(rot, pos)
        frame_obj.parentJoint = f.parentJoint
        model.frames[fid] = frame_obj
    if model.nq != 6:
        raise ValueError(f"{urdf} has {model.nq} joint coordinates, expected 6")
    return model, fid


@register("kinematics")
class Kinematics(Block):
    """R_WP(q) (orientation of {P} in {W}) and J_r(q), the angular rows of the plate frame's
    Jacobian in world-aligned axes (pinocchio LOCAL_WORLD_ALIGNED): omega^W = J_r qdot; and
    R_home = R_WP(q_home), the level reference of the rotation residual, for this plate mount.
    For the plate-pose IK: p(q), the plate centre O in {W} (m), J(q) = [J_p; J_r] the whole
    6 x 6 Jacobian (v_O, omega) = J qdot, and p_home = p(q_home).

    One computeFrameJacobian pass (the forward kinematics to the plate frame included) serves
    R_WP, p, J and J_r; R_home and p_home are computed once.
    """

    pure = True

    inputs = (Port("q", (6,), "rad", "joint angles, UR order"),)
    outputs = (
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
        Port("J_r", (3, 6), "1", "rotational Jacobian, world-aligned (rad/s per rad/s)"),
        Port("R_home", (3, 3), "1", "plate orientation at q_home: the level reference"),
        Port("p", (3,), "m", "plate centre position in {W}"),
        Port("J", (6, 6), "1", "plate frame Jacobian [J_p; J_r], world-aligned (m/rad; rad/rad)"),
        Port("p_home", (3,), "m", "plate centre position at q_home"),
    )
    feedthrough = {"R_WP": ("q",), "J_r": ("q",), "R_home": (), "p": ("q",), "J": ("q",), "p_home": ()}
    params = (
        Param("urdf", "str", UR7E_URDF, "URDF file of the arm"),
        Param("frame", "str", "plate", "frame of the plate centre"),
        Param("flange", "str", "tool0", "flange frame the plate is mounted on"),
        Param("plate_offset", "vector", [0.0, 0.0, 0.05], "flange to plate centre, flange axes (m)", size=3),
        Param("plate_rpy", "vector", list(urdf_from_dh.PLATE_RPY), "plate orientation on the flange (rad)", size=3),
        Param("q_home", "vector", list(Q_HOME), "the home pose: plate level, ball side up (rad)", size=6),
    )

    def setup(self):
        self.model, self._fid = load_arm(self.urdf, self.frame, self.flange, self.plate_offset, self.plate_rpy)
        self.data = self.model.createData()
        self._pose = self.data.oMf[self._fid]  # a live reference into data
        pin.framesForwardKinematics(self.model, self.data, np.asarray(self.q_home, float))
        self._R_home = self._pose.rotation.copy()  # never mutated: the same array every tick
        self._p_home = self._pose.translation.copy()

    def output(self, q):
        J = pin.computeFrameJacobian(self.model, self.data, q, self._fid, LWA)  # and data.oMf[fid], the pose
        pose = self._pose  # views into data: copied
        return pose.rotation.copy(), J[3:], self._R_home, pose.translation.copy(), J, self._p_home
