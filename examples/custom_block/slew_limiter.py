"""A block the library lacks, in the user's own file: a slew-rate limiter.

A graph loads it with `imports: [./slew_limiter.py]` (the path is relative to the graph file)
and then uses `type: slew_limiter` like any built-in type.
"""

import numpy as np

import plateflow


@plateflow.register("slew_limiter")
class SlewLimiter(plateflow.Block):
    """y[n] = y[n-1] + clip(u[n] - y[n-1], -max_rate dt, +max_rate dt); y[0] = u[0].

    Bounds how fast a signal may move (rad/s for joint targets), element by element. The
    output reads this tick's input (direct feedthrough).
    """

    inputs = (plateflow.Port("u", ("n",), "*", "signal to limit"),)
    outputs = (plateflow.Port("y", ("n",), "*", "rate-limited signal"),)
    params = (
        plateflow.Param("n", "int", 6, "number of elements", lo=1, hi=1024),
        plateflow.Param("max_rate", "float", 1.0, "largest rate of change, units per second", lo=0.0, open_lo=True),
    )
    state = (plateflow.State("y", ("n",), "*"), plateflow.State("started", (), "1", abstract=True))

    def reset(self):
        self.y = np.zeros(self.n)
        self.started = 0.0

    def output(self, u):
        if self.started:
            step = self.max_rate * self.dt
            self.y = self.y + np.clip(u - self.y, -step, step)
        else:
            self.y = np.array(u, dtype=float)
            self.started = 1.0
        return self.y.copy()
