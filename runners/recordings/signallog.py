"""`plateflow run --log`: the run's signals written by a second process, so the run loop only copies numbers.

A log records each signal on the ticks its block ran (a 30 Hz controller's output 30 times a
second, the 500 Hz plant's 500), or every tick of `--log-rate`. The run loop's observer copies
the tick's values into a row of a preallocated buffer ([k, values...]); a full buffer goes down a
pipe to `python -m plateflow.runners.recordings.writer`, which writes the CSV (one row per logged tick,
the slower signals held) or the MCAP file (runners.recordings.rostopics: each signal on its own ticks, /tf
and the 3D scene) and compresses it, on the other core. The writer runs in its own session: it
outlives a run killed by SIGKILL or Ctrl-C, reads to the end of the pipe and closes the file
with its summary, so a killed run's log holds every row the run flushed: rows go down the pipe
at least every FLUSH_S of wall time (SIM_FLUSH_S on the simulated clock, whose plan goes at
once: the writer keeps pace, and a run's close waits for little; checked every CHECK_ROWS
rows), so that at most that much is lost, and a run killed in its first second leaves its log. A
writer that fails (a full disk) ends logging, not the run: close() raises OSError with its message.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from plateflow.graph import Graph

from .rostopics import JOINTS_TOPIC, kind_of, topic_name

FLUSH_ROWS = 4096  # rows per write down the pipe on the simulated clock
FLUSH_S = 0.25  # s: rows are sent at least this often (wall time)
SIM_FLUSH_S = 0.05  # s of wall time, on the simulated clock: the writer keeps pace, and little is left at close
CHECK_ROWS = 64  # on the simulated clock the wall time is looked at every this many rows
SCENE_HZ = 30.0  # Hz: /tf, /plate/tilt and /scene of an MCAP log, on the nearest multiple of the base tick (or of --log-rate's)
PIPE_BYTES = 1 << 20  # the pipe's capacity (Linux F_SETPIPE_SZ), so that a flush rarely waits for the writer
MAX_QUEUED = 256 << 20  # bytes of rows held for a writer that lags; beyond, the run waits for it
CLOSE_TIMEOUT_S = 120.0  # close() waits this long for the writer to finish the file


def start_writer() -> subprocess.Popen:
    """A log writer process, waiting for its plan: started before the graph is loaded, its
    imports (0.5-1 s) are done by the time the run starts."""
    return subprocess.Popen([sys.executable, "-m", "plateflow.runners.recordings.writer"], stdin=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)


def _source(graph: Graph, name: str) -> tuple[str, int | None, int]:
    """(signal, element, period in base ticks of the block that computes it) of a dotted name."""
    s = graph.sched
    w = s.outputs.get(name) or s.ports.get(name)
    sig, index = (w.signal, w.index) if w is not None else (s.signals[name], None)
    return sig.name, index, s.every[sig.block.name] if sig.block is not None else 1


def _first(graph: Graph, types: tuple[str, ...], port: str, fallback: str) -> str | None:
    """The first block of these types' output `port`, else the graph input `fallback` (a controller graph's q, X, r)."""
    for t in types:
        for b in graph.sched.blocks:
            if b.type_name == t:
                return f"{b.name}.{port}"
    return fallback if fallback in graph.input_specs else None


def scene_sources(graph: Graph) -> dict:
    """What the 3D scene is drawn from: the arm's joints, the ball, the target (dotted names or
    None) and the plate mount ({plate_offset, plate_rpy}, or {} for the URDF's own)."""
    mount = next((b for b in graph.sched.blocks if b.type_name in ("kinematics", "plate_motion")), None)
    return {"q": _first(graph, ("arm_firmware", "ros2_joint_states"), "q", "q"),
            "ball": _first(graph, ("ball_on_plate", "ball_estimator"), "X", "X"),
            "target": _first(graph, ("reference",), "r", "r"),
            "mount": {} if mount is None else {"plate_offset": list(map(float, mount.plate_offset)),
                                                "plate_rpy": list(map(float, mount.plate_rpy))}}


def plan(graph: Graph, pairs: list[tuple[str, str]], every: int | None = None, scene: bool = False) -> dict:
    """What a log of (column, signal) pairs records: each column's shape, unit, message kind,
    topic, period (`every` base ticks, else its block's) and place in the row; with `scene`,
    the scene's sources' places (added to the row when no column is one)."""
    columns, at, by_source = [], 1, {}
    q = scene_sources(graph)["q"] if scene else None
    q_source = _source(graph, q)[:2] if q else None
    for col, sig in pairs:
        shape, unit = tuple(graph.shape(sig)), graph.unit(sig)
        name, index, period = _source(graph, sig)
        size = int(np.prod(shape)) if shape else 1
        kind = kind_of(shape, unit)
        topic = JOINTS_TOPIC if kind == "joints" and (name, index) == q_source and JOINTS_TOPIC not in [
            c["topic"] for c in columns] else topic_name(col)
        columns.append({"column": col, "signal": sig, "shape": list(shape), "unit": list(unit) if unit else None,
                        "kind": kind, "topic": topic, "every": every or period, "at": at, "size": size})
        by_source.setdefault((name, index), at)
        at += size
    out = {"dt": graph.dt, "rate_hz": graph.rate, "columns": columns, "extra": [], "scene": None}
    if scene and q:
        src = scene_sources(graph)
        places = {}
        for role in ("q", "ball", "target"):
            if src[role] is None:
                places[role] = None
                continue
            key = _source(graph, src[role])[:2]
            if key not in by_source:
                n = int(np.prod(graph.shape(src[role])))
                out["extra"].append({"signal": src[role], "shape": list(graph.shape(src[role])), "at": at, "size": n})
                by_source[key] = at
                at += n
            places[role] = by_source[key]
        # the scene on the base ticks nearest SCENE_HZ (the 30 Hz tick of a 1500 Hz schedule, 50 base
        # ticks, not the 500 Hz plant's 51), its sources as last logged; with --log-rate, on its rows
        grid = every or 1
        places["every"] = grid * max(1, round(graph.rate / SCENE_HZ / grid))
        places["mount"] = src["mount"]
        out["scene"] = places
    out["width"] = at
    return out


def row_slots(graph: Graph, p: dict) -> list[tuple[int | slice, object]]:
    """(place in the row, reader) of each of plan p's signals: row[place] = read() fills a row."""
    out = []
    for c in p["columns"] + p["extra"]:
        read = graph.reader(c["signal"])
        if len(c["shape"]) > 1:  # a matrix goes into the row flat (C order)
            read = (lambda r: lambda: r().ravel())(read)
        out.append((c["at"] if c["shape"] == [] else slice(c["at"], c["at"] + c["size"]), read))
    return out


def observer_periods(p: dict) -> list[int]:
    """The periods at which a log of plan p needs a row: its columns' and its scene's."""
    return sorted({c["every"] for c in p["columns"]} | ({p["scene"]["every"]} if p["scene"] else set()))


class SignalLog:
    """A CSV or MCAP log of a graph's signals, written by runners.recordings.writer in a second process.

    One observer per period of the log's signals copies the signals of that period into the
    row of tick k (the writer holds each signal between the ticks it was logged on). Rows go
    down the pipe without waiting: what the pipe cannot take yet stays queued in memory (at
    most MAX_QUEUED bytes, then the run waits for the writer), so a writer still starting up or
    busy compressing never stalls a tick."""

    def __init__(self, path, graph: Graph, pairs: list[tuple[str, str]], metadata: dict, wall_clock: bool = False,
                 every: int | None = None, writer: subprocess.Popen | None = None):
        path = str(path)
        fmt = "mcap" if path.endswith(".mcap") else "csv"
        self.path, self.plan = path, plan(graph, pairs, every, scene=fmt == "mcap")
        self.plan.update(format=fmt, path=os.path.abspath(path), metadata=metadata, wall_clock=wall_clock, t0_ns=0)
        scene_every = self.plan["scene"]["every"] if self.plan["scene"] else None
        for e in self.plan["extra"]:
            e["every"] = scene_every
        width = self.plan["width"]
        groups: dict[int, list] = {}
        self._store = graph.slot(self.plan["columns"][0]["signal"])[0]
        for c in self.plan["columns"] + self.plan["extra"]:
            _, slot, index = graph.slot(c["signal"])
            place = c["at"] if c["shape"] == [] else slice(c["at"], c["at"] + c["size"])
            groups.setdefault(c["every"], []).append((place, (slot, index, len(c["shape"]) > 1)))
        self._rows = max(1, min(FLUSH_ROWS, math.ceil(FLUSH_S * graph.rate / min(observer_periods(self.plan))))) \
            if wall_clock else FLUSH_ROWS
        self._buf = np.zeros((self._rows, width))
        self._every_s = FLUSH_S if wall_clock else SIM_FLUSH_S
        self._at = [-1, -1, None, time.monotonic() + self._every_s]  # the current row: its tick, its index in the buffer,
        # the row; and when the rows go down the pipe at the latest
        self._sent_header = False
        self._wall = wall_clock
        self._dt = graph.dt
        self._queued: list[memoryview] = []
        self._queued_bytes = 0
        self.error: str | None = None
        self.rows = 0  # rows logged so far
        self._proc = writer or start_writer()
        self._fd = self._proc.stdin.fileno()
        os.set_blocking(self._fd, False)
        try:
            import fcntl

            fcntl.fcntl(self._fd, 1031, PIPE_BYTES)  # F_SETPIPE_SZ
        except OSError:  # above /proc/sys/fs/pipe-max-size: the default capacity
            pass
        self._observers = [(e, self._sampler(slots)) for e, slots in sorted(groups.items())]  # the scene's ticks are rows already
        if not wall_clock:  # the plan now (its t0 is 0): the writer opens the file while the run starts
            self._flush(0)

    def observers(self) -> list[tuple[int, object]]:
        return list(self._observers)

    def _sampler(self, slots):
        """sample(k): the signals of one period into the row of tick k, as straight-line code
        reading the graph's signal store (no per-signal call or loop); a new tick takes the
        buffer's next row (a view made once), a full buffer is flushed first."""
        lines, env = [], {"at": self._at, "rows": list(self._buf), "R": self._rows, "flush": self._flush,
                          "first": self._first_row, "S": self._store, "now": time.monotonic, "C": CHECK_ROWS - 1}
        for place, (slot, index, flat) in slots:
            value = f"S[{slot}]" + (f"[{index}]" if index is not None else "") + (".ravel()" if flat else "")
            target = f"{place}" if isinstance(place, int) else f"{place.start}:{place.stop}"
            lines.append(f"    row[{target}] = {value}")
        code = ("def sample(k):\n"
                "    if k == at[0]:\n"
                "        row = at[2]\n"
                "    else:\n"
                "        if at[0] < 0:\n"
                "            first(k)\n"
                "        n = at[1] + 1\n"
                "        if n == R or (not n & C and now() >= at[3]):\n"
                "            flush(n)\n"
                "            n = 0\n"
                "        row = rows[n]\n"
                "        row[0] = k\n"
                "        at[0] = k\n"
                "        at[1] = n\n"
                "        at[2] = row\n" + "\n".join(lines) + "\n")
        exec(compile(code, f"<log sampler {self.path}>", "exec"), env)
        return env["sample"]

    def _first_row(self, k: int) -> None:
        """On the wall clock, the wall time of tick 0: stamps are the tick grid on the wall clock."""
        if self._wall:
            self.plan["t0_ns"] = time.time_ns() - round(k * self._dt * 1e9)

    def _send(self, data: bytes, wait: bool = False) -> None:
        """Queue data for the writer and send what the pipe takes now (all of it, with wait)."""
        if self.error is not None:
            return
        if data:
            self._queued.append(memoryview(data))
            self._queued_bytes += len(data)
        wait = wait or self._queued_bytes > MAX_QUEUED
        if wait:
            os.set_blocking(self._fd, True)
        try:
            while self._queued:
                view = self._queued[0]
                sent = os.write(self._fd, view)
                self._queued_bytes -= sent
                if sent == len(view):
                    self._queued.pop(0)
                else:
                    self._queued[0] = view[sent:]
        except BlockingIOError:  # the pipe is full: the rest goes with a later flush
            pass
        except OSError as e:  # the writer is gone: logging ends, the run goes on
            self.error = f"the log writer stopped ({e.strerror or e})"
            self._queued.clear()
        finally:
            if wait:
                os.set_blocking(self._fd, False)

    def _flush(self, n: int, wait: bool = False) -> None:
        if not self._sent_header:
            self._sent_header = True
            header = json.dumps(self.plan).encode()
            self._send(len(header).to_bytes(8, "little") + header)
        self._at[3] = time.monotonic() + self._every_s
        if n:
            self.rows += n
            self._send((n * self._buf.shape[1] * 8).to_bytes(8, "little") + self._buf[:n].tobytes(), wait)
        elif wait:
            self._send(b"", wait)

    def close(self, ticks: int | None = None) -> None:
        """Send the last rows (and `ticks`, the run's base ticks, when it ended: an MCAP log keeps
        them, and a replay of it runs the run's own ticks), let the writer finish the file;
        OSError if it failed."""
        self._flush(self._at[1] + 1, wait=ticks is None)
        if ticks is not None:
            self._send((8).to_bytes(8, "little") + int(ticks).to_bytes(8, "little"), wait=True)
        self._at[:3] = -1, -1, None
        try:
            _, err = self._proc.communicate(timeout=CLOSE_TIMEOUT_S)  # closes its stdin: the writer's end of input
        except BrokenPipeError:  # the writer is gone already
            _, err = self._proc.communicate()
        except subprocess.TimeoutExpired:
            self._proc.kill()
            _, err = self._proc.communicate()
            err = f"did not finish within {CLOSE_TIMEOUT_S:g} s".encode()
        if self._proc.returncode != 0 or self.error:
            lines = [x for x in err.decode(errors="replace").splitlines() if x.strip()]
            raise OSError(f"{self.path}: {lines[-1] if lines else self.error or 'the log writer failed'}")
