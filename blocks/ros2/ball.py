"""The ball tracker over DDS: geometry_msgs/PointStamped positions in the plate frame, read (for
the estimator) and, for the robot emulator, published; or a tracker's own state estimate."""

import logging
import math
import time

import numpy as np

from plateflow.blocks.core import Block, Param, Port, State, register

from . import dds
from .fastmsg import Decoder
from .joint_states import stamp_problem
from .messages import message

MSG = "geometry_msgs/msg/PointStamped"
log = logging.getLogger("plateflow.ros2")


@register("ros2_ball")
class BallSource(Block):
    """The newest ball position (x, y in {P}, m) from PointStamped samples on `topic`, and `seq`,
    the count of valid samples, which is what the ball estimator takes from a camera.

    A sample is rejected (counted, one log line per episode) when its position is not finite,
    its header.frame_id is not `frame` (a tracker publishing in the robot's base frame must not
    be read as plate coordinates), it lies off the plate (|x| or |y| > plate_size / 2 +
    plate_margin), it implies a speed above `max_ball_speed` from the last valid sample (by
    header stamps, else by arrival), or its stamp is more than `stamp_tolerance` ahead of this
    machine's clock or not after the last valid one's. A rejected sample is used for nothing: a
    run of them ages the ball data, and the safety gate holds after its ball_timeout. `age`
    counts from the arrival of the last valid sample (monotonic; the earliest it can have
    arrived, dds.Arrivals: never understated, at most a tick over), or with `age_from: stamp`
    from its header stamp; inf before.
    """

    outputs = (
        Port("meas", (2,), "m", "last position"),
        Port("seq", (), "1", "valid samples so far"),
        Port("age", (), "s", "time since the last valid sample arrived"),
    )
    params = (
        Param("topic", "str", "/ball/position", "ROS topic (geometry_msgs/PointStamped)"),
        Param("frame", "str", "plate", "the frame_id a sample must carry: the plate frame {P} (empty: any)"),
        Param("age_from", "str", "arrival", "age from each sample's arrival, or from its header stamp",
              choices=("arrival", "stamp")),
        Param("plate_size", "float", 0.30, "the plate's side (m)", lo=0.0, open_lo=True),
        Param("plate_margin", "float", 0.02, "how far off the plate's edge a sample may still lie (m)", lo=0.0),
        Param("max_ball_speed", "float", 2.0, "a sample implying a faster ball is rejected (m/s)", lo=0.0, open_lo=True),
        Param("stamp_tolerance", "float", 0.1, "a sample stamped further ahead of this machine's clock is rejected (s)",
              lo=0.0, open_lo=True),
    )
    state = (State("t_fresh", (), "s", abstract=True), State("count", (), "1", abstract=True),
             State("rejected", (), "1", abstract=True))

    def setup(self):
        self._reader = None
        self._arrivals = dds.Arrivals()
        self._edge = self.plate_size / 2 + self.plate_margin
        self._decode = None

    def reset(self):
        self.meas = np.zeros(2)
        self.t_fresh = -math.inf
        self.count = self.rejected = 0.0
        self._why = None
        self._good = None  # (x, y, stamp, arrival) of the last valid sample

    def activate(self):
        if self._reader is None:
            self._reader = dds.reader(self.topic, MSG)
            self._arrivals = dds.Arrivals()
            self._decode = Decoder(MSG, message(MSG))

    def deactivate(self):
        dds.close(self._reader)
        self._reader = None

    def _reject(self, why):
        self.rejected += 1
        if why != self._why:
            self._why = why
            log.warning("%s on %s: %s (sample rejected)", self.name, self.topic, why)

    def _read(self, raw):
        """(x, y, frame_id, stamp) of a raw sample: by its numbers where it is of a layout the
        decoder learnt (Decoder.numbers: no message built), else from its decoded message; None
        for a sample that does not decode (counted)."""
        known = self._decode.numbers(raw)
        if known is not None:
            holds, layout, v = known
            x, y, at = layout.float_at[0], layout.float_at[1], layout.stamp_at[0]
            return v[x], v[y], holds.frame_id, v[at] + 1e-9 * v[at + 1]  # dds.stamp_s
        msgs = dds.decoded(self, self._reader, [raw], self._decode)
        if not msgs:
            return None
        m = msgs[0]
        return m.point.x, m.point.y, m.header.frame_id, dds.stamp_s(m.header)

    def output(self):
        arrived = self._arrivals.taken()
        for raw in dds.take_raw(self, self._reader):
            got = self._read(raw)
            if got is None:
                continue
            x, y, frame_id, stamp = got
            if self.frame and frame_id != self.frame:
                self._reject(f"frame_id {frame_id!r}, expected {self.frame!r}")
                continue
            if not (math.isfinite(x) and math.isfinite(y)):
                self._reject("non-finite position")
                continue
            if abs(x) > self._edge or abs(y) > self._edge:
                self._reject(f"({x:.3g}, {y:.3g}) m is off the plate (|x|, |y| <= {self._edge:g} m)")
                continue
            bad = stamp_problem(stamp, self._good[2] if self._good is not None else 0.0, self.stamp_tolerance)
            if bad:
                self._reject(bad)
                continue
            if self._good is not None:
                gx, gy, gstamp, garrived = self._good
                dt = stamp - gstamp if stamp > 0.0 and gstamp > 0.0 else max(arrived - garrived, self.dt)
                speed = math.hypot(x - gx, y - gy) / dt
                if speed > self.max_ball_speed:
                    self._reject(f"a jump of {math.hypot(x - gx, y - gy) * 1e3:.0f} mm in {dt * 1e3:.0f} ms "
                                 f"({speed:.1f} m/s > max_ball_speed {self.max_ball_speed:g} m/s)")
                    continue
            self._good = (x, y, stamp, arrived)
            if self._why is not None:
                log.warning("%s on %s: good samples again", self.name, self.topic)
                self._why = None
            self.meas = np.array((x, y))
            self.count += 1
            self.t_fresh = arrived if self.age_from == "arrival" else time.monotonic() - (time.time() - stamp)
        return self.meas, self.count, time.monotonic() - self.t_fresh

    def traffic(self):
        return {"in": int(self.count), "rejected": int(self.rejected)}


