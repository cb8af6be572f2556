"""Reference generator: hold, step, circle, figure-eight, square; velocity consistent with position."""

import math

import numpy as np

from plateflow.blocks.core import Block, Param, Port, State, register


@register("reference")
class Reference(Block):
    """r(t) = (x_r, y_r, xdot_r, ydot_r) and a(t) = (xddot_r, yddot_r) in {P}, analytic, with
    t = this block's tick count times dt.

    hold: centre. step: centre until t_start, then centre + (amplitude, 0); with `transition:
    smooth` the step is a minimum-jerk (quintic) path x = A s(t/T), s = 10 s^3 - 15 s^4 + 6 s^5,
    whose peak acceleration 10 A / (sqrt(3) T^2) is `accel_max`: T = sqrt(10 A / (sqrt(3) accel_max)).
    circle: radius amplitude, period T, counter-clockwise. figure8: x = A sin(wt), y = (A/2) sin(2wt).
    chirp (for identification): x = A sin p(t), y = A cos p(t), the frequency rising linearly from
1/period to `chirp_hz` over `chirp_s` seconds, then held: the plate's tilts sweep the band the
loop works in. square: corners at +-A, each side in T/4, at constant speed 8A/T (raw: no acceleration along
    the sides, the corners are instantaneous turns) or, with `transition: smooth`, as a
    minimum-jerk move from corner to corner (stopping at each). Paths start at t_start. With `a_lead` the acceleration is
    the path's at t + a_lead (a preview), the position and velocity stay at t.
    """

    outputs = (Port("r", (4,), ("m", "m", "m/s", "m/s"), "reference in {P}"),
               Port("a", (2,), "m/s^2", "reference acceleration in {P}"))
    params = (
        Param("kind", "str", "step", "path", choices=("hold", "step", "circle", "figure8", "square", "chirp")),
        Param("amplitude", "float", 0.10, "step size, radius or half-width (m)", lo=0.0),
        Param("period", "float", 10.0, "period of the periodic paths (s)", lo=0.0, open_lo=True),
        Param("t_start", "float", 0.0, "start time (s)", lo=0.0),
        Param("centre", "vector", [0.0, 0.0], "centre in {P} (m)", size=2),
        Param("transition", "str", "raw", "a step and a square's sides: at once / at constant speed (raw), or "
              "minimum-jerk moves (smooth)",
              choices=("raw", "smooth")),
        Param("accel_max", "float", 0.8, "a smooth step's peak acceleration (m/s^2)", lo=0.0, open_lo=True),
        Param("chirp_hz", "float", 0.8, "a chirp's final frequency (Hz); it starts at 1/period", lo=0.0, open_lo=True),
        Param("chirp_s", "float", 20.0, "a chirp's sweep time (s)", lo=0.0, open_lo=True),
        Param("a_lead", "float", 0.0, "the acceleration output is the path's this long ahead (s): a preview for a "
              "feed-forward through a lagging plant", lo=0.0, hi=1.0),
    )
    state = (State("t", (), "s", abstract=True),)

    def setup(self):
        if self.kind == "chirp" and not self.chirp_hz > 1.0 / self.period:
            raise ValueError(f"chirp_hz {self.chirp_hz:g} Hz: must be above the start frequency 1/period "
                             f"= {1.0 / self.period:g} Hz")
        self.T_step = math.sqrt(10.0 * self.amplitude / (math.sqrt(3.0) * self.accel_max))
        self._centre = [float(c) for c in self.centre]  # floats: numpy scalars cost more each tick
        if self.kind == "hold":  # constant: the same two arrays every tick (an output is never mutated)
            cx, cy = self._centre
            self._held = (np.array([cx + 0.0, cy + 0.0, 0.0, 0.0]), np.zeros(2))  # + 0.0 as output() adds the path's 0
            self.output = self._output_hold

    def reset(self):
        self.t = 0.0

    def output(self):
        t = self.t - self.t_start
        self.t += self.dt
        cx, cy = self._centre
        x, y, vx, vy, ax, ay = self.path(t)
        if self.a_lead:
            ax, ay = self.path(t + self.a_lead)[4:]
        return np.array([cx + x, cy + y, vx, vy]), np.array([ax, ay])

    def _output_hold(self):
        self.t += self.dt
        return self._held

    def path(self, t: float) -> tuple[float, ...]:
        """(x, y, xdot, ydot, xddot, yddot) at time t after the start, about the centre."""
        A, w = self.amplitude, 2 * math.pi / self.period
        if self.kind == "hold" or t < 0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        if self.kind == "step":
            T = self.T_step
            if self.transition == "raw" or t >= T:
                return A, 0.0, 0.0, 0.0, 0.0, 0.0
            s = t / T
            return (A * s ** 3 * (10 - 15 * s + 6 * s * s), 0.0, A / T * 30 * s * s * (1 - s) ** 2, 0.0,
                    A / (T * T) * 60 * s * (1 - s) * (1 - 2 * s), 0.0)
        if self.kind == "circle":
            c, sn = math.cos(w * t), math.sin(w * t)
            return A * c, A * sn, -A * w * sn, A * w * c, -A * w * w * c, -A * w * w * sn
        if self.kind == "chirp":  # phase p(t) = 2 pi (f0 t + (f1 - f0) t^2 / 2T) up to T, then at f1
            f0, f1, T = 1.0 / self.period, self.chirp_hz, self.chirp_s
            k = (f1 - f0) / T
            tc = min(t, T)
            p = 2 * math.pi * (f0 * tc + k * tc * tc / 2 + f1 * (t - tc))
            w = 2 * math.pi * (f0 + k * tc)  # p'
            dw = 2 * math.pi * k if t < T else 0.0  # p''
            c, sn = math.cos(p), math.sin(p)
            return (A * sn, A * c, A * c * w, -A * sn * w, -A * sn * w * w + A * c * dw, -A * c * w * w - A * sn * dw)
        if self.kind == "figure8":
            s1, s2 = math.sin(w * t), math.sin(2 * w * t)
            return (A * s1, 0.5 * A * s2, A * w * math.cos(w * t), A * w * math.cos(2 * w * t),
                    -A * w * w * s1, -2 * A * w * w * s2)
        # square: 4 sides of length 2A, from (A, -A) counter-clockwise, each in a quarter period:
        # at constant speed 8A/T (raw), or as a minimum-jerk move that stops at each corner (smooth)
        corners = ((A, -A), (A, A), (-A, A), (-A, -A))
        dirs = ((0, 1), (-1, 0), (0, -1), (1, 0))
        quarter = self.period / 4
        side = int((t % self.period) // quarter)
        (x0, y0), (dx, dy) = corners[side % 4], dirs[side % 4]
        tau = (t % self.period) / quarter - side
        if self.transition == "raw":
            d, v, a = 2 * A * tau, 2 * A / quarter, 0.0
        else:
            d = 2 * A * tau ** 3 * (10 - 15 * tau + 6 * tau * tau)
            v = 2 * A / quarter * 30 * tau * tau * (1 - tau) ** 2
            a = 2 * A / (quarter * quarter) * 60 * tau * (1 - tau) * (1 - 2 * tau)
        return x0 + dx * d, y0 + dy * d, dx * v, dy * v, dx * a, dy * a
