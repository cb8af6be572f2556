"""Replay a ROS 2 recording (rosbag2 folder with sqlite3 or MCAP storage, or a bare .mcap file)
into a graph's inputs, on the recording's own time stamps.

A mapping names, per graph input, the topic it comes from (without one, input NAME reads /NAME,
and a 6-joint input q the arm's /joint_states when there is no /q): `TOPIC=INPUT`, `TOPIC.FIELD=INPUT`
(a numeric field or array, dotted: `/wrench.wrench.force.x`), and the sample's age and count:
`TOPIC:age=INPUT` (s since that topic's latest sample, as the DDS sources' `age`) and
`TOPIC:seq=INPUT` (samples so far, as their `seq`). Without a field, the message type says what
the value is: JointState positions matched to the input's joints by name (UR order), a point's,
vector's or quaternion's elements (a quaternion fills a 3 x 3 input as its rotation matrix),
a Float64MultiArray's data; a 4-element input from a PointStamped topic with a Vector3Stamped
TOPIC/velocity beside it (a ball state as `--log run.mcap` writes it) takes (x, y, xdot, ydot).

Time: the time stamp of a sample is its header stamp where the message has one (and it is not
0, ROS's "unset"), else the time it was recorded. Tick k of the graph is at t0 + k dt (t0 the
first sample of any mapped topic). Causal (the default): tick k gets the latest sample stamped
at or before it (within STAMP_SLACK_NS, the rounding of stamps written on the tick grid), as a
live graph would have had it; `nearest` (`--replay nearest`) takes the sample nearest the tick
instead (the earlier of two as near), one from the future only if less than half a tick ahead.
A sample is held until the next one; before a topic's first sample its input keeps the graph's
default, its age is NEVER s and its count 0. The run ends at the tick of the last sample, or
for a plateflow log of a run that ended, at its last tick before that run's end (run_end_ns):
the run's own ticks, not one more for joint states logged after its last 30 Hz tick. The
stamps may span at most MAX_TICKS ticks: more is a recording on two clocks (a topic on sim time
beside one on wall time), said so.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .csvfile import Replay
from .rostopics import JOINTS_TOPIC, UR_JOINT_NAMES, VECTOR, typestore

NEVER = 1e9  # s: the age of a topic that has not sent yet
MAX_SAMPLES = 10_000_000  # samples read from a recording, all topics together
MAX_TICKS = 10_000_000  # ticks a replay may span (a day at 100 Hz); the per-tick arrays are bounded by it
STAMP_SLACK_NS = 1_000  # a stamp this little after a tick counts as at it (stamps are whole ns)
ITEM = re.compile(r"^(?P<topic>/[A-Za-z0-9_/~{}]+)(?P<field>(?:\.[A-Za-z_]\w*)*)(?::(?P<meta>age|seq))?=(?P<input>[A-Za-z_]\w*)$")


@dataclass
class Source:
    topic: str
    field: list[str]
    meta: str | None  # age, seq or None: the value
    input: str


def parse_map(spec: str) -> list[Source]:
    """`/joint_states=q,/ball/position=meas,/ball/position:seq=seq` -> sources; ValueError on a bad item."""
    out = []
    for item in filter(None, (s.strip() for s in spec.split(","))):
        m = ITEM.match(item)
        if m is None:
            raise ValueError(f"--map {item!r}: expected TOPIC=INPUT, TOPIC.FIELD=INPUT, TOPIC:age=INPUT or TOPIC:seq=INPUT")
        out.append(Source(m["topic"], [f for f in m["field"].split(".") if f], m["meta"], m["input"]))
    seen = {}
    for s in out:
        if s.input in seen:
            raise ValueError(f"--map: input {s.input} is mapped twice ({seen[s.input]} and {s.topic})")
        seen[s.input] = s.topic
    return out


class StreamedRecording:
    """rosbags' Reader's few calls used here (connections, messages, close) over an MCAP file
    read record by record (runners.recordings.mcapfile.read_records): a recording whose writer died replays up to its
    last complete chunk, and `note` says how far."""

    @dataclass
    class Connection:
        topic: str
        msgtype: str
        msgdef: object

    def __init__(self, path):
        from types import SimpleNamespace

        from .mcapfile import read_records

        try:
            got = read_records(path)
        except OSError as e:
            raise ValueError(f"{path}: not a readable ROS 2 recording ({e.strerror or e})") from None
        except ValueError as e:
            raise ValueError(f"{path}: not a readable ROS 2 recording ({e})") from None
        self.note = "" if got.recovery.complete else got.recovery.line(path)
        self._by_id = {cid: self.Connection(topic, got.schemas[sid][0], SimpleNamespace(data=got.schemas[sid][2].decode()))
                       for cid, (topic, sid, _) in got.channels.items() if sid in got.schemas}
        self.connections = list(self._by_id.values())
        self._messages = got.messages

    def messages(self, connections):
        wanted = {id(c) for c in connections}
        for cid, recorded, raw in self._messages:
            conn = self._by_id.get(cid)
            if conn is not None and id(conn) in wanted:
                yield conn, recorded, raw

    def close(self) -> None:
        pass


def is_recording(path) -> bool:
    p = Path(path)
    return p.is_dir() or p.suffix in (".mcap", ".db3")


def _value(msg, msgtype: str, src: Source, shape: tuple, where: str) -> np.ndarray:
    """The input's value from one message."""
    size = int(np.prod(shape)) if shape else 1
    if src.field:
        v = msg
        for f in src.field:
            if not hasattr(v, f):
                raise ValueError(f"{where}: {msgtype} has no field {'.'.join(src.field)}")
            v = getattr(v, f)
        try:
            arr = np.asarray(v, float).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {msgtype} field {'.'.join(src.field)} is not numbers ({v!r:.40})") from None
    elif msgtype == "sensor_msgs/msg/JointState":
        index = {n: i for i, n in enumerate(msg.name)}
        names = UR_JOINT_NAMES if size == 6 else None
        if names is None or any(n not in index for n in names):
            missing = [n for n in (names or []) if n not in index]
            raise ValueError(f"{where}: the joint state lacks {', '.join(missing) or 'joints for a ' + str(size) + '-input'}"
                             f" (it names {', '.join(msg.name)})")
        arr = np.asarray([msg.position[index[n]] for n in names], float)
    elif hasattr(msg, "point"):
        arr = np.array([msg.point.x, msg.point.y, msg.point.z])[:size]
    elif hasattr(msg, "vector"):
        arr = np.array([msg.vector.x, msg.vector.y, msg.vector.z])[:size]
    elif hasattr(msg, "quaternion"):
        q = msg.quaternion
        import pinocchio as pin

        arr = (pin.Quaternion(q.w, q.x, q.y, q.z).toRotationMatrix().ravel() if size == 9
               else np.array([q.x, q.y, q.z, q.w])[:size])
    elif hasattr(msg, "data"):
        try:
            arr = np.asarray(msg.data, float).ravel()
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {msgtype}'s data is not numbers ({msg.data!r:.40}); map a numeric "
                             "TOPIC.FIELD=INPUT") from None
    else:
        raise ValueError(f"{where}: which field of {msgtype} is the input? (map TOPIC.FIELD=INPUT)")
    if arr.size != size:
        raise ValueError(f"{where}: {arr.size} values for an input of shape {list(shape)}")
    return arr.reshape(shape)


