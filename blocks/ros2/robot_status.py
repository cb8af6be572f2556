"""The arm's own state from the UR ROS 2 driver: robot mode, safety mode, program running.

The driver's io_and_status_controller publishes them latched, on change only:
  <ns>/robot_mode             ur_dashboard_msgs/msg/RobotMode   (mode 7: RUNNING)
  <ns>/safety_mode            ur_dashboard_msgs/msg/SafetyMode  (mode 1: NORMAL)
  <ns>/robot_program_running  std_msgs/msg/Bool                 (the External Control program)
with <ns> = /io_and_status_controller. The safety gate balances only while all three say so.
"""

import logging
import math

from plateflow.blocks.core import Block, Param, Port, State, register

from . import dds
from .messages import message
from .ur_modes import NORMAL, ROBOT_MODES, RUNNING, SAFETY_MODES

log = logging.getLogger("plateflow.ros2")
ROBOT_MODE, SAFETY_MODE, PROGRAM = "ur_dashboard_msgs/msg/RobotMode", "ur_dashboard_msgs/msg/SafetyMode", \
    "std_msgs/msg/Bool"
TOPICS = ("robot_mode", "safety_mode", "robot_program_running")


def status_topics(namespace: str) -> list[tuple[str, str]]:
    """(topic, message type) of the three, under the status controller's namespace."""
    ns = "/" + namespace.strip("/")
    return [(f"{ns}/{name}", msg) for name, msg in zip(TOPICS, (ROBOT_MODE, SAFETY_MODE, PROGRAM))]


@register("ros2_robot_status")
class RobotStatusSource(Block):
    """robot_mode, safety_mode and program_running (1 or 0) as the driver last published them;
    NaN for a topic nothing was received on (an older driver publishes none of them)."""

    outputs = (Port("robot_mode", (), "1", "RobotMode.mode (7 running)"),
               Port("safety_mode", (), "1", "SafetyMode.mode (1 normal)"),
               Port("program_running", (), "1", "1: the External Control program runs"))
    params = (Param("namespace", "str", "/io_and_status_controller", "the driver's status controller"),)
    state = (State("received", (), "1", abstract=True), State("rejected", (), "1", abstract=True))

    def setup(self):
        self._readers = None

    def reset(self):
        self.values = [math.nan, math.nan, math.nan]
        self.received = self.rejected = 0.0

    def activate(self):
        if self._readers is None:
            self._readers = [dds.reader(topic, msg, dds.LATCHED_QOS) for topic, msg in status_topics(self.namespace)]

    def deactivate(self):
        for r in self._readers or ():
            dds.close(r)
        self._readers = None

    def output(self):
        for i, r in enumerate(self._readers or ()):
            for m in dds.take(self, r):
                value = float(m.data) if i == 2 else float(m.mode)
                if value != self.values[i]:
                    name = (ROBOT_MODES.get(int(value), value) if i == 0 else
                            SAFETY_MODES.get(int(value), value) if i == 1 else bool(value))
                    log.warning("%s: %s %s", self.name, TOPICS[i].replace("_", " "), name)
                self.values[i] = value
                self.received += 1
        return tuple(self.values)

    def traffic(self):
        return {"in": int(self.received)}


@register("ros2_robot_status_pub")
class RobotStatusPublisher(Block):
    """The emulator's status controller: running, normal and the program running, published
    latched on change. `fault: protective_stop` reports PROTECTIVE_STOP (and the program
    stopped) from `fault_after` s after the first command for `fault_for` s; `silent` publishes
    nothing (an older driver)."""

    inputs = (Port("commanded", (), "1", "commands received so far"),)
    outputs = (Port("stopped", (), "1", "1 while the emulated arm is in a protective stop"),)
    params = (
        Param("namespace", "str", "/io_and_status_controller", "the driver's status controller"),
        Param("fault", "str", "none", "a status to play", choices=("none", "protective_stop", "silent")),
        Param("fault_after", "float", 0.0, "when the protective stop starts (s after the first command)", lo=0.0),
        Param("fault_for", "float", 1.0, "how long it lasts (s)", lo=0.0),
    )
    state = (State("t", (), "s", abstract=True),)
    feedthrough = {"stopped": ("commanded",)}

    def setup(self):
        self._writers = None

    def reset(self):
        self.t = 0.0
        self._published = None

    def activate(self):
        if self._writers is None and self.fault != "silent":
            self._writers = [dds.writer(topic, msg, dds.LATCHED_QOS) for topic, msg in status_topics(self.namespace)]

    def deactivate(self):
        for w in self._writers or ():
            dds.close(w)
        self._writers = None

    def output(self, commanded):
        if commanded:
            self.t += self.dt
        stopped = self.fault == "protective_stop" and commanded and \
            self.fault_after < self.t <= self.fault_after + self.fault_for
        state = (RUNNING, 3 if stopped else NORMAL, not stopped)
        if self._writers is not None and state != self._published:
            self._published = state
            for w, (name, msg), value in zip(self._writers, status_topics(self.namespace), state):
                w.write(message(msg)(data=value) if msg == PROGRAM else message(msg)(mode=value))
        return 1.0 if stopped else 0.0
