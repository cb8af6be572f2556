"""A run's signals as ROS 2 topics on foxglove-sdk channels: what an MCAP log holds and the live view serves.

The topics follow the ROS tools' conventions, so Foxglove, PlotJuggler and `ros2 bag` read
them as they read a robot's own:

- the arm's measured joints: /joint_states, `sensor_msgs/msg/JointState` with the UR names;
  other joint signals (6 in rad, or rad/s) on their own topic, position (or velocity);
- a ball state (x, y, xdot, ydot) in (m, m, m/s, m/s): `geometry_msgs/msg/PointStamped` (x, y, 0)
  and, on TOPIC/velocity, `geometry_msgs/msg/Vector3Stamped` (xdot, ydot, 0), frame `plate`;
- a position of 2 or 3 elements in m: `geometry_msgs/msg/PointStamped`, frame `plate`;
- a 3 x 3 rotation: `geometry_msgs/msg/QuaternionStamped` (x, y, z, w), frame `world`;
- a scalar: `std_msgs/msg/Float64`; anything else `std_msgs/msg/Float64MultiArray`, its layout
  giving the shape (row-major);
- with the arm's joints known: /tf (`tf2_msgs/msg/TFMessage`: world -> plate from the forward
  kinematics, plate -> ball), /plate/tilt (`std_msgs/msg/Float64`, rad) and /scene
  (`foxglove_msgs/msg/SceneUpdate`: the arm, the plate, the ball, the target; runners.recordings.scene),
  at the scene's rate. The scene is Foxglove's own schema, which its 3D panel draws, as ros2msg
  and CDR (runners.recordings.foxglove_msgs) rather than protobuf, so that the file stays a ROS 2 recording
  (rosbags' reader decodes every schema of an MCAP as ros2msg text).

Other topics are the column name with dots as slashes (`ctl.pid_x.u` -> /ctl/pid_x/u). Every
message is CDR by the fixed layouts of plateflow.blocks.ros2.cdr (rosbags' bytes), its schema
the ros2msg text rosbags generates; each channel's metadata carries `offered_qos_profiles` as
rosbag2 writes it (reliable, volatile, keep last 10), which `ros2 bag play` reads.
"""

from __future__ import annotations

import re
from functools import cache

import numpy as np

from plateflow.blocks.models.urdf_from_dh import JOINTS
from plateflow.blocks.ros2.cdr import Layout

UR_JOINT_NAMES = [f"{j}_joint" for j in JOINTS]
BALL_UNITS = ("m", "m", "m/s", "m/s")
JOINT_STATE = "sensor_msgs/msg/JointState"
POINT = "geometry_msgs/msg/PointStamped"
VECTOR = "geometry_msgs/msg/Vector3Stamped"
QUATERNION = "geometry_msgs/msg/QuaternionStamped"
FLOAT64 = "std_msgs/msg/Float64"
ARRAY = "std_msgs/msg/Float64MultiArray"
TF = "tf2_msgs/msg/TFMessage"
JOINTS_TOPIC, TF_TOPIC, TILT_TOPIC, SCENE_TOPIC = "/joint_states", "/tf", "/plate/tilt", "/scene"
_INFINITE = "\n    sec: 0\n    nsec: 0"  # rmw's "default": no deadline, lifespan or lease
QOS = ("- history: 1\n  depth: 10\n  reliability: 1\n  durability: 2\n  deadline:" + _INFINITE + "\n  lifespan:" + _INFINITE
       + "\n  liveliness: 1\n  liveliness_lease_duration:" + _INFINITE + "\n  avoid_ros_namespace_conventions: false\n")