@register("ros2_ball_pub")
class BallPublisher(Block):
    """Publishes meas as a PointStamped (frame `frame`) whenever seq advances: the emulator's tracker.
    `fault: outlier` sends one sample at x = `outlier_x` m, `fault_after` s after the first
    command arrived (input `commanded`): a tracker that locked onto something else for a frame."""

    inputs = (Port("meas", (2,), "m"), Port("seq", (), "1"), Port("commanded", (), "1", "commands received so far"))
    params = (Param("topic", "str", "/ball/position", "ROS topic"), Param("frame", "str", "plate", "frame_id"),
              Param("fault", "str", "none", "a tracker fault to play", choices=("none", "outlier")),
              Param("fault_after", "float", 0.0, "when (s after the first command)", lo=0.0),
              Param("outlier_x", "float", 5.0, "the outlier's x (m)"))
    state = (State("seen", (), "1", abstract=True), State("sent", (), "1", abstract=True),
             State("t", (), "s", abstract=True))

    def setup(self):
        self._writer = None

    def reset(self):
        self.seen = self.sent = 0.0
        self.t = 0.0
        self._played = False

    def activate(self):
        if self._writer is None:
            self._writer = dds.writer(self.topic, MSG, dds.STATE_QOS)
            self._msg, self._header, self._time, self._point = (message(n) for n in (
                MSG, "std_msgs/msg/Header", "builtin_interfaces/msg/Time", "geometry_msgs/msg/Point"))

    def deactivate(self):
        dds.close(self._writer)
        self._writer = None

    def output(self, meas, seq, commanded):
        if commanded:
            self.t += self.dt
        if seq == self.seen or self._writer is None:
            return
        self.seen = seq
        now = time.time()
        sec = int(now)
        x, y = meas.tolist()
        if self.fault == "outlier" and commanded and self.t > self.fault_after and not self._played:
            self._played = True
            x = self.outlier_x
        self._writer.write(self._msg(header=self._header(stamp=self._time(sec=sec, nanosec=int((now - sec) * 1e9)),
                                                         frame_id=self.frame), point=self._point(x=x, y=y, z=0.0)))
        self.sent += 1

    def traffic(self):
        return {"out": int(self.sent)}


@register("ros2_ball_state")
class BallStateSource(Block):
    """A tracker that estimates the state itself: X = (x, y, xdot, ydot) in {P} (m, m/s) from
    std_msgs/Float64MultiArray samples of four values on `topic`, wired straight to the
    controller instead of the estimator. A sample of another length or with a non-finite
    value is rejected. `age`: time since the last valid sample arrived (as the ball's; inf before); the message
    has no header, so the arrival is all there is (and no frame to check)."""

    outputs = (Port("X", (4,), ("m", "m", "m/s", "m/s"), "ball state"), Port("age", (), "s"))
    params = (Param("topic", "str", "/ball/state", "ROS topic (std_msgs/Float64MultiArray, 4 values)"),)
    state = (State("t_fresh", (), "s", abstract=True), State("count", (), "1", abstract=True),
             State("rejected", (), "1", abstract=True))

    def setup(self):
        self._reader = None
        self._arrivals = dds.Arrivals()

    def reset(self):
        self.X = np.zeros(4)
        self.t_fresh = -math.inf
        self.count = self.rejected = 0.0

    def activate(self):
        if self._reader is None:
            self._reader = dds.reader(self.topic, "std_msgs/msg/Float64MultiArray")
            self._arrivals = dds.Arrivals()

    def deactivate(self):
        dds.close(self._reader)
        self._reader = None

    def output(self):
        arrived = self._arrivals.taken()
        for m in dds.take(self, self._reader):
            X = np.array(m.data, float)
            if X.shape != (4,) or not np.all(np.isfinite(X)):
                self.rejected += 1
                continue
            self.X = X
            self.count += 1
            self.t_fresh = arrived
        return self.X, time.monotonic() - self.t_fresh

    def traffic(self):
        return {"in": int(self.count), "rejected": int(self.rejected)}
