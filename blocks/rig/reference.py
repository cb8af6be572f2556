"""Reference generator: hold, step, circle, figure-eight, square; velocity consistent with position."""

import math

import numpy as np

from ..core import Block, Param, Port, State, register


@register("reference")
class Reference(Block):
    """r(t) = (x_r, y_r, xdot_r, ydot_r) in {P}, t = this block's tick count times dt.

    hold: centre. step: centre until t_start, then centre + (amplitude, 0). circle: radius
    amplitude, period T, counter-clockwise. figure8: x = A sin(wt), y = (A/2) sin(2wt).
    square: corners at +-A, traversed at constant speed 8A/T. Paths start at t_start.
    """

    outputs = (Port("r", (4,), ("m", "m", "m/s", "m/s"), "reference in {P}"),)
    params = (
        Param("kind", "str", "step", "path", choices=("hold", "step", "circle", "figure8", "square")),
        Param("amplitude", "float", 0.10, "step size, radius or half-width (m)", lo=0.0),
        Param("period", "float", 10.0, "period of the periodic paths (s)", lo=0.0, open_lo=True),
        Param("t_start", "float", 0.0, "start time (s)", lo=0.0),
        Param("centre", "vector", [0.0, 0.0], "centre in {P} (m)", size=2),
    )
    state = (State("t", (), "s", abstract=True),)

    def reset(self):
        self.t = 0.0

    def output(self):
        t = self.t - self.t_start
        self.t += self.dt
        cx, cy = self.centre
        A, w = self.amplitude, 2 * math.pi / self.period
        if self.kind == "hold" or t < 0:
            return np.array([cx, cy, 0.0, 0.0])
        if self.kind == "step":
            return np.array([cx + A, cy, 0.0, 0.0])
        if self.kind == "circle":
            return np.array([cx + A * math.cos(w * t), cy + A * math.sin(w * t),
                             -A * w * math.sin(w * t), A * w * math.cos(w * t)])
        if self.kind == "figure8":
            return np.array([cx + A * math.sin(w * t), cy + 0.5 * A * math.sin(2 * w * t),
                             A * w * math.cos(w * t), A * w * math.cos(2 * w * t)])
        # square: 4 sides of length 2A, from (A, -A) counter-clockwise
        speed = 8 * A / self.period
        s = (t % self.period) * speed
        side, u = int(s // (2 * A)), s % (2 * A)
        corners = ((A, -A), (A, A), (-A, A), (-A, -A))
        dirs = ((0, 1), (-1, 0), (0, -1), (1, 0))
        (x0, y0), (dx, dy) = corners[side % 4], dirs[side % 4]
        return np.array([cx + x0 + dx * u, cy + y0 + dy * u, dx * speed, dy * speed])
