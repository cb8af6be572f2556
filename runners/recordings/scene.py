"""The rig in 3D from the joints, the ball and the target: frames for /tf and the scene's shapes.

The plate's pose in the world is the forward kinematics of the URDF (pinocchio) at the measured
joints with the run's plate mount; the ball (x, y in {P}, m) sits on the plate, its centre
BALL_RADIUS + PLATE_THICKNESS / 2 above the plate frame's origin. The scene draws the arm as a
line through its joint origins, the plate (a PLATE_SIZE square, PLATE_THICKNESS thick), the ball
and the target as spheres, all in frame `world` (a foxglove_msgs SceneUpdate, runners.recordings.rostopics).
tilt is the plate normal's angle from vertical (rad): acos of R_WP[2, 2].
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

PLATE_SIZE, PLATE_THICKNESS, BALL_RADIUS = 0.30, 0.005, 0.02
BALL_Z = BALL_RADIUS + PLATE_THICKNESS / 2  # m: the ball centre above the plate frame's origin


class Scene:
    def __init__(self, plate_offset=None, plate_rpy=None):
        from plateflow.blocks.control.kinematics import load_arm

        self.model, self._plate = load_arm(plate_offset=plate_offset, plate_rpy=plate_rpy)
        self.data = self.model.createData()

    def pose(self, q) -> pin.SE3:
        """The plate's pose in the world at joints q (rad); also leaves the joint origins in data.oMi."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return self.data.oMf[self._plate]

    @staticmethod
    def tilt(plate: pin.SE3) -> float:
        return math.acos(max(-1.0, min(1.0, float(plate.rotation[2, 2]))))

    def frames(self, plate: pin.SE3, ball) -> list[float]:
        """[world -> plate: x y z, qx qy qz qw; plate -> ball: x y z], the /tf transforms' numbers."""
        x, y, z, w = pin.Quaternion(plate.rotation).coeffs().tolist()
        bx, by = (float(v) for v in np.asarray(ball, float)[:2]) if ball is not None else (0.0, 0.0)
        return [*plate.translation.tolist(), x, y, z, w, bx, by, BALL_Z]

    def shapes(self, plate: pin.SE3, ball, target) -> list[float]:
        """The scene's numbers, for rostopics' SceneUpdate layout: the arm's line through its joint
        origins and the plate centre (x y z each), then the poses (x y z, qx qy qz qw) of the
        plate, of the ball and of the target (those given)."""

        def pose(M):
            return [*M.translation.tolist(), *pin.Quaternion(M.rotation).coeffs().tolist()]

        out = [v for j in range(1, self.model.njoints) for v in self.data.oMi[j].translation.tolist()]
        out += plate.translation.tolist() + pose(plate)
        for xy in (ball, target):
            if xy is not None:
                x, y = np.asarray(xy, float)[:2].tolist()
                out += pose(plate * pin.SE3(np.eye(3), np.array([x, y, BALL_Z])))
        return out
