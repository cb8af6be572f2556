"""docs/pipeline.md's eight stages fused by hand into one function: the definition the graph must match.

Written from the equations of docs/pipeline.md, not from the blocks: numpy + pinocchio, forward
kinematics, log3, the frame Jacobian and numpy.linalg.lstsq. The tests compare the compiled
graph with it; bench/tick.py times the graph against it. `pose=True` is stage 5b (the plate-pose
IK of graphs/ball_on_plate_pose.yaml) with stage 6 scaling the step whole, its Jacobian a second
way: central differences of the forward kinematics (the centre's position, and log3 of the
rotation's change), solved with numpy.linalg.solve.
"""

import math
from pathlib import Path

import numpy as np
import pinocchio as pin

URDF = str(Path(__file__).resolve().parents[1] / "blocks" / "models" / "ur7e.urdf")


class HandFused:
    def __init__(self, dt, kp, ki, kd, i_max, u_max, dq_max, tau, rcond=1e-6, locked=(0, 1, 2),
                 plate_offset=(0.0, 0.0, 0.05), R_ref=np.eye(3), pose=False, q_home=None):
        self.model = pin.buildModelFromUrdf(URDF)
        self.data = self.model.createData()
        self.fid = self.model.getFrameId("plate")
        flange = self.model.frames[self.model.getFrameId("tool0")]
        plate = self.model.frames[self.fid]
        rel = flange.placement.inverse() * plate.placement
        plate.placement = flange.placement * pin.SE3(rel.rotation, np.array(plate_offset, float))
        self.model.frames[self.fid] = plate
        self.data = self.model.createData()
        self.dt, self.kp, self.ki, self.kd = dt, kp, ki, kd
        self.i_max, self.u_max, self.dq_max, self.rcond = i_max, u_max, dq_max, rcond
        self.a = 1.0 - math.exp(-dt / tau)
        self.free = [j for j in range(6) if j not in locked]
        self.R_ref = np.array(R_ref, float)
        self.I = np.zeros(2)
        self.dq_f = np.zeros(6)
        self.pose = pose
        if pose:
            self.p_home = self._fk(np.asarray(q_home, float))[0]

    def _fk(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        f = self.data.oMf[self.fid]
        return f.translation.copy(), f.rotation.copy()

    def pose_step(self, q, dtheta, h=1e-6):
        """Stage 5b by finite differences: J's column j is (p(q + h e_j) - p(q - h e_j)) / 2h over
        log3(R(q + h e_j) R(q - h e_j)^T) / 2h; dq = J^-1 (p_home - p(q), dtheta)."""
        J = np.zeros((6, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = h
            (pp, Rp), (pm, Rm) = self._fk(q + e), self._fk(q - e)
            J[:3, j] = (pp - pm) / (2 * h)
            J[3:, j] = pin.log3(Rp @ Rm.T) / (2 * h)
        p = self._fk(q)[0]
        return np.linalg.solve(J, np.concatenate((self.p_home - p, dtheta)))
    def step(self, X, r, q):
        e_p = X[:2] - r[:2]                                                   # 1
        e_v = X[2:] - r[2:]
        self.I = np.clip(self.I + e_p * self.dt, -self.i_max, self.i_max)     # 2
        u = np.clip(self.kp * e_p + self.ki * self.I + self.kd * e_v, -self.u_max, self.u_max)
        pin.forwardKinematics(self.model, self.data, q)                       # 3
        pin.updateFramePlacement(self.model, self.data, self.fid)
        R = self.data.oMf[self.fid].rotation
        theta_tar = -u[0] * R[:, 1] + u[1] * R[:, 0]
        dtheta = theta_tar - pin.log3(R @ self.R_ref.T)                       # 4
        if self.pose:                                                         # 5b, 6 (scaled whole)
            dq = self.pose_step(q, dtheta)
            dq = dq * min(1.0, self.dq_max / np.abs(dq).max())
        else:
            J = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL_WORLD_ALIGNED)
            dq = np.zeros(6)                                                  # 5
            dq[self.free] = np.linalg.lstsq(J[3:, self.free], dtheta, rcond=self.rcond)[0]
            dq = np.clip(dq, -self.dq_max, self.dq_max)                       # 6
        self.dq_f = self.dq_f + self.a * (dq - self.dq_f)                     # 7
        return q + self.dq_f                                                  # 8
