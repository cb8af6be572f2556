"""DDS samples in and out by fixed-layout CDR (plateflow.blocks.ros2.cdr), the binding's own path as the fallback.

cyclonedds-python (de)serialises through its pure-Python IDL machinery, about 0.1-0.5 ms a
JointState here. The few message types the robot graph moves every tick keep one layout while a
driver runs (the same joint names, the same array lengths): a `Decoder` learns that layout from
the first sample the generic path deserialises, and decodes the next ones by their byte offsets
into a light message (the attributes the blocks read), or hands a block that reads them itself
their numbers (`Decoder.numbers`: the joint states and the ball, every tick of the robot loop). A sample of
another layout (a driver that changes its names, a fault that names a joint twice) goes the
generic way, so nothing a block checks is lost. An `Encoder` writes a JointTrajectory, a Float64MultiArray or
(the emulated driver's) a JointState the same way. The
bytes on the wire are rosbags' serialisation, which the wire tests hold equal to the binding's.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from .cdr import Layout
from .messages import message, rosbags_typestore

MAX_LAYOUTS = 8  # layouts learnt per decoder: a topic whose layout keeps changing stays on the generic path


def _header(T, frame: str):
    return lambda s: T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=s[0][0], nanosec=s[0][1]),
                                              frame_id=frame)


def _stamped(frame: str, stamps) -> SimpleNamespace:
    sec, nsec = divmod(int(stamps[0]), 1_000_000_000)
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nsec), frame_id=frame)


def learn_joint_state(msg) -> tuple[Layout, callable, SimpleNamespace]:
    """The layout of JointStates like msg, its light message, and what the layout holds: the
    names, and how many positions and velocities."""
    names = list(msg.name)
    n_p, n_v, n_e = len(msg.position), len(msg.velocity), len(msg.effort)
    store = rosbags_typestore()
    header = _header(store.types, msg.header.frame_id)
    frame = msg.header.frame_id

    def build(f, s):
        return store.types["sensor_msgs/msg/JointState"](header=header(s), name=names, position=np.array(f[:n_p]),
                                                         velocity=np.array(f[n_p:n_p + n_v]), effort=np.array(f[n_p + n_v:]))

    layout = Layout(store, "sensor_msgs/msg/JointState", build, n_p + n_v + n_e, 1)

    def make(f, s):
        return SimpleNamespace(header=_stamped(frame, s), name=names, position=f[:n_p], velocity=f[n_p:n_p + n_v],
                               effort=f[n_p + n_v:])
    return layout, make, SimpleNamespace(name=names, n_position=n_p, n_velocity=n_v)


def learn_point_stamped(msg) -> tuple[Layout, callable, SimpleNamespace]:
    """The layout of PointStampeds like msg, its light message, and what the layout holds: the frame."""
    store = rosbags_typestore()
    T, frame = store.types, msg.header.frame_id
    header = _header(T, frame)
    build = lambda f, s: T["geometry_msgs/msg/PointStamped"](header=header(s), point=T["geometry_msgs/msg/Point"](
        x=f[0], y=f[1], z=f[2]))
    layout = Layout(store, "geometry_msgs/msg/PointStamped", build, 3, 1)

    def make(f, s):
        return SimpleNamespace(header=_stamped(frame, s), point=SimpleNamespace(x=float(f[0]), y=float(f[1]), z=float(f[2])))
    return layout, make, SimpleNamespace(frame_id=frame)


LEARN = {"sensor_msgs/msg/JointState": learn_joint_state, "geometry_msgs/msg/PointStamped": learn_point_stamped}


def _example(msgtype: str):
    """A message of msgtype as a driver sends one (six joints; a point in frame `plate`)."""
    header = message("std_msgs/msg/Header")(stamp=message("builtin_interfaces/msg/Time")(sec=0, nanosec=0),
                                            frame_id="plate" if msgtype.startswith("geometry") else "")
    if msgtype == "sensor_msgs/msg/JointState":
        return message(msgtype)(header=header, name=[f"joint_{i}" for i in range(6)], position=[0.0] * 6,
                                velocity=[0.0] * 6, effort=[])
    return message(msgtype)(header=header, point=message("geometry_msgs/msg/Point")(x=0.0, y=0.0, z=0.0))


class Decoder:
    """raw CDR bytes -> a message (light, by a learnt layout; else the binding's own).

    Made in a source block's activate(), before a run's first tick, it learns once from an
    example message and forgets the layout: the first use of the binding's deserialiser and of
    rosbags' serialiser for the type (about 10 ms in a process, once) is paid then, not in the
    tick of the first sample (at 500 Hz, three to five deadlines missed)."""

    def __init__(self, msgtype: str, data_type):
        self._learn, self._type = LEARN[msgtype], data_type
        self._layouts: dict[int, list] = {}
        self._count = 0
        self._learn(data_type.deserialize(data_type.serialize(_example(msgtype))))

    def __call__(self, raw: bytes):
        for layout, make, _ in self._layouts.get(len(raw), ()):
            got = layout.decode(raw)
            if got is not None:
                return make(*got)
        msg = self._type.deserialize(raw)
        if self._count < MAX_LAYOUTS:
            try:
                learnt = self._learn(msg)
            except ValueError:  # a sample whose numbers cannot be told apart from its constants: generic
                return msg
            self._count += 1
            self._layouts.setdefault(learnt[0].size, []).append(learnt)
        return msg

    def numbers(self, raw) -> tuple | None:
        """(what the layout holds, the layout, Layout.values) of a raw sample of a learnt layout,
        no message built; None for a sample of another layout (decode it)."""
        for layout, _, holds in self._layouts.get(len(raw), ()):
            values = layout.values(raw)
            if values is not None:
                return holds, layout, values
        return None


def _floats(x) -> list:
    return x.tolist() if isinstance(x, np.ndarray) else list(x)


class TrajectoryEncoder:
    """One-point JointTrajectory bytes: the joint names, positions (and velocities), time_from_start; header stamp 0."""

    def __init__(self, names: list[str]):
        store = rosbags_typestore()
        T = store.types
        self._layouts = {}
        for with_speeds in (False, True):
            def build(f, s, v=with_speeds):
                point = T["trajectory_msgs/msg/JointTrajectoryPoint"](
                    positions=np.array(f[:6]), velocities=np.array(f[6:] if v else []), accelerations=np.zeros(0),
                    effort=np.zeros(0), time_from_start=T["builtin_interfaces/msg/Duration"](sec=s[0][0], nanosec=s[0][1]))
                header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
                return T["trajectory_msgs/msg/JointTrajectory"](header=header, joint_names=names, points=[point])
            self._layouts[with_speeds] = Layout(store, "trajectory_msgs/msg/JointTrajectory", build, 12 if with_speeds else 6, 1)

    def __call__(self, q, time_from_start_s: float, velocities=None) -> bytes:
        floats = _floats(q) + (_floats(velocities) if velocities is not None else [])
        return self._layouts[velocities is not None].encode_one(floats, round(time_from_start_s * 1e9))


class JointStateEncoder:
    """JointState bytes: the joint names, as many positions and velocities, no effort, frame_id ""."""

    def __init__(self, names: list[str]):
        store = rosbags_typestore()
        T, n = store.types, len(names)
        header = _header(T, "")
        self._layout = Layout(store, "sensor_msgs/msg/JointState", lambda f, s: T["sensor_msgs/msg/JointState"](
            header=header(s), name=list(names), position=np.array(f[:n]), velocity=np.array(f[n:]), effort=np.zeros(0)),
            2 * n, 1)

    def __call__(self, positions: list, velocities: list, stamp_ns: int) -> bytes:
        return self._layout.encode_one(positions + velocities, stamp_ns)


class ArrayEncoder:
    """Float64MultiArray bytes of n values, no dims (what the forward position controller takes)."""

    def __init__(self, n: int):
        store = rosbags_typestore()
        T = store.types
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        self._layout = Layout(store, "std_msgs/msg/Float64MultiArray",
                              lambda f, s: T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.array(f)), n)

    def __call__(self, values) -> bytes:
        return self._layout.encode_one(values)
