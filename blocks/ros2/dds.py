"""ROS 2 over DDS without a ROS install: one Cyclone DDS participant, ROS topic names and QoS.

The domain id is ROS_DOMAIN_ID (default 0); Cyclone reads its configuration from CYCLONEDDS_URI
(tests point it at a loopback-only file). A ROS topic /a/b is the DDS topic rt/a/b. Every
reader and writer asks for classic CDR (XCDR1), as rmw_cyclonedds does.

QoS: commands are reliable, volatile, keep-last 1 (what the UR controllers' subscribers
accept; a newer target replaces an older one); sensor readers are best effort, keep-last 1
(they match reliable and best-effort publishers alike, and only the newest sample matters).
"""

from __future__ import annotations

import logging
import math
import os
import time
from functools import cache

from cyclonedds.core import Listener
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


def domain_id() -> int:
    return int(os.environ.get("ROS_DOMAIN_ID", "0"))


@cache
def participant() -> DomainParticipant:
    return DomainParticipant(domain_id())


class Arrivals:
    """The monotonic time (s) at which the newest sample reached a reader: a listener on the
    DDS receive thread sets it, so a sample's age counts from its arrival, not from the tick
    that takes it. Read `last` before take(): every sample taken then arrived by that time or
    later, so the age is never understated."""

    def __init__(self):
        self.last = -math.inf

    def __call__(self, reader) -> None:
        self.last = time.monotonic()


def dds_topic_name(ros_topic: str) -> str:
    """/joint_states -> rt/joint_states (ROS 2's prefix for topics)."""
    return "rt/" + ros_topic.lstrip("/")


@cache
def topic(ros_topic: str, msg: str) -> Topic:
    return Topic(participant(), dds_topic_name(ros_topic), message(msg))


def reader(ros_topic: str, msg: str, qos: Qos = SENSOR_QOS, arrivals: Arrivals | None = None) -> DataReader:
    listener = Listener(on_data_available=arrivals) if arrivals is not None else None
    return DataReader(participant(), topic(ros_topic, msg), qos=qos, listener=listener)


def publishers(reader: DataReader) -> int:
    """How many writers the reader is matched with now (0: nobody publishes on its topic here)."""
    return int(reader.get_subscription_matched_status().current_count)


def stamp_s(header) -> float:
    """A std_msgs/Header's stamp in seconds (0.0 for an unstamped message)."""
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def writer(ros_topic: str, msg: str, qos: Qos = COMMAND_QOS) -> DataWriter:
    return DataWriter(participant(), topic(ros_topic, msg), qos=qos)


def take(block, reader: DataReader | None, n: int = 16) -> list:
    """The samples waiting on a source block's reader (none before activate()). A sample that
    does not deserialise is garbage on the topic: counted in block.rejected and logged, not raised."""
    if reader is None:
        return []
    try:
        return reader.take(n)
    except Exception as e:
        block.rejected += 1
        logging.getLogger("plateflow.ros2").warning("%s: unreadable sample on %s (%s)", block.name,
                                                    reader.topic.name, type(e).__name__)
        return []
