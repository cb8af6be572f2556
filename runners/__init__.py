"""plateflow runners: load, check and compile YAML graphs; run them on a clock.

    graph = runners.load_graph("graphs/ball_on_plate_pid.yaml", {"kp": 0.6})
    out = graph.step({"X": X, "r": r, "q": q})["q_target"]
"""

from .graph import Graph, load_graph
from .problems import GraphError

__all__ = ["Graph", "GraphError", "load_graph"]
