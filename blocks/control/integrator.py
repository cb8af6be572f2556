"""docs/pipeline.md stage 8: joint target from the measured joints and the filtered step."""

from plateflow.blocks.core import Block, Port, register


@register("integrator")
class JointTargetIntegrator(Block):
    """q_target = q + dq   (rad), with q the joints measured this tick."""

    pure = True

    inputs = (Port("q", (6,), "rad", "measured joints"), Port("dq", (6,), "rad", "filtered step"))
    outputs = (Port("q_target", (6,), "rad", "joint target"),)

    def output(self, q, dq):
        return q + dq
