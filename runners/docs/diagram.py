"""The diagram of a graph as Graphviz DOT or Mermaid: blocks, graph ports, subsystems as clusters."""

from __future__ import annotations

from plateflow.compile import Scheduled


def _node_id(name: str) -> str:
    return "n_" + name.replace(".", "__")


def _parts(sched: Scheduled):
    flat = sched.flat
    nodes = {name: f"{name}\\n{spec.type} @ {flat.rate / sched.every.get(name, spec.every):g} Hz"
             for name, spec in flat.blocks.items()}
    ports = {name: name for name in flat.io_nodes}
    edges = []
    for c in flat.connections:
        a = c.src.node
        b = c.dst.node
        label = f"{'' if c.src.port is None else c.src.port}{'' if c.src.index is None else f'[{c.src.index}]'}"
        label += f" -> {c.dst.port}" if c.dst.port else ""
        edges.append((a, b, label.strip(" ->")))
    return nodes, ports, edges


def _groups(names):
    """prefix -> member names, for subsystem clusters."""
    groups: dict[str, list[str]] = {}
    for n in names:
        prefix = n.rpartition(".")[0]
        groups.setdefault(prefix, []).append(n)
    return groups


def to_dot(sched: Scheduled) -> str:
    nodes, ports, edges = _parts(sched)
    out = [f'digraph "{sched.flat.name}" {{', "  rankdir=LR;", "  node [fontname=Helvetica];"]
    groups = _groups(list(nodes) + list(ports))
    for prefix in sorted(groups, key=len):
        indent = "  "
        if prefix:
            out.append(f'  subgraph "cluster_{prefix}" {{ label="{prefix}"; style=rounded;')
            indent = "    "
        for n in groups[prefix]:
            if n in nodes:
                out.append(f'{indent}{_node_id(n)} [shape=box, label="{nodes[n]}"];')
            else:
                out.append(f'{indent}{_node_id(n)} [shape=ellipse, label="{n.rpartition(".")[2]}"];')
        if prefix:
            out.append("  }")
    for a, b, label in edges:
        out.append(f'  {_node_id(a)} -> {_node_id(b)} [label="{label}"];')
    out.append("}")
    return "\n".join(out) + "\n"


def to_mermaid(sched: Scheduled) -> str:
    nodes, ports, edges = _parts(sched)
    out = ["flowchart LR"]
    groups = _groups(list(nodes) + list(ports))
    for prefix in sorted(groups, key=len):
        if prefix:
            out.append(f'  subgraph {_node_id(prefix)}["{prefix}"]')
        for n in groups[prefix]:
            if n in nodes:
                out.append(f'    {_node_id(n)}["{nodes[n].replace(chr(92) + "n", "<br>")}"]')
            else:
                out.append(f'    {_node_id(n)}(["{n.rpartition(".")[2]}"])')
        if prefix:
            out.append("  end")
    for a, b, label in edges:
        out.append(f'  {_node_id(a)} -->|"{label}"| {_node_id(b)}' if label else f"  {_node_id(a)} --> {_node_id(b)}")
    return "\n".join(out) + "\n"
