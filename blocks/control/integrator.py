"""docs/pipeline.md stage 8: joint target from the measured joints and the filtered step."""

import numpy as np

from plateflow.blocks.core import Block, Port, register


def _integrator_kernel(q, dq, q_target):
    """JointTargetIntegrator.output, compiled (numba): q_target = q + dq."""
    if q.shape[0] != 6 or dq.shape[0] != 6:
        raise ValueError("q and dq must have 6 elements")
    for j in range(6):
        q_target[j] = q[j] + dq[j]


@register("integrator")
class JointTargetIntegrator(Block):
    """q_target = q + dq   (rad), with q the joints measured this tick."""

    pure = True

    inputs = (Port("q", (6,), "rad", "measured joints"), Port("dq", (6,), "rad", "filtered step"))
    outputs = (Port("q_target", (6,), "rad", "joint target"),)

    def configure(self):
        if self.compiled:
            from plateflow.blocks import jit

            self._kernel, self._f64c = jit.entry(_integrator_kernel, jit.void(*[jit.F1] * 3)), jit.f64c
            self.output = self._output_compiled

    def output(self, q, dq):
        return q + dq

    def _output_compiled(self, q, dq):
        q_target = np.empty(6)
        self._kernel(self._f64c(q), self._f64c(dq), q_target)
        return q_target
