"""A plateflow MCAP log read back: the table of t and one array per column, as the CSV log gives it.

runners.rostopics says what the topics hold; the file's `plateflow.columns` metadata maps each
column's first topic to its column, shape, kind and period (`every` base ticks: a signal is
logged on the ticks its block ran). The table's rows are the ticks on which any column was
logged, each column holding its latest value (as the CSV log writes it). The file is read record
by record (runners.mcapstream), so the log of a run whose writer died reads up to its last
complete chunk, and then only the rows every column due had reached.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin

from .rostopics import typestore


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
