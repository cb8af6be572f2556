"""A JSON Schema (draft 2020-12) of graph files, generated from the block registry.

An editor with a YAML language server completes and checks graph files against it: every block
type with its parameters (kind, range, choices, default, doc), includes, graph ports, and
connections as `source -> destination` strings. The loader's own checks stay the authority
(units, shapes, wiring, loops need the whole graph); the schema catches what one line shows.
"""

from __future__ import annotations

from typing import Any

from . import registry
from .blocks.core import Block, Param
from .loader import GRAPH_KEYS, IO_KEYS

IDENT = r"^[A-Za-z_][A-Za-z0-9_]*$"
ENDPOINT = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)?"
CONNECTION = rf"^\s*{ENDPOINT}(\[[0-9]+\])?\s*->\s*{ENDPOINT}\s*$"
SHARED_REF = {"type": "string", "pattern": r"^\$[A-Za-z_][A-Za-z0-9_]*$", "description": "a shared parameter, $name"}
NUMBER = {"type": "number"}
POSITIVE = {"type": "number", "exclusiveMinimum": 0}


def _value(p: Param) -> dict[str, Any]:
    """The schema of one parameter's literal value."""
    bounds: dict[str, Any] = {}
    if p.lo is not None:
        bounds["exclusiveMinimum" if p.open_lo else "minimum"] = p.lo
    if p.hi is not None:
        bounds["maximum"] = p.hi
    k = p.kind
    if k == "bool":
        return {"type": "boolean"}
    if k == "str":
        return {"type": "string", **({"enum": list(p.choices)} if p.choices else {})}
    if k == "unit":
        return {"anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}, "minItems": 1}]}
    if k == "int":
        return {"type": "integer", **bounds}
    if k == "float":
        return {"type": "number", **bounds}
    if k == "ints":
        return {"type": "array", "items": {"type": "integer", **bounds}}
    if k == "vector":
        arr: dict[str, Any] = {"type": "array", "items": {"type": "number", **bounds}}
        if isinstance(p.size, int):
            arr["minItems"] = arr["maxItems"] = p.size
        return {"anyOf": [arr, {"type": "number", **bounds}]} if p.scalar_ok else arr
    if k == "matrix":
        return {"type": "array", "items": {"type": "array", "items": {"type": "number", **bounds}}}
    raise AssertionError(f"unknown parameter kind {k}")


def _block(name: str, cls: type[Block]) -> dict[str, Any]:
    props: dict[str, Any] = {
        "type": {"const": name},
        "doc": {"type": "string"},
        "every": {"type": "integer", "minimum": 1, "description": "run every N base ticks"},
        "rate": {**POSITIVE, "description": "run at this rate (Hz), a divisor of the base rate"},
    }
    for p in cls.params:
        value = _value(p)
        props[p.name] = {"anyOf": [value, SHARED_REF], "description": p.doc}
        default = p.default.tolist() if hasattr(p.default, "tolist") else p.default
        if default is not None:
            props[p.name]["default"] = default
    doc = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
    return {"type": "object", "description": doc, "properties": props, "required": ["type"],
            "additionalProperties": False}


def graph_schema() -> dict[str, Any]:
    """The schema of a graph file for every block type the registry can resolve."""
    types, _ = registry.all_types()
    defs: dict[str, Any] = {f"block.{n}": _block(n, c) for n, c in types.items()}
    defs["include"] = {
        "type": "object", "required": ["include"], "additionalProperties": False,
        "description": "a subsystem: another graph file, its ports named <id>.<port>",
        "properties": {"include": {"type": "string", "description": "graph file, relative to this one"},
                       "set": {"type": "object", "description": "its parameters, by (dotted) name"},
                       "rate": {**POSITIVE, "description": "run it at this base rate (Hz)"},
                       "doc": {"type": "string"}},
    }
    defs["port"] = {
        "type": "object", "additionalProperties": False,
        "properties": {"shape": {"anyOf": [{"type": "integer", "minimum": 1},
                                           {"type": "array", "items": {"type": "integer", "minimum": 1}},
                                           {"const": "scalar"}]},
                       "unit": {"anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]},
                       "default": {"anyOf": [NUMBER, {"type": "array"}]},
                       "doc": {"type": "string"}},
    }
    assert set(defs["port"]["properties"]) == IO_KEYS
    dispatch = [{"if": {"properties": {"type": {"const": n}}, "required": ["type"]},
                 "then": {"$ref": f"#/$defs/block.{n}"}} for n in types]
    entry = {
        "type": "object",
        "if": {"required": ["include"]},
        "then": {"$ref": "#/$defs/include"},
        "else": {"required": ["type"],
                 "properties": {"type": {"anyOf": [{"enum": sorted(types)}, {"type": "string", "pattern": IDENT}],
                                         "description": "a block type (plateflow blocks lists them)"}},
                 "allOf": dispatch},
    }
    properties = {
        "name": {"type": "string"},
        "doc": {"type": "string"},
        "rate": {**POSITIVE, "description": "base rate (Hz)"},
        "imports": {"type": "array", "items": {"type": "string", "minLength": 1},
                    "description": "modules (my_lab.blocks) or .py files (relative to this file) with block types"},
        "params": {"type": "object", "propertyNames": {"pattern": IDENT},
                   "description": "shared parameters, used as $name"},
        "inputs": {"type": "object", "propertyNames": {"pattern": IDENT}, "additionalProperties": {"$ref": "#/$defs/port"}},
        "outputs": {"type": "object", "propertyNames": {"pattern": IDENT}, "additionalProperties": {"$ref": "#/$defs/port"}},
        "blocks": {"type": "object", "propertyNames": {"pattern": IDENT}, "additionalProperties": entry},
        "connections": {"type": "array", "items": {"type": "string", "pattern": CONNECTION},
                        "description": "block.port -> block.port; block.port[i] selects element i"},
    }
    assert set(properties) == GRAPH_KEYS
    # a type of the user's own needs its `imports:`; without them, a type is one of the known ones
    known_only = {"properties": {"blocks": {"additionalProperties": {
        "if": {"required": ["include"]}, "else": {"properties": {"type": {"enum": sorted(types)}}}}}}}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "plateflow graph file", "type": "object", "required": ["rate"],
            "additionalProperties": False, "properties": properties, "$defs": defs,
            "if": {"required": ["imports"]}, "else": known_only}
