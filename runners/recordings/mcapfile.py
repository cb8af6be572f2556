"""MCAP, the format of `plateflow run --log run.mcap`: a file read record by record, and a plateflow log
read back from it as the table of t and one array per column that the CSV log gives.

read_records(path) reads the data section in order with the mcap package's StreamReader, unpacking
each chunk; at the first record that is cut off (a chunk half written) it stops, and everything
before stays: every message of every complete chunk, with a Recovery saying how far it got. That
is the way back into a log whose writer died (SIGKILL, a power cut) before it wrote the summary and
the footer; indexed readers (rosbags', mcap's seeking reader) need the summary, this one does not.

read_mcap(path): runners.recordings.rostopics says what the topics hold; the file's
`plateflow.columns` metadata maps each column's first topic to its column, shape, kind and period
(`every` base ticks: a signal is logged on the ticks its block ran). The table's rows are the ticks
on which any column was logged, each column holding its latest value (as the CSV log writes it); a
log whose writer died reads up to its last complete chunk, and then only the rows every column due
had reached.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .rostopics import typestore


@dataclass
class Recovery:
    complete: bool  # the file ends with its footer: nothing was lost
    messages: int = 0
    first_ns: int = 0  # the log times of the first and the last message read
    last_ns: int = 0
    problem: str = ""  # why the reading stopped early

    def line(self, path) -> str:
        return (f"{path}: read {self.messages} messages, {(self.last_ns - self.first_ns) / 1e9:.3f} s from the first; "
                f"the file ends without its summary ({self.problem}: the writer did not finish)")


@dataclass
class StreamedMcap:
    schemas: dict = field(default_factory=dict)  # id -> (name, encoding, data)
    channels: dict = field(default_factory=dict)  # id -> (topic, schema id, message encoding)
    metadata: dict = field(default_factory=dict)  # name -> {key: value}
    messages: list = field(default_factory=list)  # (channel id, log time ns, data bytes), in file order
    recovery: Recovery = field(default_factory=lambda: Recovery(False))


def read_records(path) -> StreamedMcap:
    """Every record of the file up to its end or the first cut-off one; OSError if unreadable,
    ValueError if it is not MCAP at all."""
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    out = StreamedMcap()
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=False).records:
                if isinstance(record, Message):
                    out.messages.append((record.channel_id, record.log_time, record.data))
                elif isinstance(record, Channel):
                    out.channels[record.id] = (record.topic, record.schema_id, record.message_encoding)
                elif isinstance(record, Schema):
                    out.schemas[record.id] = (record.name, record.encoding, record.data)
                elif isinstance(record, Metadata):
                    out.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Footer):
                    out.recovery.complete = True
        except Exception as e:  # a record cut off: mcap's EndOfFile, or struct's and zstd's errors on a partial one
            if not out.messages and not out.channels:
                raise ValueError(f"{path}: not a readable MCAP file ({type(e).__name__}: {e})") from None
            out.recovery.problem = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
    out.recovery.messages = len(out.messages)
    out.recovery.first_ns = min((t for _, t, _ in out.messages), default=0)
    out.recovery.last_ns = max((t for _, t, _ in out.messages), default=0)
    if not out.recovery.complete and not out.recovery.problem:
        out.recovery.problem = "no footer"
    return out


def read_mcap(path) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """(t, {column: values (n, *shape)}, metadata) of a plateflow MCAP log, read record by record
    (read_records), so that the log of a run that died reads up to its last complete
    chunk: metadata["recovered"] then says how far. t in s from the stamps. ValueError on a
    file that is not one."""
    got = read_records(path)
    if "plateflow.columns" not in got.metadata:
        raise ValueError(f"{path}: not a plateflow log (no plateflow.columns metadata); replay a recording with --inputs")
    columns = {topic: json.loads(v) for topic, v in got.metadata["plateflow.columns"].items()}
    columns = dict(sorted(columns.items(), key=lambda item: item[1].get("index", 0)))  # the columns' order in the run
    meta = {k: json.loads(v) for k, v in got.metadata.get("plateflow", {}).items()}
    meta["units"] = {c["column"]: c.get("unit") for c in columns.values()}
    if not got.recovery.complete:
        meta["recovered"] = got.recovery.line(path)
    ts = typestore()
    channels = {cid: (topic, got.schemas[sid][0]) for cid, (topic, sid, _) in got.channels.items()}
    series: dict[str, dict[int, np.ndarray]] = {}
    parts: dict[tuple[str, int], int] = {}  # (column, stamp) -> its topics read (a ball has two)
    for cid, stamp, raw in got.messages:
        topic, msgtype = channels[cid]
        col = columns.get(topic)
        spec = col or next((c for first, c in columns.items() if topic == first + "/velocity"), None)
        if spec is None:
            continue
        msg = ts.deserialize_cdr(raw, msgtype)
        slot = series.setdefault(spec["column"], {})
        slot.setdefault(stamp, np.full(int(np.prod(spec["shape"])), np.nan))
        value = slot[stamp]
        parts[spec["column"], stamp] = parts.get((spec["column"], stamp), 0) + 1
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
        elif kind == "scalar":
            value[:] = msg.data
        else:
            value[:] = msg.data
    kinds = {c["column"]: c["kind"] for c in columns.values()}
    for name, slot in series.items():  # a value whose topics the writer did not all reach (a ball's point, not its velocity)
        for stamp in [k for k in slot if parts[name, k] < (2 if kinds[name] == "ball" else 1)]:
            del slot[stamp]
    stamps = np.array(sorted(set().union(*series.values())), np.int64) if series else np.zeros(0, np.int64)
    # a row after a stamp some column due at it did not reach (the writer died in between) is not whole: left out
    dt_ns = 1e9 / float(meta.get("rate_hz", 1e9))
    end = min((max(series.get(c["column"], {0: 0})) + c.get("every", 1) * dt_ns - 0.5 for c in columns.values()),
              default=0)
    stamps = stamps[stamps < end]
    t = stamps / 1e9
    out = {}
    for spec in columns.values():
        slot = series.get(spec["column"], {})
        shape = tuple(spec["shape"])
        own = np.array(sorted(slot), np.int64)
        held = np.searchsorted(own, stamps, side="right") - 1  # each row: the column's latest value at or before it
        values = np.array([slot[s] for s in own]).reshape((own.size, -1)) if own.size else np.zeros((0, int(np.prod(shape))))
        col = np.full((stamps.size, values.shape[1]), np.nan)
        col[held >= 0] = values[held[held >= 0]]
        out[spec["column"]] = col.reshape((stamps.size,) + shape)
    return t, out, meta