@cache
def typestore():
    """rosbags' ROS 2 Humble type store (made once a process: 0.3 s)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def topic_name(column: str) -> str:
    """/a/b/c from a column or dotted signal name a.b.c (ROS names: letters, digits, _ and /)."""
    name = re.sub(r"[^A-Za-z0-9_/]", "_", column.replace(".", "/"))
    return "/" + (name if name[:1].isalpha() else "_" + name)


def kind_of(shape: tuple, unit: tuple | None) -> str:
    """joints, joint_speeds, ball, point, rotation, scalar or array: how a signal becomes messages."""
    unit = tuple(unit) if unit else ()
    if shape == (6,) and set(unit) == {"rad"}:
        return "joints"
    if shape == (6,) and set(unit) == {"rad/s"}:
        return "joint_speeds"
    if shape == (4,) and unit == BALL_UNITS:
        return "ball"
    if shape in ((2,), (3,)) and set(unit) == {"m"}:
        return "point"
    if shape == (3, 3):
        return "rotation"
    return "scalar" if shape == () else "array"


def topics_of(column: dict) -> list[tuple[str, str]]:
    """(topic, message type) of one planned column ({column, kind, topic})."""
    kind, topic = column["kind"], column["topic"]
    return {"joints": [(topic, JOINT_STATE)], "joint_speeds": [(topic, JOINT_STATE)],
            "ball": [(topic, POINT), (topic + "/velocity", VECTOR)], "point": [(topic, POINT)],
            "rotation": [(topic, QUATERNION)], "scalar": [(topic, FLOAT64)]}.get(kind, [(topic, ARRAY)])


def layouts(store, column: dict) -> list[tuple[Layout, callable]]:
    """Per topic of the column: its fixed layout and values (m, size) -> the layout's floats."""
    T, kind, shape = store.types, column["kind"], tuple(column["shape"])
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    empty = np.zeros(0)

    def header(stamps, frame):
        return Header(stamp=Time(sec=stamps[0][0], nanosec=stamps[0][1]), frame_id=frame)

    if kind in ("joints", "joint_speeds"):
        pos = kind == "joints"
        build = lambda f, s: T[JOINT_STATE](header=header(s, ""), name=UR_JOINT_NAMES, position=np.array(f) if pos else empty,
                                            velocity=empty if pos else np.array(f), effort=empty)
        return [(Layout(store, JOINT_STATE, build, 6, 1), lambda v: v)]
    if kind == "ball":
        P, V = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Vector3"]
        point = Layout(store, POINT, lambda f, s: T[POINT](header=header(s, "plate"), point=P(x=f[0], y=f[1], z=0.0)), 2, 1)
        speed = Layout(store, VECTOR, lambda f, s: T[VECTOR](header=header(s, "plate"), vector=V(x=f[0], y=f[1], z=0.0)), 2, 1)
        return [(point, lambda v: v[:, :2]), (speed, lambda v: v[:, 2:])]
    if kind == "point":
        P, n = T["geometry_msgs/msg/Point"], shape[0]
        build = lambda f, s: T[POINT](header=header(s, "plate"), point=P(x=f[0], y=f[1], z=f[2] if n == 3 else 0.0))
        return [(Layout(store, POINT, build, n, 1), lambda v: v)]
    if kind == "rotation":
        Q = T["geometry_msgs/msg/Quaternion"]
        build = lambda f, s: T[QUATERNION](header=header(s, "world"), quaternion=Q(x=f[0], y=f[1], z=f[2], w=f[3]))
        return [(Layout(store, QUATERNION, build, 4, 1), _quaternions)]
    if kind == "scalar":
        return [(Layout(store, FLOAT64, lambda f, s: T[FLOAT64](data=f[0]), 1), lambda v: v)]
    dims = [T["std_msgs/msg/MultiArrayDimension"](label=f"{column['column']}[{i}]", size=n, stride=int(np.prod(shape[i:])))
            for i, n in enumerate(shape)]
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
    size = int(np.prod(shape))
    return [(Layout(store, ARRAY, lambda f, s: T[ARRAY](layout=layout, data=np.array(f)), size), lambda v: v)]


def _quaternions(v: np.ndarray) -> np.ndarray:
    """(m, 4) unit quaternions (x, y, z, w) of (m, 9) rotation matrices (row-major), by pinocchio."""
    import pinocchio as pin

    return np.array([pin.Quaternion(R).coeffs() for R in v.reshape(-1, 3, 3)]).reshape(-1, 4)


def tf_layout(store) -> Layout:
    """/tf: world -> plate (translation, rotation) and plate -> ball (translation), 10 floats, 2 stamps."""
    T = store.types
    Time, Header, V, Q = (T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"], T["geometry_msgs/msg/Vector3"],
                          T["geometry_msgs/msg/Quaternion"])
    TS, Tr = T["geometry_msgs/msg/TransformStamped"], T["geometry_msgs/msg/Transform"]

    def build(f, s):
        plate = TS(header=Header(stamp=Time(sec=s[0][0], nanosec=s[0][1]), frame_id="world"), child_frame_id="plate",
                   transform=Tr(translation=V(x=f[0], y=f[1], z=f[2]), rotation=Q(x=f[3], y=f[4], z=f[5], w=f[6])))
        ball = TS(header=Header(stamp=Time(sec=s[1][0], nanosec=s[1][1]), frame_id="plate"), child_frame_id="ball",
                  transform=Tr(translation=V(x=f[7], y=f[8], z=f[9]), rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))
        return T[TF](transforms=[plate, ball])

    return Layout(store, TF, build, 10, 2)


