"""An MCAP file read record by record, as far as it goes: the way back into a log whose writer
died (SIGKILL, a power cut) before it wrote the summary and the footer.

The mcap package's StreamReader reads the data section in order and unpacks each chunk; at the
first record that is cut off (a chunk half written) it stops, and everything before stays:
every message of every complete chunk. `read(path)` gives the schemas, channels, metadata and
messages, and a Recovery saying how far it got. Indexed readers (rosbags', mcap's seeking
reader) need the summary; this one does not.
"""

from __future__ import annotations

from dataclasses import dataclass, field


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


def read(path) -> StreamedMcap:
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