def _stamp(msg, recorded: int) -> int:
    h = getattr(msg, "header", None)
    stamp = h.stamp.sec * 1_000_000_000 + h.stamp.nanosec if h is not None else 0
    return stamp if stamp > 0 else recorded


def _ticks(stamps_ns: np.ndarray, t0: int, dt: float, rule: str) -> np.ndarray:
    """The tick each sample arrives at: the first tick at or after its stamp (causal), or the
    nearest one."""
    k = (stamps_ns - t0) / 1e9 / dt
    if rule == "nearest":
        return np.floor(k + 0.5).astype(np.int64)
    return np.ceil(k - STAMP_SLACK_NS / 1e9 / dt).astype(np.int64)


def _sample_at(stamps_ns: np.ndarray, t0: int, dt: float, n: int, rule: str) -> np.ndarray:
    """Per tick 0..n-1 the index of the sample it takes (-1: none yet), by the rule (the module
    docstring): causal the latest stamped at or before the tick (within STAMP_SLACK_NS); nearest
    the nearer of that one and the next, the next only if less than half a tick ahead."""
    at = np.arange(n) * dt * 1e9  # the ticks' times after t0, ns
    since = (stamps_ns - t0).astype(float)  # exact: whole ns, < 2^53
    before = np.searchsorted(since, at + STAMP_SLACK_NS, side="right") - 1
    if rule != "nearest":
        return before
    after = np.minimum(before + 1, len(stamps_ns) - 1)
    ahead = since[after] - at
    behind = np.where(before >= 0, at - since[np.maximum(before, 0)], np.inf)
    take = (after > before) & (ahead < 0.5 * dt * 1e9) & (ahead < behind)
    return np.where(take, after, before)