def scene_layout(store, n_points: int, ball: bool, target: bool) -> Layout:
    """/scene: a foxglove_msgs SceneUpdate of entities in frame `world`, the arm (a line strip
    through n_points), the plate (a cube), the ball and the target (spheres), from the numbers
    runners.recordings.scene.Scene.shapes gives; one stamp per entity."""
    from . import foxglove_msgs
    from .scene import BALL_RADIUS, PLATE_SIZE, PLATE_THICKNESS

    foxglove_msgs.register(store)
    T = store.types
    Time, Duration, V, Q, P, Pose = (T["builtin_interfaces/msg/Time"], T["builtin_interfaces/msg/Duration"],
                                     T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"],
                                     T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"])
    Color, Entity, Line, Cube, Sphere = (T["foxglove_msgs/msg/Color"], T["foxglove_msgs/msg/SceneEntity"],
                                         T["foxglove_msgs/msg/LinePrimitive"], T["foxglove_msgs/msg/CubePrimitive"],
                                         T["foxglove_msgs/msg/SpherePrimitive"])
    parts = [("plate", Cube, (PLATE_SIZE, PLATE_SIZE, PLATE_THICKNESS), (0.85, 0.85, 0.8, 0.9))]
    parts += [("ball", Sphere, (2 * BALL_RADIUS,) * 3, (0.9, 0.4, 0.1, 1.0))] if ball else []
    parts += [("target", Sphere, (0.012,) * 3, (0.1, 0.7, 0.2, 1.0))] if target else []

    def entity(name, stamp, lines=(), cubes=(), spheres=()):
        return Entity(timestamp=Time(sec=stamp[0], nanosec=stamp[1]), frame_id="world", id=name,
                      lifetime=Duration(sec=0, nanosec=0), frame_locked=False, metadata=[], arrows=[], cubes=list(cubes),
                      spheres=list(spheres), cylinders=[], lines=list(lines), triangles=[], texts=[], models=[])

    def build(f, s):
        level = Pose(position=P(x=0.0, y=0.0, z=0.0), orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0))
        arm = Line(type=0, pose=level, thickness=0.03, scale_invariant=False,
                   points=[P(x=f[3 * j], y=f[3 * j + 1], z=f[3 * j + 2]) for j in range(n_points)],
                   color=Color(r=0.6, g=0.6, b=0.65, a=1.0), colors=[], indices=np.zeros(0, np.uint32))
        entities = [entity("arm", s[0], lines=[arm])]
        at = 3 * n_points
        for i, (name, kind, size, rgba) in enumerate(parts, start=1):
            p = f[at:at + 7]
            shape = kind(pose=Pose(position=P(x=p[0], y=p[1], z=p[2]), orientation=Q(x=p[3], y=p[4], z=p[5], w=p[6])),
                         size=V(x=size[0], y=size[1], z=size[2]), color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))
            entities.append(entity(name, s[i], **({"cubes": [shape]} if kind is Cube else {"spheres": [shape]})))
            at += 7
        return T[foxglove_msgs.SCENE_UPDATE](deletions=[], entities=entities)

    return Layout(store, foxglove_msgs.SCENE_UPDATE, build, 3 * n_points + 7 * len(parts), 1 + len(parts))


