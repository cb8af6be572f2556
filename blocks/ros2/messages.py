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
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Nodetype

BASE = {"bool": bool, "byte": t.uint8, "char": t.uint8, "int8": t.int8, "uint8": t.uint8, "int16": t.int16,
        "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32, "int64": t.int64, "uint64": t.uint64,
        "float32": t.float32, "float64": t.float64, "string": str}


@cache
def rosbags_typestore():
    return get_typestore(Stores.ROS2_HUMBLE)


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
