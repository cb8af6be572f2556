"""`plateflow draw`, `plateflow blocks`, `plateflow schema`: the diagram, the block types and the
graph files' JSON Schema."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    pass

from .options import UsageError, _overrides


def cmd_draw(args) -> int:
    from plateflow.compile import load_scheduled
    from plateflow.runners.docs import diagram as draw

    sched = load_scheduled(args.graph, _overrides(args.set))
    print(draw.to_mermaid(sched) if args.mermaid else draw.to_dot(sched), end="")
    return 0

def _units_text(unit) -> str:
    if isinstance(unit, (list, tuple)):
        return "[" + ", ".join(unit) + "]" if len(set(unit)) > 1 else unit[0]
    return "generic (the unit of what feeds it)" if unit == "*" else unit

def _shape_text(cls, shape) -> str:
    if isinstance(shape, str):
        return f"shape from parameter {shape}" if cls.param(shape) else "shape set by the parameters"
    if shape == ():
        return "scalar"
    return "[" + ", ".join(str(n) for n in shape) + "]"

def _first_paragraph(doc: str | None) -> str:
    lines = []
    for line in (doc or "").strip().splitlines():
        if not line.strip():
            break
        lines.append(line.strip())
    return " ".join(lines)

def cmd_blocks(args) -> int:

    from plateflow import registry

    for item in args.imports or ():
        try:
            registry.import_module(item, Path.cwd())
        except registry.ImportFailed as e:
            raise UsageError(f"--import {item}: {e}") from None
    if args.type:
        try:
            cls = registry.block_class(args.type)
        except registry.ImportFailed as e:
            raise UsageError(f"blocks {args.type}: {e}") from None
        if cls is None:
            raise UsageError(f"blocks {args.type}: no such block type (known: {', '.join(registry.known_types())})")
        types, problems = {args.type: cls}, []
    else:
        types, problems = registry.all_types()
    for name in sorted(types):
        cls = types[name]
        print(f"{name}  [{registry.origin(name)}]")
        print(f"    {_first_paragraph(cls.__doc__)}")
        for kind, ports in (("in", cls.inputs), ("out", cls.outputs)):
            for p in ports:
                unit = p.unit
                if isinstance(unit, str) and unit.startswith("$"):
                    unit = f"unit from parameter {unit[1:]}"
                else:
                    unit = _units_text(unit)
                print(f"    {kind:3s} {p.name}: {_shape_text(cls, p.shape)}, {unit}" + (f". {p.doc}" if p.doc else ""))
        for p in cls.params:
            print(f"    par {p.describe()}")
    for line in problems:
        print(f"plateflow: {line}", file=sys.stderr)
    return 2 if problems else 0

def cmd_schema(args) -> int:
    import json

    from plateflow.schema import graph_schema

    text = json.dumps(graph_schema(), indent=1)
    if args.output:
        try:
            with open(args.output, "w") as f:
                f.write(text + "\n")
        except OSError as e:
            raise UsageError(f"--output {args.output}: {e.strerror}") from None
    else:
        print(text)
    return 0


def add(command, graph_cmd) -> None:
    """This module's subcommands and their options on the `plateflow` parser."""
    p = graph_cmd("draw", ["plateflow draw graphs/ball_on_plate_pid.yaml | dot -Tpng -o controller.png",
                           "plateflow draw graphs/sim_closed_loop.yaml --mermaid"])
    p.add_argument("--mermaid", action="store_true", help="print Mermaid (for Markdown) instead of DOT")
    p.set_defaults(fn=cmd_draw)

    p = command("blocks", ["plateflow blocks", "plateflow blocks pid",
                           "plateflow blocks --import examples/custom_block/slew_limiter.py slew_limiter"])
    p.add_argument("type", nargs="?", help="one block type (default: all)")
    p.add_argument("--import", dest="imports", action="append", metavar="MODULE|FILE.py",
                   help="also list the types a module of your own registers (as a graph's imports:); repeatable")
    p.set_defaults(fn=cmd_blocks)

    p = command("schema", ["plateflow schema > graph.schema.json",
                           "# first line of a graph file: # yaml-language-server: $schema=graph.schema.json"])
    p.add_argument("--output", "-o", metavar="FILE.json", help="write to a file instead of standard output")
    p.set_defaults(fn=cmd_schema)
