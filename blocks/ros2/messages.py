"""ROS 2 message types for Cyclone DDS, generated from the ROS 2 definitions rosbags ships.

A ROS 2 message pkg/msg/Type travels over DDS as the struct `pkg::msg::dds_::Type_` in classic
CDR (XCDR1, @final: no appendable or optional members). `message(name)` builds that struct as a
cyclonedds IdlStruct from rosbags' field definitions (ROS 2 Humble; the types used here are the
same in Jazzy), nested types first, once per process; `rosbags_typestore()` serialises the same
message with rosbags, the reference the wire tests compare against.
"""

from __future__ import annotations

from functools import cache

from cyclonedds.idl import IdlStruct, make_idl_struct
from cyclonedds.idl import types as t
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Nodetype

BASE = {"bool": bool, "byte": t.uint8, "char": t.uint8, "int8": t.int8, "uint8": t.uint8, "int16": t.int16,
        "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32, "int64": t.int64, "uint64": t.uint64,
        "float32": t.float32, "float64": t.float64, "string": str}


# The UR driver's status messages (ur_dashboard_msgs), which rosbags does not ship: their .msg text
UR_MSGS = {
    "ur_dashboard_msgs/msg/RobotMode": "int8 NO_CONTROLLER=-1\nint8 DISCONNECTED=0\nint8 CONFIRM_SAFETY=1\n"
    "int8 BOOTING=2\nint8 POWER_OFF=3\nint8 POWER_ON=4\nint8 IDLE=5\nint8 BACKDRIVE=6\nint8 RUNNING=7\n"
    "int8 UPDATING_FIRMWARE=8\nint8 mode\n",
    "ur_dashboard_msgs/msg/SafetyMode": "uint8 NORMAL=1\nuint8 REDUCED=2\nuint8 PROTECTIVE_STOP=3\nuint8 RECOVERY=4\n"
    "uint8 SAFEGUARD_STOP=5\nuint8 SYSTEM_EMERGENCY_STOP=6\nuint8 ROBOT_EMERGENCY_STOP=7\nuint8 VIOLATION=8\n"
    "uint8 FAULT=9\nuint8 VALIDATE_JOINT_ID=10\nuint8 UNDEFINED_SAFETY_MODE=11\n"
    "uint8 AUTOMATIC_MODE_SAFEGUARD_STOP=12\nuint8 SYSTEM_THREE_POSITION_ENABLING_STOP=13\nuint8 mode\n",
}


@cache
def rosbags_typestore():
    """ROS 2 Humble's message types, and the UR driver's status messages."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in UR_MSGS.items():
        store.register(get_types_from_msg(text, name))
    return store


def dds_typename(name: str) -> str:
    """pkg/msg/Type -> pkg::msg::dds_::Type_ (the DDS type name ROS 2 uses)."""
    pkg, kind, typ = name.split("/")
    return f"{pkg}::{kind}::dds_::{typ}_"


def _field_type(desc):
    node, arg = desc
    if node == Nodetype.BASE:
        base, bound = arg
        if base == "string" and bound:
            return t.bounded_str[bound]
        return BASE[base]
    if node == Nodetype.NAME:
        return message(arg)
    if node == Nodetype.SEQUENCE:
        sub, bound = arg
        return t.sequence[_field_type(sub), bound] if bound else t.sequence[_field_type(sub)]
    if node == Nodetype.ARRAY:
        sub, n = arg
        return t.array[_field_type(sub), n]
    raise ValueError(f"unsupported field {desc}")


@cache
def message(name: str) -> type[IdlStruct]:
    """The Cyclone DDS struct of ROS 2 message `name` (e.g. "sensor_msgs/msg/JointState")."""
    _, fields = rosbags_typestore().fielddefs[name]
    if not fields:  # an empty ROS message carries one uint8 on the wire
        fields = [("structure_needs_at_least_one_member", (Nodetype.BASE, ("uint8", 0)))]
    return make_idl_struct(name.rsplit("/", 1)[1], dds_typename(name), {f: _field_type(d) for f, d in fields})
