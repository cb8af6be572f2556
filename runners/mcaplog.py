"""Run logs as MCAP in ROS 2's own encoding, which Foxglove, PlotJuggler and `ros2 bag` open.

The container is the mcap package's writer (chunked, compressed, indexed); each message is CDR
serialised by rosbags from the ROS 2 Humble definitions, and each schema is the ros2msg text
of the same definitions. A logged signal becomes a topic by its shape and unit:

- 6 joints in rad (rad/s): `sensor_msgs/msg/JointState`, the UR joint names, position (velocity);
- a ball state (x, y, xdot, ydot) in (m, m, m/s, m/s): `geometry_msgs/msg/PointStamped` (x, y, 0)
  and, on TOPIC/velocity, `geometry_msgs/msg/Vector3Stamped` (xdot, ydot, 0), frame `plate`;
- a position of 2 or 3 elements in m: `geometry_msgs/msg/PointStamped`, frame `plate`;
- a 3 x 3 rotation: `geometry_msgs/msg/QuaternionStamped` (x, y, z, w), frame `world`;
- anything else: `std_msgs/msg/Float64MultiArray`, its layout giving the shape.

The topic is the column name with dots as slashes (`ctl.pid_x.u` -> /ctl/pid_x/u). Every
message's log time, publish time and header stamp is the run's clock: simulated seconds from 0
in simulation, on the robot the wall time of the run's tick grid (McapLog). The file's metadata record `plateflow` keeps the graph,
the overrides, the seed and the base rate; `plateflow.columns` maps each topic back to its CSV
columns, so that `read_log` gives the same table from either file.
"""

from __future__ import annotations

import json
import re
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from plateflow.blocks.models.urdf_from_dh import JOINTS

UR_JOINT_NAMES = [f"{j}_joint" for j in JOINTS]
BALL_UNITS = ("m", "m", "m/s", "m/s")
JOINT_STATE = "sensor_msgs/msg/JointState"
POINT = "geometry_msgs/msg/PointStamped"
VECTOR = "geometry_msgs/msg/Vector3Stamped"
QUATERNION = "geometry_msgs/msg/QuaternionStamped"
ARRAY = "std_msgs/msg/Float64MultiArray"
CHUNK_BYTES = 256 * 1024  # a chunk is written when this much is buffered: what a killed run can lose at most


def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def topic_name(column: str) -> str:
    """/a/b/c from a column or dotted signal name a.b.c (ROS names: letters, digits, _ and /)."""
    name = re.sub(r"[^A-Za-z0-9_/]", "_", column.replace(".", "/"))
    return "/" + (name if name[:1].isalpha() else "_" + name)


@dataclass
class Channel:
    """One logged signal's topics and how its value becomes their messages."""

    column: str
    shape: tuple
    kind: str  # joints, joint_speeds, ball, point, rotation, array
    topics: list[tuple[str, str]]  # (topic, message type)


def channel(column: str, shape: tuple, unit: tuple | None) -> Channel:
    unit = tuple(unit) if unit else ()
    topic = topic_name(column)
    if shape == (6,) and set(unit) == {"rad"}:
        return Channel(column, shape, "joints", [(topic, JOINT_STATE)])
    if shape == (6,) and set(unit) == {"rad/s"}:
        return Channel(column, shape, "joint_speeds", [(topic, JOINT_STATE)])
    if shape == (4,) and unit == BALL_UNITS:
        return Channel(column, shape, "ball", [(topic, POINT), (topic + "/velocity", VECTOR)])
    if shape in ((2,), (3,)) and set(unit) == {"m"}:
        return Channel(column, shape, "point", [(topic, POINT)])
    if shape == (3, 3):
        return Channel(column, shape, "rotation", [(topic, QUATERNION)])
    return Channel(column, shape, "array", [(topic, ARRAY)])


