"""Joint targets over DDS to the UR driver: a JointTrajectory for the (scaled) joint trajectory
controller or a Float64MultiArray for the forward position controller; and, for the robot
emulator, the same topics read back."""

import logging
import math

import numpy as np

from plateflow.blocks.control.kinematics import Q_HOME, UR_JOINTS
from plateflow.blocks.core import Block, Param, Port, State, register

from . import dds
from .fastmsg import ArrayEncoder, TrajectoryEncoder

TRAJECTORY, FORWARD = "trajectory_msgs/msg/JointTrajectory", "std_msgs/msg/Float64MultiArray"
TOPICS = {"trajectory": "/scaled_joint_trajectory_controller/joint_trajectory",
          "forward": "/forward_position_controller/commands"}
log = logging.getLogger("plateflow.ros2")


@register("ros2_joint_command")
class CommandSink(Block):
    """Publishes q every tick where `send` is 1, and says (`ready`) whether its writer has
    matched a reader on the topic: the safety gate sends nothing before (a command written
    before the driver's subscriber matched would be lost, and the first command the arm gets
    would not be the measured pose). `ready` depends on no input, so the gate reads it in the
    tick whose command this block then publishes (in update(), after every output).

    kind trajectory: one JointTrajectory point, positions q, time_from_start = lookahead (0: one
    tick of this block), or with `time_from_start: input` the `interval` input (the safety gate's:
    the time it sized this command's step on, so that the driver moves the step at the speed the
    gate bounded even after a late tick), header stamp 0 (= now for the driver), the UR joint
    names; with `velocities`, the point also carries (q - previous q) / that time, which the
    controller joins with cubic splines. kind forward: Float64MultiArray data = q, in joint order.
    What goes out when the run ends is the safety gate's to decide (its on_exit), not the sink's.
    """

    inputs = (Port("q", (6,), "rad", "joint target"), Port("send", (), "1", "1: publish this tick"))
    outputs = (Port("ready", (), "1", "1: the writer has matched the driver's reader"),)
    feedthrough = {"ready": ()}
    params = (
        Param("kind", "str", "trajectory", "trajectory or forward", choices=("trajectory", "forward")),
        Param("topic", "str", "", "ROS topic (default: the UR driver's topic for the kind)"),
        Param("joints", "str", ",".join(UR_JOINTS), "joint names, comma-separated, in the order of q"),
        Param("lookahead", "float", 0.0, "time_from_start (s); 0: this block's period", lo=0.0),
        Param("velocities", "bool", False, "trajectory points carry velocities"),
        Param("time_from_start", "str", "lookahead", "each point's time_from_start: `lookahead`, or the `interval` "
              "input (the safety gate's)", choices=("lookahead", "input")),
    )
    state = (State("sent", (), "1", abstract=True),)

    def setup(self):
        self._names = [n.strip() for n in self.joints.split(",")]
        self._topic = self.topic or TOPICS[self.kind]
        self._la = self.lookahead or self.dt
        if self.time_from_start == "input":
            self.inputs = (*type(self).inputs, Port("interval", (), "s", "time_from_start of this command"))
            self.update = self._update_timed
        self._writer = None
        self._encode = ArrayEncoder(6) if self.kind == "forward" else TrajectoryEncoder(self._names)

    def reset(self):
        self.sent = 0.0
        self._last = None
        self._ready = False

    def activate(self):
        if self._writer is None:
            self._writer = dds.writer(self._topic, TRAJECTORY if self.kind == "trajectory" else FORWARD)

    def deactivate(self):
        dds.close(self._writer)
        self._writer = None

    def _publish(self, q, la):
        if self.kind == "forward":
            data = self._encode(q)
        else:
            vel = (q - self._last) / la if self.velocities and self._last is not None else None
            data = self._encode(q, la, vel)
        dds.write_raw(self._writer, data)
        self.sent += 1

    def output(self):
        if self._writer is None:
            return 0.0
        if not self._ready:
            self._ready = dds.subscribers(self._writer) > 0
        return 1.0 if self._ready else 0.0

    def update(self, q, send):
        self._send(q, send, self._la)

    def _update_timed(self, q, send, interval):
        self._send(q, send, interval if interval > 0.0 and math.isfinite(interval) else self._la)

    def _send(self, q, send, la):
        if send and self._writer is not None:
            if not all(map(math.isfinite, q.tolist())):  # the gate never lets one through; a last guard all the same
                log.error("%s: non-finite target withheld", self.name)
                return
            self._publish(q, la)
            self._last = q

    def traffic(self):
        return {"out": int(self.sent)}


@register("ros2_joint_command_source")
class CommandSource(Block):
    """The emulator's controller side: the newest target on the trajectory or forward topic as
    q_target (joints matched by name for a trajectory), q0 until the first one, and its
    point's time_from_start (s; NaN for a forward command or before the first). A target that
    names an unknown joint, lacks one, or is not finite is rejected."""

    outputs = (Port("q_target", (6,), "rad"), Port("received", (), "1", "valid commands received so far"),
               Port("time_from_start", (), "s", "the newest target's time_from_start (NaN: none)"))
    params = (
        Param("kind", "str", "trajectory", "trajectory or forward", choices=("trajectory", "forward")),
        Param("topic", "str", "", "ROS topic (default: the UR driver's topic for the kind)"),
        Param("joints", "str", ",".join(UR_JOINTS), "joint names, comma-separated"),
        Param("q0", "vector", list(Q_HOME), "target before the first command (rad)", size=6),
    )
    state = (State("received", (), "1", abstract=True), State("rejected", (), "1", abstract=True))

    def setup(self):
        self._names = [n.strip() for n in self.joints.split(",")]
        self._topic = self.topic or TOPICS[self.kind]
        self._reader = None

    def reset(self):
        self.q = np.array(self.q0, float)
        self.received = self.rejected = 0.0
        self.tfs = math.nan

    def activate(self):
        if self._reader is None:
            self._reader = dds.reader(self._topic, TRAJECTORY if self.kind == "trajectory" else FORWARD, dds.COMMAND_QOS)

    def deactivate(self):
        dds.close(self._reader)
        self._reader = None

    def _target(self, m):
        """(q, time_from_start s) of a message, or None."""
        tfs = math.nan
        if self.kind == "forward":
            q = np.array(m.data, float)
        else:
            if not m.points:
                return None
            index = {n: i for i, n in enumerate(m.joint_names)}
            if any(n not in index for n in self._names):
                return None
            point = m.points[-1]
            pos = point.positions
            q = np.array([pos[index[n]] for n in self._names], float) if len(pos) == len(m.joint_names) else None
            tfs = point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec
        return (q, tfs) if q is not None and q.shape == (6,) and np.all(np.isfinite(q)) else None

    def output(self):
        for m in dds.take(self, self._reader):
            got = self._target(m)
            if got is None:
                self.rejected += 1
                continue
            self.q, self.tfs = got
            self.received += 1
        return self.q, self.received, self.tfs

    def traffic(self):
        return {"in": int(self.received), "rejected": int(self.rejected)}
