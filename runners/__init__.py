"""plateflow runners: load, check and compile YAML graphs; run them on a clock; linearise them.

    graph = runners.load_graph("graphs/ball_on_plate_pid.yaml", {"kp": 0.6})
    out = graph.step({"X": X, "r": r, "q": q})["q_target"]

    from runners.linearize import operating_point      # the analysis side loads python-control
    from runners import analysis
    loop = analysis.loop_at(operating_point("graphs/sim_closed_loop.yaml", "home"), "ctl.pid_x.u")
"""

from .graph import Graph, load_graph
from .problems import GraphError

__all__ = ["Graph", "GraphError", "load_graph"]
