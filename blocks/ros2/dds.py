"""ROS 2 over DDS without a ROS install: one Cyclone DDS participant, ROS topic names and QoS.

The domain id is ROS_DOMAIN_ID (default 0); Cyclone reads its configuration from CYCLONEDDS_URI
(tests point it at a loopback-only file). A ROS topic /a/b is the DDS topic rt/a/b. Every
reader and writer asks for classic CDR (XCDR1), as rmw_cyclonedds does.

QoS: commands are reliable, volatile, keep-last 1 (what the UR controllers' subscribers
accept; a newer target replaces an older one); sensor readers are best effort, keep-last 1
(they match reliable and best-effort publishers alike, and only the newest sample matters); the
UR driver's status topics are latched (reliable, transient local: published on change, so a
late reader gets the current value).
"""

from __future__ import annotations

import logging
import os
import time
from functools import cache

from cyclonedds._clayer import ddspy_take, ddspy_write  # the binding's own take and write, on serialised samples
from cyclonedds.core import DDSException, Entity, InstanceState, SampleState, ViewState
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from .messages import message

XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
RELIABLE = Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
COMMAND_QOS = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1), XCDR1)
SENSOR_QOS = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1), XCDR1)
STATE_QOS = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1), XCDR1)
LATCHED_QOS = Qos(RELIABLE, Policy.Durability.TransientLocal, Policy.History.KeepLast(1), XCDR1)  # published on change
ANY_STATE = SampleState.Any | ViewState.Any | InstanceState.Any
_open: set[int] = set()  # the readers and writers made here and not yet closed


def domain_id() -> int:
    return int(os.environ.get("ROS_DOMAIN_ID", "0"))


@cache
def participant() -> DomainParticipant:
    return DomainParticipant(domain_id())


class Arrivals:
    """The earliest time (monotonic, s) at which the samples a take returns can have arrived:
    the start of the take before it, or the reader's creation before the first. A sensor
    reader keeps the last sample only, so a take empties it, and whatever the next one returns
    came after this one began. Call taken() just before each take: an age counted from what it
    returns is never understated, and overstated by at most the time between two takes (one
    tick). No Python runs on Cyclone's receive thread for it: a listener stamping each arrival
    there took the GIL from the loop mid-tick, wherever numpy or the binding released it
    (docs/guides/benchmarks.md gives what that cost)."""

    def __init__(self):
        self.last = time.monotonic()

    def taken(self) -> float:
        now = time.monotonic()
        earliest, self.last = self.last, now
        return earliest


def dds_topic_name(ros_topic: str) -> str:
    """/joint_states -> rt/joint_states (ROS 2's prefix for topics)."""
    return "rt/" + ros_topic.lstrip("/")


@cache
def topic(ros_topic: str, msg: str) -> Topic:
    return Topic(participant(), dds_topic_name(ros_topic), message(msg))


def reader(ros_topic: str, msg: str, qos: Qos = SENSOR_QOS) -> DataReader:
    r = DataReader(participant(), topic(ros_topic, msg), qos=qos)
    _open.add(id(r))
    return r


def publishers(reader: DataReader) -> int:
    """How many writers the reader is matched with now (0: nobody publishes on its topic here)."""
    return int(reader.get_subscription_matched_status().current_count)


def subscribers(writer: DataWriter) -> int:
    """How many readers the writer is matched with now."""
    return int(writer.get_publication_matched_status().current_count)


def stamp_s(header) -> float:
    """A std_msgs/Header's stamp in seconds (0.0 for an unstamped message)."""
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def writer(ros_topic: str, msg: str, qos: Qos = COMMAND_QOS) -> DataWriter:
    w = DataWriter(participant(), topic(ros_topic, msg), qos=qos)
    _open.add(id(w))
    return w


def close(entity) -> None:
    """Delete a reader or writer now, not whenever the collector or the interpreter's exit gets
    to it (Cyclone's threads still running while the interpreter shuts down crashed the process
    once). When the last one is gone, so is the participant."""
    if entity is None:
        return
    _open.discard(id(entity))
    Entity.__del__(entity)
    if not _open and participant.cache_info().currsize:
        Entity.__del__(participant())
        topic.cache_clear()
        participant.cache_clear()


def take_raw(block, reader: DataReader | None, n: int = 16) -> list:
    """The samples waiting on a source block's reader (none before activate()), as CDR bytes
    (what DataReader.take deserialises, taken without its per-call condition and state-mask
    work: 1.3 -> 0.5 us a take that finds nothing). A writer that goes away leaves an invalid
    sample (its instance's state, no data): skipped. A take that fails is counted in
    block.rejected and logged, not raised."""
    if reader is None:
        return []
    try:
        got = ddspy_take(reader._ref, ANY_STATE, n)
        if isinstance(got, int):
            raise DDSException(got, f"taking from {reader.topic.name}")
        return [data for data, info in got if info.valid_data]
    except Exception as e:
        _unreadable(block, reader, e)
        return []


def take(block, reader: DataReader | None, n: int = 16, decode=None) -> list:
    """take_raw's samples, decoded (decoded())."""
    return decoded(block, reader, take_raw(block, reader, n), decode)


def decoded(block, reader: DataReader, raws: list, decode=None) -> list:
    """Raw samples decoded by `decode` (a fastmsg.Decoder), else by the binding's deserialiser.
    Samples that do not deserialise are garbage on the topic: counted in block.rejected and
    logged (all of `raws` dropped), not raised."""
    if not raws:
        return raws
    if decode is None:
        decode = reader.topic.data_type.deserialize
    try:
        return [decode(data) for data in raws]
    except Exception as e:
        _unreadable(block, reader, e)
        return []


def _unreadable(block, reader: DataReader, e: Exception) -> None:
    block.rejected += 1
    logging.getLogger("plateflow.ros2").warning("%s: unreadable sample on %s (%s)", block.name, reader.topic.name,
                                                type(e).__name__)


def write_raw(writer: DataWriter, data: bytes) -> None:
    """Publish one sample already serialised (CDR with its encapsulation header), as
    DataWriter.write does after its own serialisation."""
    ret = ddspy_write(writer._ref, data.ljust((len(data) + 3) & ~3, b"\0"))
    if ret < 0:
        raise DDSException(ret, f"writing to {writer.topic.name}")
