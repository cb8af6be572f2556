"""sensor_msgs/JointState over DDS: the driver's /joint_states read by name, and (for the robot
emulator) published."""

import logging
import math
import time

import numpy as np

from ..control.kinematics import Q_HOME, UR_JOINTS
from ..core import Block, Param, Port, State, register
from . import dds
from .messages import message

MSG = "sensor_msgs/msg/JointState"
log = logging.getLogger("plateflow.ros2")


@register("ros2_joint_states")
class JointStateSource(Block):
    """q and qdot of the named joints from the newest valid JointState on `topic`.

    The driver does not keep a fixed joint order: joints are matched by name. A sample that
    lacks one of the joints, or has a non-finite position, is rejected (counted, and reported
    once); a missing velocity reads as 0. `age` is the wall time since the last valid sample
    (inf before the first): the safety gate holds the arm on stale data. Until the first sample
    q is q0.
    """

    outputs = (
        Port("q", (6,), "rad", "joint positions, in `joints` order"),
        Port("qdot", (6,), "rad/s", "joint velocities"),
        Port("age", (), "s", "time since the last valid sample"),
    )
    params = (
        Param("topic", "str", "/joint_states", "ROS topic"),
        Param("joints", "str", ",".join(UR_JOINTS), "joint names, comma-separated, in the order of q"),
        Param("q0", "vector", list(Q_HOME), "q before the first sample (rad)", size=6),
    )
    state = (State("t_fresh", (), "s", abstract=True), State("received", (), "1", abstract=True),
             State("rejected", (), "1", abstract=True))

    def setup(self):
        self._names = [n.strip() for n in self.joints.split(",")]
        if len(self._names) != 6:
            raise ValueError(f"joints: expected 6 names, got {len(self._names)}")
        self._reader = None

    def reset(self):
        self.q, self.qd = np.array(self.q0, float), np.zeros(6)
        self.t_fresh = -math.inf
        self.received = self.rejected = 0.0
        self._why = None

    def activate(self):
        if self._reader is None:
            self._reader = dds.reader(self.topic, MSG)

    def _parse(self, m):
        index = {n: i for i, n in enumerate(m.name)}
        missing = [n for n in self._names if n not in index]
        if missing:
            return f"joint {missing[0]} missing"
        try:
            q = np.array([m.position[index[n]] for n in self._names], float)
            qd = np.array([m.velocity[index[n]] if index[n] < len(m.velocity) else 0.0 for n in self._names], float)
        except IndexError:
            return "fewer positions than names"
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(qd)):
            return "non-finite value"
        return q, qd

    def output(self):
        for m in dds.take(self, self._reader):
            got = self._parse(m)
            if isinstance(got, str):
                self.rejected += 1
                self._report(got)
                continue
            self.q, self.qd = got
            self.t_fresh = time.monotonic()
            self.received += 1
        return self.q, self.qd, time.monotonic() - self.t_fresh

    def _report(self, why):
        if why != self._why:
            self._why = why
            log.warning("%s on %s: %s (sample rejected)", self.name, self.topic, why)

    def traffic(self):
        return {"in": int(self.received), "rejected": int(self.rejected)}


@register("ros2_joint_states_pub")
class JointStatePublisher(Block):
    """Publishes q, qdot as a JointState on `topic` every tick (the robot emulator's driver side),
    joint names in a rotated order: a reader must match them by name."""

    inputs = (Port("q", (6,), "rad"), Port("qdot", (6,), "rad/s"))
    params = (
        Param("topic", "str", "/joint_states", "ROS topic"),
        Param("joints", "str", ",".join(UR_JOINTS), "joint names, comma-separated"),
        Param("rotate", "int", 2, "publish the joints starting at this index (the driver's order is not fixed)", lo=0),
    )
    state = (State("sent", (), "1", abstract=True),)

    def setup(self):
        names = [n.strip() for n in self.joints.split(",")]
        k = self.rotate % len(names)
        self._order = list(range(k, len(names))) + list(range(k))
        self._names = [names[i] for i in self._order]
        self._writer = None

    def reset(self):
        self.sent = 0.0

    def activate(self):
        if self._writer is None:
            self._writer = dds.writer(self.topic, MSG, dds.STATE_QOS)
            self._msg, self._header, self._time = message(MSG), message("std_msgs/msg/Header"), \
                message("builtin_interfaces/msg/Time")

    def output(self, q, qdot):
        if self._writer is None:
            return
        now = time.time()
        sec = int(now)
        q, qd = q.tolist(), qdot.tolist()
        self._writer.write(self._msg(
            header=self._header(stamp=self._time(sec=sec, nanosec=int((now - sec) * 1e9)), frame_id=""),
            name=self._names, position=[q[i] for i in self._order], velocity=[qd[i] for i in self._order], effort=[]))
        self.sent += 1

    def traffic(self):
        return {"out": int(self.sent)}
