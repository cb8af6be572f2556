"""Fixed-layout CDR: a ROS 2 message whose serialised bytes keep one layout, with only numbers changing.

A JointState with the six UR names and six positions, a PointStamped in frame `plate`, a
TFMessage of two transforms: once the strings and the sequence lengths are fixed, every field
sits at a fixed byte offset. `Layout` finds those offsets from rosbags' own serialisation of a
template filled with sentinel values (so the bytes are rosbags' bytes by construction), then
encodes a value as a copy of the template with the numbers written in (numpy, no per-field
Python), and decodes by the same offsets after checking that every other byte is the
template's. A message of another layout (other names, other lengths) is not this layout's:
`decode` returns None and the caller uses the generic path.

Numbers are little-endian (CDR_LE, the encapsulation ROS 2 writes): float64 `f0 f1 ...` in the
order the template's builder takes them, and stamps (int32 sec, uint32 nanosec) `s0 s1 ...`.
"""

from __future__ import annotations

import struct
from typing import Callable

import numpy as np

# sentinels: float64 and stamp patterns that a template's constant bytes never contain
_FLOAT = [struct.unpack("<d", bytes([0x5A, 0xC3, i & 0xFF, i >> 8, 0x9E, 0x71, 0x3B, 0x4D]))[0] for i in range(512)]
_SEC = [0x3C5A0000 + i for i in range(64)]
_NSEC = [0x0C5B0000 + i for i in range(64)]  # < 1e9: a valid nanosec


class Layout:
    """The fixed layout of `msgtype` as `build(floats, stamps)` makes it (a rosbags message
    from n_floats floats and n_stamps (sec, nanosec) pairs)."""

    def __init__(self, store, msgtype: str, build: Callable[[list, list], object], n_floats: int, n_stamps: int = 0):
        self.msgtype = msgtype
        self.template = bytes(store.serialize_cdr(build(_FLOAT[:n_floats], list(zip(_SEC, _NSEC))[:n_stamps]), msgtype))
        names, offsets, formats = [], [], []
        for kind, patterns in (("f", [struct.pack("<d", v) for v in _FLOAT[:n_floats]]),
                               ("s", [struct.pack("<iI", s, n) for s, n in zip(_SEC, _NSEC)][:n_stamps])):
            for i, p in enumerate(patterns):
                at = self.template.find(p)
                if at < 0 or self.template.find(p, at + 1) >= 0:
                    raise ValueError(f"{msgtype}: field {kind}{i} is not at one fixed place in the template")
                names.append(f"{kind}{i}")
                offsets.append(at)
                formats.append("<f8" if kind == "f" else np.dtype([("sec", "<i4"), ("nanosec", "<u4")]))
        self.size = len(self.template)
        self.dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size})
        self.n_floats, self.n_stamps = n_floats, n_stamps
        # the constant bytes, as the spans between the numbers: a message is of this layout when they match
        spans, start = [], 0
        for at in sorted(offsets):
            if at > start:
                spans.append((start, at, self.template[start:at]))
            start = at + 8
        if start < self.size:
            spans.append((start, self.size, self.template[start:]))
        self._floats = names[:n_floats]
        self._stamps = names[n_floats:]
        # one message by struct: runs of consecutive floats packed at once
        runs, i = [], 0
        while i < n_floats:
            j = i
            while j + 1 < n_floats and offsets[j + 1] == offsets[j] + 8:
                j += 1
            runs.append((offsets[i], struct.Struct(f"<{j - i + 1}d"), i, j + 1))
            i = j + 1
        self._runs = runs
        self._stamp_at = offsets[n_floats:]
        self._stamp = struct.Struct("<iI")
        # reading one message: a struct of the constant spans and one of the numbers, in byte order
        self._constants = struct.Struct("<" + "".join(f"{a - b}x{c - a}s" for (a, c, _), b in
                                                      zip(spans, [0] + [c for _, c, _ in spans])))
        self._constant_bytes = tuple(constant for _, _, constant in spans)
        fmt, end, order = "<", 0, sorted(range(len(offsets)), key=offsets.__getitem__)
        for k in order:
            fmt += f"{offsets[k] - end}x" + ("d" if k < n_floats else "iI")
            end = offsets[k] + 8
        self._numbers = struct.Struct(fmt)
        place, at = {}, 0  # field k's index in the numbers (a stamp's sec; its nanosec the next one)
        for k in order:
            place[k] = at
            at += 1 if k < n_floats else 2
        self.float_at = [place[k] for k in range(n_floats)]
        self.stamp_at = [place[k] for k in range(n_floats, len(offsets))]

    def encode(self, floats: np.ndarray, stamps_ns: np.ndarray | None = None) -> np.ndarray:
        """(m, size) uint8: m messages from floats (m, n_floats) and stamps_ns (m, n_stamps) or (m,) in ns."""
        floats = np.asarray(floats, float).reshape(-1, self.n_floats)
        m = floats.shape[0]
        out = np.empty(m, self.dtype)
        out.view(np.uint8).reshape(m, self.size)[:] = np.frombuffer(self.template, np.uint8)
        for i, name in enumerate(self._floats):
            out[name] = floats[:, i]
        if self.n_stamps:
            ns = np.asarray(stamps_ns, np.int64).reshape(m, -1)
            ns = np.broadcast_to(ns, (m, self.n_stamps))
            for j, name in enumerate(self._stamps):
                out[name]["sec"] = ns[:, j] // 1_000_000_000
                out[name]["nanosec"] = ns[:, j] % 1_000_000_000
        return out.view(np.uint8).reshape(m, self.size)

    def encode_one(self, floats, stamp_ns: int = 0) -> bytes:
        """One message's bytes (struct, for a message at a time: a few microseconds)."""
        buf = bytearray(self.template)
        f = [float(v) for v in floats]
        for at, packer, i, j in self._runs:
            packer.pack_into(buf, at, *f[i:j])
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        for at in self._stamp_at:
            self._stamp.pack_into(buf, at, sec, nsec)
        return bytes(buf)

    def values(self, raw) -> tuple | None:
        """The numbers of one message of this layout in the order of their bytes (float i at
        float_at[i]; stamp j's sec at stamp_at[j], its nanosec after it), or None when the message
        has another layout (its size or a constant byte differs). Two struct calls."""
        if len(raw) != self.size or self._constants.unpack_from(raw) != self._constant_bytes:
            return None
        return self._numbers.unpack_from(raw)

    def decode(self, raw) -> tuple[list, list] | None:
        """(floats [n_floats], stamps in ns [n_stamps]) of one message of this layout, or None when
        the message has another layout."""
        v = self.values(raw)
        if v is None:
            return None
        return [v[k] for k in self.float_at], [v[k] * 1_000_000_000 + v[k + 1] for k in self.stamp_at]
