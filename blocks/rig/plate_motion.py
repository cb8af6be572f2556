"""Plate orientation, angular velocity and angular acceleration from the actual joint motion."""

import pinocchio as pin

from plateflow.blocks.control.kinematics import UR7E_URDF, load_arm
from plateflow.blocks.core import Block, Param, Port, register
from plateflow.blocks.models.urdf_from_dh import PLATE_RPY


@register("plate_motion")
class PlateMotion(Block):
    """R_WP(q), omega^W = J_r qdot and alpha^W = d(omega^W)/dt (world-aligned axes), from one
    pinocchio forward pass of second order. omega and alpha are those of the joint the plate is
    fixed to (a rigid body has one angular velocity, and the angular part of its spatial
    acceleration is d(omega)/dt at any point): pinocchio's joint velocity and acceleration,
    which it does not move to the frame first."""

    inputs = (
        Port("q", (6,), "rad"),
        Port("qdot", (6,), "rad/s"),
        Port("qddot", (6,), "rad/s^2"),
    )
    outputs = (
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
        Port("omega", (3,), "rad/s", "plate angular velocity in {W}"),
        Port("alpha", (3,), "rad/s^2", "plate angular acceleration in {W}"),
    )
    params = (
        Param("urdf", "str", UR7E_URDF, "URDF file of the arm"),
        Param("frame", "str", "plate", "frame of the plate centre"),
        Param("plate_offset", "vector", [0.0, 0.0, 0.05], "flange to plate centre, flange axes (m)", size=3),
        Param("plate_rpy", "vector", list(PLATE_RPY), "plate orientation on the flange (rad)", size=3),
    )

    def setup(self):
        self.model, self._fid = load_arm(self.urdf, self.frame, "tool0", self.plate_offset, self.plate_rpy)
        self.data = self.model.createData()
        self._pose = self.data.oMf[self._fid]
        self._joint = self.model.frames[self._fid].parentJoint

    def output(self, q, qdot, qddot):
        model, data, joint = self.model, self.data, self._joint
        pin.forwardKinematics(model, data, q, qdot, qddot)
        pin.updateFramePlacement(model, data, self._fid)
        frame = pin.LOCAL_WORLD_ALIGNED
        omega = pin.getVelocity(model, data, joint, frame).angular
        alpha = pin.getAcceleration(model, data, joint, frame).angular
        return self._pose.rotation.copy(), omega.copy(), alpha.copy()
