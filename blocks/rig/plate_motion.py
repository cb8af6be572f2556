"""Plate orientation, angular velocity and angular acceleration, and its centre's acceleration, from the actual joint motion."""

import numpy as np
import pinocchio as pin

from plateflow.blocks.control.kinematics import UR7E_URDF, load_arm
from plateflow.blocks.core import Block, Param, Port, register
from plateflow.blocks.models.urdf_from_dh import PLATE_RPY


@register("plate_motion")
class PlateMotion(Block):
    """R_WP(q), omega^W = J_r qdot and alpha^W = d(omega^W)/dt (world-aligned axes), and a_O, the
    acceleration of the plate centre O (d^2 p_O / dt^2 in {W}), from one pinocchio forward pass of
    second order. omega and alpha are those of the joint the plate is fixed to (a rigid body has
    one angular velocity, and the angular part of its spatial acceleration is d(omega)/dt at any
    point): pinocchio's joint velocity and acceleration, which it does not move to the frame
    first. With `centre: carried` (the default: the physics of the rig), a_O is the frame's
    classical acceleration: the spatial acceleration's linear part at O plus omega x v_O, which
    a wrist turning the plate about axes away from O makes centimetres a second squared per
    rad/s^2 (alpha x r with r the lever from the axis); with `centre: fixed` (SPEC's
    idealisation: the plate turns about its own centre, which stays put, whatever the joints do)
    it is 0."""

    inputs = (
        Port("q", (6,), "rad"),
        Port("qdot", (6,), "rad/s"),
        Port("qddot", (6,), "rad/s^2"),
    )
    outputs = (
        Port("R_WP", (3, 3), "1", "plate orientation in {W}"),
        Port("omega", (3,), "rad/s", "plate angular velocity in {W}"),
        Port("alpha", (3,), "rad/s^2", "plate angular acceleration in {W}"),
        Port("a_O", (3,), "m/s^2", "acceleration of the plate centre in {W}"),
    )
    params = (
        Param("urdf", "str", UR7E_URDF, "URDF file of the arm"),
        Param("frame", "str", "plate", "frame of the plate centre"),
        Param("plate_offset", "vector", [0.0, 0.0, 0.05], "flange to plate centre, flange axes (m)", size=3),
        Param("plate_rpy", "vector", list(PLATE_RPY), "plate orientation on the flange (rad)", size=3),
        Param("centre", "str", "carried", "carried: the centre moves as the joints carry it (a_O its acceleration: "
              "the rig's physics); fixed: SPEC's idealisation, the centre stays put whatever the joints do (a_O = 0)",
              choices=("carried", "fixed")),
    )

    def setup(self):
        self.model, self._fid = load_arm(self.urdf, self.frame, "tool0", self.plate_offset, self.plate_rpy)
        self.data = self.model.createData()
        self._pose = self.data.oMf[self._fid]
        self._joint = self.model.frames[self._fid].parentJoint
        self._still = np.zeros(3)  # a_O of a fixed centre, one read-only array for every tick
        self._still.flags.writeable = False

    def over_firings(self, q, qdot, qddot):
        """Block.over_firings: n firings' outputs (R_WP (n, 3, 3), omega, alpha, a_O (n, 3)), the
        same pinocchio calls as output() a firing each, written into the output arrays."""
        model, data, joint, fid, pose = self.model, self.data, self._joint, self._fid, self._pose
        fk, place, velocity, acceleration = pin.forwardKinematics, pin.updateFramePlacement, pin.getVelocity, pin.getAcceleration
        classical, frame = pin.getFrameClassicalAcceleration, pin.LOCAL_WORLD_ALIGNED
        n = len(q)
        R, omega, alpha, a_O = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3)), np.zeros((n, 3))
        carried = self.centre == "carried"
        for k in range(n):
            fk(model, data, q[k], qdot[k], qddot[k])
            place(model, data, fid)
            R[k] = pose.rotation
            omega[k] = velocity(model, data, joint, frame).angular
            alpha[k] = acceleration(model, data, joint, frame).angular
            if carried:
                a_O[k] = classical(model, data, fid, frame).linear
        return R, omega, alpha, a_O

    def output(self, q, qdot, qddot):
        model, data, joint = self.model, self.data, self._joint
        pin.forwardKinematics(model, data, q, qdot, qddot)
        pin.updateFramePlacement(model, data, self._fid)
        frame = pin.LOCAL_WORLD_ALIGNED
        omega = pin.getVelocity(model, data, joint, frame).angular
        alpha = pin.getAcceleration(model, data, joint, frame).angular
        if self.centre == "fixed":
            return self._pose.rotation.copy(), omega.copy(), alpha.copy(), self._still
        a_O = pin.getFrameClassicalAcceleration(model, data, self._fid, frame).linear
        return self._pose.rotation.copy(), omega.copy(), alpha.copy(), a_O.copy()
