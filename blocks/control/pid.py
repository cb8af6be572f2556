"""docs/pipeline.md stage 2: scalar PID for one plate axis, anti-windup clamp, output clip."""

from plateflow.blocks.core import Block, Param, Port, State, register


@register("pid")
class PID(Block):
    """One plate axis; the derivative uses the measured velocity error, not a difference.

        I <- clamp(I + e_p dt, -i_max, +i_max)
        u  = clip(kp e_p + ki I + kd e_v, -u_max, +u_max)

    The state is updated first and u uses this tick's I (direct feedthrough, no delay).
    Units: e_p m, e_v m/s, I m*s, u rad (a plate tilt; u > 0 drives the ball toward -axis).

    `derivative: difference` is for a loop that measures position only: the block has no e_v
    input and uses the backward difference e_v = (e_p[n] - e_p[n-1]) / dt (0 on the first tick).
    """

    inputs = (Port("e_p", (), "m", "position error"), Port("e_v", (), "m/s", "velocity error"))
    outputs = (Port("u", (), "rad", "tilt command"),)
    params = (
        Param("kp", "float", 0.5, "proportional gain (rad/m)", lo=0.0),
        Param("ki", "float", 0.0, "integral gain (rad/(m s))", lo=0.0),
        Param("kd", "float", 0.3, "derivative gain on the velocity error (rad s/m)", lo=0.0),
        Param("i_max", "float", 0.05, "anti-windup clamp on the integral (m s)", lo=0.0),
        Param("u_max", "float", 0.15, "output clip (rad)", lo=0.0),
        Param("derivative", "str", "velocity", "derivative term from the e_v input, or by backward difference of e_p",
              choices=("velocity", "difference")),
    )
    state = (State("I", (), "m*s"),)

    def setup(self):
        if self.derivative == "difference":
            self.inputs = self.inputs[:1]
            self.state = (State("I", (), "m*s"), State("e_prev", (), "m"), State("started", (), "1", abstract=True))
            self.output = self._output_difference
            self.saturation = self._saturation_difference

    def reset(self):
        self.I = 0.0
        self.e_prev = 0.0
        self.started = 0.0

    def output(self, e_p, e_v):
        i_max, u_max = self.i_max, self.u_max
        I = min(max(self.I + e_p * self.dt, -i_max), i_max)
        self.I = I
        return min(max(self.kp * e_p + self.ki * I + self.kd * e_v, -u_max), u_max)

    def _output_difference(self, e_p):
        e_v = (e_p - self.e_prev) / self.dt if self.started else 0.0
        self.e_prev, self.started = e_p, 1.0
        self._e_v = e_v  # for saturation() only, which reports on the tick just run
        return PID.output(self, e_p, e_v)

    def _saturation_difference(self, e_p):
        return PID.saturation(self, e_p, getattr(self, "_e_v", 0.0))

    def saturation(self, e_p, e_v):
        active = []
        u = self.kp * e_p + self.ki * self.I + self.kd * e_v
        if abs(u) >= self.u_max:
            active.append(f"output clipped at {'+' if u > 0 else '-'}u_max = {self.u_max:g} rad (unclipped {u:.4g})")
        if self.ki > 0 and abs(self.I) >= self.i_max:
            active.append(f"integral clamped at {'+' if self.I > 0 else '-'}i_max = {self.i_max:g} m s")
        return "; ".join(active) or None
