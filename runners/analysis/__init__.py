"""Loop analysis: the graph linearised (linearize) and the loop it closes measured (loop)."""