class Topics:
    """The planned columns' channels in a foxglove Context (an MCAP writer's or the live server's).

    write(rows, t0_ns) logs the messages of rows (m, width): row = [k, the columns' values...];
    a column's messages go out on the rows whose k is a multiple of its `every`, the scene's on
    multiples of the scene's `every`; stamps are t0_ns + k dt. write_row (the live view) stamps
    each column with the tick its block last ran."""

    def __init__(self, plan: dict, context):
        import foxglove

        store = typestore()
        self.dt = plan["dt"]
        self._schemas: dict[str, object] = {}

        def channel(topic, msgtype):
            if msgtype not in self._schemas:
                text = store.generate_msgdef(msgtype, ros_version=2)[0]
                self._schemas[msgtype] = foxglove.Schema(name=msgtype, encoding="ros2msg", data=text.encode())
            return foxglove.Channel(topic, schema=self._schemas[msgtype], message_encoding="cdr", context=context,
                                    metadata={"offered_qos_profiles": QOS})

        self.columns = []  # (column, every, [(channel, layout, floats of values)])
        for col in plan["columns"]:
            parts = [(channel(topic, msgtype), layout, pick)
                     for (topic, msgtype), (layout, pick) in zip(topics_of(col), layouts(store, col))]
            self.columns.append((col, col["every"], parts))
        self._sent = [-1] * len(self.columns)  # write_row: the tick each column's last message was stamped with
        self.scene = plan.get("scene")
        if self.scene:
            from .scene import Scene

            self._rig = Scene(**self.scene["mount"])
            self._tf = (channel(TF_TOPIC, TF), tf_layout(store))
            self._tilt = (channel(TILT_TOPIC, FLOAT64), Layout(store, FLOAT64, lambda f, s: store.types[FLOAT64](data=f[0]), 1))
            n_points = self._rig.model.njoints  # the joint origins and the plate centre
            scene = scene_layout(store, n_points, self.scene["ball"] is not None, self.scene["target"] is not None)
            self._scene = (channel(SCENE_TOPIC, scene.msgtype), scene)

    def write_row(self, row: np.ndarray, t0_ns: int = 0) -> None:
        """The live view's row of tick k: each column whose block has run since the last row, its
        message stamped with the tick that block last ran (k - k mod its every, as the log
        stamps it: a 500 Hz signal's current value at a 30 Hz tick is from up to 2 ms before);
        the scene at k. Struct-packed, no numpy per message."""
        k = int(row[0])
        for n, (col, every, parts) in enumerate(self.columns):
            last = k - k % every
            if last == self._sent[n]:  # not computed again since it went out (a signal slower than the view)
                continue
            self._sent[n] = last
            ns = t0_ns + round(last * self.dt * 1e9)
            values = row[None, col["at"]:col["at"] + col["size"]]
            for ch, layout, pick in parts:
                ch.log(layout.encode_one(pick(values)[0], ns), log_time=ns)
        if self.scene:
            self._write_scene(row, t0_ns + round(k * self.dt * 1e9))

    def write(self, rows: np.ndarray, t0_ns: int = 0) -> None:
        rows = np.atleast_2d(rows)
        k = rows[:, 0].astype(np.int64)
        ns = t0_ns + np.round(k * (self.dt * 1e9)).astype(np.int64)
        streams = []  # per topic: (due rows mask, log, message bytes, size)
        for col, every, parts in self.columns:
            due = k % every == 0
            if not due.any():
                continue
            at, size = col["at"], col["size"]
            values = rows[due, at:at + size]
            for ch, layout, pick in parts:
                data = layout.encode(pick(values), ns[due]).tobytes()
                streams.append((due, ch.log, data, layout.size))
        scene_due = None
        if self.scene:
            scene_due = k % self.scene["every"] == 0
        cursor = [0] * len(streams)
        for i in range(k.size):
            stamp = int(ns[i])
            for j, (due, log, data, size) in enumerate(streams):
                if due[i]:
                    c = cursor[j]
                    log(data[c:c + size], log_time=stamp)
                    cursor[j] = c + size
            if scene_due is not None and scene_due[i]:
                self._write_scene(rows[i], stamp)

    def _write_scene(self, row: np.ndarray, ns: int) -> None:
        s = self.scene

        def value(name):
            at = s[name]
            return None if at is None else row[at:at + (6 if name == "q" else 2)]

        plate = self._rig.pose(value("q"))
        ball, target = value("ball"), value("target")
        tf_channel, tf = self._tf
        tf_channel.log(tf.encode_one(self._rig.frames(plate, ball), ns), log_time=ns)
        tilt_channel, tilt = self._tilt
        tilt_channel.log(tilt.encode_one([self._rig.tilt(plate)]), log_time=ns)
        scene_channel, scene = self._scene
        scene_channel.log(scene.encode_one(self._rig.shapes(plate, ball, target), ns), log_time=ns)
