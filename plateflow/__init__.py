"""plateflow: block-diagram dataflow for real-time robot control.

    import plateflow

    graph = plateflow.load_graph("graphs/ball_on_plate_pid.yaml", {"kp": 0.6})
    q_target = graph.step({"X": [0.01, 0, 0, 0], "r": [0, 0, 0, 0], "q": q})["q_target"]

The framework's core is this package's own modules: `loader` (YAML to one flat graph),
`compile` (checks and schedule), `codegen` and `graph` (the compiled, per-tick code),
`registry` (where block types come from) and `schema` (a JSON Schema of graph files).
`plateflow.blocks` is the block library with its contract (`plateflow.blocks.core`);
`plateflow.runners` holds the tools: the command line, clocks and runners, the loop analysis
and the ball-on-plate application. Names are imported on first use, so `import plateflow`
costs nothing until one is used.
"""

from __future__ import annotations

import importlib

__version__ = "0.3.2"

_PUBLIC = {
    "load_graph": "graph", "Graph": "graph", "GraphError": "problems",
    "Block": "blocks.core", "Port": "blocks.core", "Param": "blocks.core", "State": "blocks.core",
    "register": "blocks.core", "RegistrationError": "blocks.core",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'plateflow' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
