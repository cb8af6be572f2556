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
import os
from functools import cache

from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from .messages import message

XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
COMMAND_QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.Durability.Volatile, Policy.History.KeepLast(1), XCDR1)
SENSOR_QOS = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1), XCDR1)
STATE_QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.Durability.Volatile, Policy.History.KeepLast(1), XCDR1)


@cache
def participant() -> DomainParticipant:
    return DomainParticipant(int(os.environ.get("ROS_DOMAIN_ID", "0")))


def dds_topic_name(ros_topic: str) -> str:
    """/joint_states -> rt/joint_states (ROS 2's prefix for topics)."""
    return "rt/" + ros_topic.lstrip("/")


@cache
def topic(ros_topic: str, msg: str) -> Topic:
    return Topic(participant(), dds_topic_name(ros_topic), message(msg))


def reader(ros_topic: str, msg: str, qos: Qos = SENSOR_QOS) -> DataReader:
    return DataReader(participant(), topic(ros_topic, msg), qos=qos)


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