class McapLog:
    """Write the named signals, one set of messages per call, as ROS 2 messages in an MCAP file.

    `write(t, values)` has CsvLog's signature; t is in s. With `wall_clock` (a run on the robot)
    the stamps are the wall time of the first write plus t: the tick grid on the wall clock, so
    that a replay puts every row back on the tick that wrote it (a deadline the run missed
    shifts the later stamps by its period; the run's report counts them). Messages are written
    as they come, in chunks of CHUNK_BYTES (before compression): a run that dies keeps every
    complete chunk, which runners.mcapstream reads back without the summary.
    """

    def __init__(self, path, names: list[str], shapes: list[tuple], units: list, metadata: dict,
                 wall_clock: bool = False):
        from mcap.writer import CompressionType, Writer

        self._ts = typestore()
        self._types = self._ts.types
        self._f = open(path, "wb")
        self._w = Writer(self._f, compression=CompressionType.ZSTD, chunk_size=CHUNK_BYTES)
        self._w.start(profile="ros2", library="plateflow (mcap, rosbags CDR)")
        self.channels = [channel(n, tuple(s), u) for n, s, u in zip(names, shapes, units)]
        schema_ids: dict[str, int] = {}
        self._ids: list[list[int]] = []
        for ch in self.channels:
            ids = []
            for topic, msgtype in ch.topics:
                if msgtype not in schema_ids:
                    text = self._ts.generate_msgdef(msgtype, ros_version=2)[0]
                    schema_ids[msgtype] = self._w.register_schema(msgtype, "ros2msg", text.encode())
                ids.append(self._w.register_channel(topic, "cdr", schema_ids[msgtype]))
            self._ids.append(ids)
        self._w.add_metadata("plateflow", {k: json.dumps(v) for k, v in metadata.items()})
        self._w.add_metadata("plateflow.columns", {
            topic: json.dumps({"column": ch.column, "shape": list(ch.shape), "kind": ch.kind})
            for ch in self.channels for topic, _ in ch.topics[:1]})
        self._wall = wall_clock
        self._t0_ns = None  # wall time (ns) of t = 0, from the first write
        T = self._types
        self._Time, self._Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
        self._empty = np.zeros(0)

    @classmethod
    def of_graph(cls, path, graph, pairs: list[tuple[str, str]], metadata: dict, wall_clock: bool = False) -> McapLog:
        """A log of the graph's signals: pairs of (column, dotted signal name), shapes and units from the graph."""
        return cls(path, [c for c, _ in pairs], [graph.shape(s) for _, s in pairs], [graph.unit(s) for _, s in pairs],
                   metadata, wall_clock)

    def _header(self, ns: int, frame: str):
        return self._Header(stamp=self._Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id=frame)

    def write(self, t: float, values) -> None:
        if self._wall and self._t0_ns is None:
            self._t0_ns = time.time_ns() - round(t * 1e9)
        ns = round(t * 1e9) + (self._t0_ns if self._wall else 0)
        T, ser, empty = self._types, self._ts.serialize_cdr, self._empty
        for ch, ids, v in zip(self.channels, self._ids, values):
            v = np.asarray(v, float)
            kind = ch.kind
            if kind == "joints" or kind == "joint_speeds":
                pos, vel = (v, empty) if kind == "joints" else (empty, v)
                msgs = [(JOINT_STATE, T[JOINT_STATE](header=self._header(ns, ""), name=UR_JOINT_NAMES, position=pos,
                                                     velocity=vel, effort=empty))]
            elif kind == "ball":
                msgs = [(POINT, T[POINT](header=self._header(ns, "plate"),
                                         point=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=0.0))),
                        (VECTOR, T[VECTOR](header=self._header(ns, "plate"),
                                           vector=T["geometry_msgs/msg/Vector3"](x=v[2], y=v[3], z=0.0)))]
            elif kind == "point":
                z = v[2] if v.size == 3 else 0.0
                msgs = [(POINT, T[POINT](header=self._header(ns, "plate"),
                                         point=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=z)))]
            elif kind == "rotation":
                x, y, z, w = pin.Quaternion(v).coeffs().tolist()
                msgs = [(QUATERNION, T[QUATERNION](header=self._header(ns, "world"),
                                                   quaternion=T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)))]
            else:
                dims = [T["std_msgs/msg/MultiArrayDimension"](label=f"{ch.column}[{i}]", size=n,
                                                               stride=int(np.prod(ch.shape[i:])))
                        for i, n in enumerate(ch.shape)]
                layout = T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=0)
                msgs = [(ARRAY, T[ARRAY](layout=layout, data=v.ravel()))]
            for cid, (msgtype, msg) in zip(ids, msgs):
                self._w.add_message(cid, log_time=ns, data=ser(msg, msgtype), publish_time=ns)

    def close(self) -> None:
        self._w.finish()
        self._f.close()


def read_mcap(path) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """(t, {column: values (n, *shape)}, metadata) of a plateflow MCAP log, read record by record
    (runners.mcapstream), so that the log of a run that died reads up to its last complete
    chunk: metadata["recovered"] then says how far. t in s from the stamps. ValueError on a
    file that is not one."""
    from . import mcapstream

    got = mcapstream.read(path)
    if "plateflow.columns" not in got.metadata:
        raise ValueError(f"{path}: not a plateflow log (no plateflow.columns metadata); replay a recording with --inputs")
    columns = {topic: json.loads(v) for topic, v in got.metadata["plateflow.columns"].items()}
    meta = {k: json.loads(v) for k, v in got.metadata.get("plateflow", {}).items()}
    if not got.recovery.complete:
        meta["recovered"] = got.recovery.line(path)
    ts = typestore()
    channels = {cid: (topic, got.schemas[sid][0]) for cid, (topic, sid, _) in got.channels.items()}
    series: dict[str, dict[int, np.ndarray]] = {}
    for cid, stamp, raw in got.messages:
        topic, msgtype = channels[cid]
        col = columns.get(topic)
        spec = col or next((c for c in columns.values() if topic == topic_name(c["column"]) + "/velocity"), None)
        if spec is None:
            continue
        msg = ts.deserialize_cdr(raw, msgtype)
        slot = series.setdefault(spec["column"], {})
        slot.setdefault(stamp, np.full(int(np.prod(spec["shape"])), np.nan))
        value = slot[stamp]
        kind = spec["kind"]
        if kind == "joints":
            value[:] = msg.position
        elif kind == "joint_speeds":
            value[:] = msg.velocity
        elif kind == "ball" and col is None:
            value[2:] = msg.vector.x, msg.vector.y
        elif kind in ("ball", "point"):
            value[:2] = msg.point.x, msg.point.y
            if value.size == 3:
                value[2] = msg.point.z
        elif kind == "rotation":
            q = msg.quaternion
            value[:] = pin.Quaternion(q.w, q.x, q.y, q.z).toRotationMatrix().ravel()
        else:
            value[:] = msg.data
    # a stamp only some topics reached before the writer died is not a whole row: left out
    stamps = sorted(set.intersection(*(set(slot) for slot in series.values()))) if series else []
    t = np.array(stamps, float) / 1e9
    out = {}
    for spec in columns.values():
        slot = series.get(spec["column"], {})
        shape = tuple(spec["shape"])
        out[spec["column"]] = np.array([slot.get(s, np.full(int(np.prod(shape)), np.nan)) for s in stamps]).reshape(
            (len(stamps),) + shape)
    return t, out, meta