def run_end_ns(path) -> int | None:
    """When the run a plateflow MCAP log recorded ended, in ns on its stamps (metadata
    `plateflow.end`: the log's first tick's stamp plus its base ticks; on the wall clock the
    stamps are wall time), or None (a recording of another kind, a log cut short)."""
    if Path(path).suffix != ".mcap" or not Path(path).is_file():
        return None
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
        return int(meta["plateflow.end"]["end_ns"])
    except Exception:  # no summary, no such metadata: the recording's own samples decide
        return None


def read_recording(path, spec: str | None, inputs: dict[str, tuple], defaults: dict[str, np.ndarray],
                   dt: float, rule: str = "causal") -> Replay:
    """Per-tick values of the graph inputs from a recording; ValueError names the file, the
    topic and what is wrong. inputs: name -> shape; defaults: name -> the graph's default;
    rule: causal or nearest (the module docstring)."""
    if not Path(path).exists():
        raise ValueError(f"--inputs {path}: no such file or folder")
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_types_from_msg

    recovered = ""
    sources = parse_map(spec) if spec else [Source(f"/{n}", [], None, n) for n in inputs]
    for s in sources:
        if s.input not in inputs:
            raise ValueError(f"--map {s.topic}={s.input}: {s.input} is not an input of the graph "
                             f"(inputs: {', '.join(inputs) or 'none'})")
        if s.meta and inputs[s.input] != ():
            raise ValueError(f"--map {s.topic}:{s.meta}={s.input}: {s.input} has shape {list(inputs[s.input])}, "
                             f"a {s.meta} is a scalar")
    ts = typestore()
    try:
        reader = Reader(path)
        reader.open()
    except Exception as e:  # rosbags raises its own errors, and OSError / ValueError on a damaged file
        if Path(path).suffix != ".mcap":
            raise ValueError(f"{path}: not a readable ROS 2 recording ({e})") from None
        reader = StreamedRecording(path)  # an MCAP file without its summary: read as far as it goes
        if reader.note:
            recovered = reader.note
    try:
        conns = {c.topic: c for c in reader.connections}
        if not spec:  # a 6-joint input named q reads the arm's /joint_states, where a log or a robot has them
            for s in sources:
                if s.topic == "/q" and inputs[s.input] == (6,) and "/q" not in conns and JOINTS_TOPIC in conns:
                    s.topic = JOINTS_TOPIC
        topics = sorted({s.topic for s in sources})
        # a ball state (x, y, xdot, ydot) as plateflow logs it: a point, and its velocity on TOPIC/velocity
        paired = {s.topic + "/velocity" for s in sources if inputs[s.input] == (4,) and not s.field and not s.meta
                  and s.topic in conns and conns[s.topic].msgtype == "geometry_msgs/msg/PointStamped"
                  and conns.get(s.topic + "/velocity") and conns[s.topic + "/velocity"].msgtype == VECTOR}
        topics = sorted(set(topics) | paired)
        absent = [t for t in topics if t not in conns]
        if absent:
            raise ValueError(f"{path}: no topic {', '.join(absent)} in the recording "
                             f"(topics: {', '.join(sorted(conns)) or 'none'})")
        for t in topics:
            c = conns[t]
            if c.msgtype not in ts.types:
                try:
                    ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
                    ts.generate_msgdef(c.msgtype, ros_version=2)  # every type it refers to is known too
                except Exception:  # rosbags' parse errors, and KeyError for a type it refers to
                    raise ValueError(f"{path}: {t} has the unknown type {c.msgtype}, without a definition plateflow "
                                     "can read") from None
        samples: dict[str, list[tuple[int, object]]] = {t: [] for t in topics}
        count = 0
        for conn, recorded, raw in reader.messages(connections=[conns[t] for t in topics]):
            stamps = samples[conn.topic]
            try:
                msg = ts.deserialize_cdr(raw, conn.msgtype)
            except Exception as e:  # a truncated or foreign payload: rosbags raises what struct or numpy raise
                raise ValueError(f"{path}: {conn.topic} sample {len(stamps) + 1}: not a {conn.msgtype} ({e})") from None
            stamp = _stamp(msg, recorded)
            if stamps and stamp < stamps[-1][0]:
                raise ValueError(f"{path}: {conn.topic} sample {len(stamps) + 1}: its stamp goes back "
                                 f"{(stamps[-1][0] - stamp) / 1e9:.6f} s")
            stamps.append((stamp, msg))
            count += 1
            if count > MAX_SAMPLES:
                raise ValueError(f"{path}: more than {MAX_SAMPLES} samples on the mapped topics")
    finally:
        reader.close()
    empty = [t for t, s in samples.items() if not s]
    if empty:
        raise ValueError(f"{path}: no messages on {', '.join(empty)}")
    first = {t: s[0][0] for t, s in samples.items()}
    final = {t: s[-1][0] for t, s in samples.items()}
    t0 = min(first.values())
    last = max(final.values())
    span = (last - t0) / 1e9
    if span / dt > MAX_TICKS:
        a, b = min(first, key=first.get), max(final, key=final.get)
        raise ValueError(f"{path}: the mapped topics' stamps span {span:.6g} s ({a} from {first[a] / 1e9:.6f} s, "
                         f"{b} to {final[b] / 1e9:.6f} s), more than {MAX_TICKS} ticks of {dt:g} s: two clocks in one "
                         "recording (a topic on sim time or unstamped beside one on wall time)?")
    n = int(_ticks(np.array([last]), t0, dt, rule)[0]) + 1
    end_ns = run_end_ns(path)
    if end_ns is not None:  # a plateflow log of a run that ended: its ticks, not one more for its last samples
        n = max(1, min(n, int(np.ceil((end_ns - t0) / 1e9 / dt - 1e-6))))
    values = {}
    for src in sources:
        shape = inputs[src.input]
        rows = samples[src.topic]
        ticks = _ticks(np.array([s for s, _ in rows], dtype=np.int64), t0, dt, rule)
        col = np.empty((n,) + shape)
        if src.meta == "seq":
            col[:] = np.searchsorted(ticks, np.arange(n), side="right")
        elif src.meta == "age":
            idx = np.searchsorted(ticks, np.arange(n), side="right") - 1
            since = np.array([s - t0 for s, _ in rows]) / 1e9  # s after t0: exact in ns before the division
            col[:] = np.where(idx >= 0, np.arange(n) * dt - since[np.maximum(idx, 0)], NEVER)
            col[:] = np.maximum(col, 0.0)
        else:
            conn_type = conns[src.topic].msgtype
            if src.topic + "/velocity" in paired:
                speed = {stamp: (m.vector.x, m.vector.y) for stamp, m in samples[src.topic + "/velocity"]}
                if any(stamp not in speed for stamp, _ in rows):
                    raise ValueError(f"{path}: {src.topic}/velocity lacks samples at the stamps of {src.topic}")
                vals = [np.array([m.point.x, m.point.y, *speed[stamp]]) for stamp, m in rows]
            else:
                vals = [_value(m, conn_type, src, shape, f"{path}: {src.topic} sample {i + 1}")
                        for i, (_, m) in enumerate(rows)]
            idx = _sample_at(np.array([s for s, _ in rows], dtype=np.int64), t0, dt, n, rule)
            table = np.array([np.broadcast_to(defaults[src.input], shape)] + vals, float)
            col[:] = table[idx + 1]
        values[src.input] = col
    notes = [f"{path}: {len(samples[t])} samples on {t}" for t in topics if t not in paired] + (
        [recovered] if recovered else [])
    return Replay(np.arange(n) * dt, values, [i for i in inputs if i not in values], 0, notes)
