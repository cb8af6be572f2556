"""The log writer process: rows of a run's signals from stdin to a CSV or MCAP file (runners.recordings.signallog).

stdin carries frames, each an 8-byte little-endian length and its bytes: first the plan (JSON:
the columns, their periods and places in the row, the format, the path, the run's metadata),
then blocks of rows (float64, `width` per row: k, then the values; at least two, 16 bytes), and
from a run that ended, a last frame of 8 bytes, its base ticks (int64). The writer imports what
either format needs while it waits for the plan (the run is loading its graph then, on the
other core), and writes each block as it comes, so that when the run ends only its last block
and the file's summary are left to do: what the user waits for is the whole process. At the
end of stdin (the run closed the log, or died) the file is finished: an MCAP file gets its
summary, so a killed run's log is whole up to the last rows the run sent; a partial frame is
dropped. Errors go to stderr, one line naming the file, and exit status 1.

Run as `python -m plateflow.runners.recordings.writer` (SignalLog starts it).
"""

from __future__ import annotations

import json
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

CHUNK_BYTES = 256 * 1024  # an MCAP chunk is written when this much is buffered (before compression)


class CsvSink:
    """`t`, then NAME for a scalar and NAME[i] for element i (C order), one row per logged tick,
    floats as repr writes them (they read back bit for bit)."""

    def __init__(self, plan: dict):
        from .csvfile import columns

        self._f = open(plan["path"], "w", newline="")
        self._dt = plan["dt"]
        self._width = 1 + sum(c["size"] for c in plan["columns"])
        self._f.write(",".join(["t"] + [h for c in plan["columns"] for h in columns(c["column"], tuple(c["shape"]))]) + "\r\n")

    def write(self, rows: np.ndarray) -> None:
        dt = self._dt
        self._f.write("".join(",".join([repr(r[0] * dt), *map(repr, r[1:])]) + "\r\n"
                              for r in rows[:, :self._width].tolist()))
        self._f.flush()  # whole rows on disk: a writer killed later leaves no half row

    def close(self, ticks: int | None = None) -> None:
        self._f.close()


class McapSink:
    """ROS 2 messages (runners.recordings.rostopics) in an MCAP file by foxglove-sdk's writer: profile ros2,
    zstd chunks of CHUNK_BYTES, indexed. Metadata `plateflow` keeps the run (graph, overrides,
    seed, rate); `plateflow.columns` maps each column's first topic to its column, shape, kind
    and period, so that runners.recordings.mcapfile.read_mcap gives the CSV's table back."""

    def __init__(self, plan: dict):
        import foxglove
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        from .rostopics import Topics, topics_of

        self._context = foxglove.Context()
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="ros2", chunk_size=CHUNK_BYTES,
                                   compression_threads=0)  # in this process's thread: the run keeps its core
        self._writer = foxglove.open_mcap(plan["path"], allow_overwrite=True, context=self._context, writer_options=options)
        self._writer.write_metadata("plateflow", {k: json.dumps(v) for k, v in plan["metadata"].items()})
        self._writer.write_metadata("plateflow.columns", {
            topics_of(c)[0][0]: json.dumps({"column": c["column"], "shape": c["shape"], "kind": c["kind"], "every": c["every"],
                                          "index": i, "unit": c["unit"]})
            for i, c in enumerate(plan["columns"])})
        self._topics = Topics(plan, self._context)
        self._t0, self._dt = plan["t0_ns"], plan["dt"]

    def write(self, rows: np.ndarray) -> None:
        self._topics.write(rows, self._t0)

    def close(self, ticks: int | None = None) -> None:
        if ticks is not None:  # the run's end (its last tick is not always a logged one), on the log's stamps
            end_ns = self._t0 + round(ticks * self._dt * 1e9)
            self._writer.write_metadata("plateflow.end", {"ticks": str(ticks), "end_ns": str(end_ns)})
        self._writer.close()


class Holder:
    """Each signal between the ticks it was logged on holds its last value: the run fills a row's
    places only for the signals logged on its tick (k a multiple of their `every`)."""

    def __init__(self, plan: dict):
        import numpy as np

        self._places = [(c["every"], c["at"], c["at"] + c["size"]) for c in plan["columns"] + plan["extra"]]
        self._last = np.full(plan["width"], np.nan)

    def fill(self, rows: np.ndarray) -> np.ndarray:
        import numpy as np

        k = rows[:, 0].astype(np.int64)
        index = np.arange(k.size)
        for every, a, b in self._places:
            due = np.maximum.accumulate(np.where(k % every == 0, index, -1))  # the latest row that logged it
            block = rows[:, a:b]
            rows[:, a:b] = np.where((due >= 0)[:, None], block[np.maximum(due, 0)], self._last[a:b])
            self._last[a:b] = rows[-1, a:b]
        return rows


def _frames(stream):
    """The frames of stream, up to its end (a partial last frame is dropped)."""
    while True:
        head = stream.read(8)
        if len(head) < 8:
            return
        n = int.from_bytes(head, "little")
        data = stream.read(n)
        if len(data) < n:
            return
        yield data


def _preload() -> None:
    """What writing either format imports (numpy, the ROS 2 messages and the scene's kinematics,
    foxglove's MCAP writer), done while the run loads its graph."""
    import foxglove.mcap  # noqa: F401
    import numpy  # noqa: F401

    from . import csvfile, rostopics, scene  # noqa: F401

    rostopics.typestore()


def main() -> int:
    os.nice(10)  # the run before its log, where both want one core
    _preload()
    frames = _frames(sys.stdin.buffer)
    header = next(frames, None)
    if header is None:
        return 0
    plan = json.loads(header)
    import numpy as np

    sink = held = ticks = None
    try:
        sink = (McapSink if plan["format"] == "mcap" else CsvSink)(plan)
        held = Holder(plan)
        for data in frames:
            if len(data) == 8:  # the run ended after this many ticks
                ticks = int.from_bytes(data, "little")
                continue
            sink.write(held.fill(np.frombuffer(data, np.float64).reshape(-1, plan["width"]).copy()))
    except Exception as e:  # a file that cannot be written, a full disk: said, and closed as far as it got
        print(f"{plan['path']}: writing the log failed: {e}", file=sys.stderr)
        if sink is not None:
            sink.close()
        return 1
    sink.close(ticks)
    return 0


if __name__ == "__main__":
    sys.exit(main())
