"""plateflow blocks: the block contract (core) and every registered block type.

Importing the package registers the blocks; `REGISTRY` maps YAML type names to classes.
A new block is one class in a module of its own, decorated with @register and imported here.
"""

from . import (  # noqa: F401
               arm_firmware,
               ball_estimator,
               ball_on_plate,
               camera,
               clip,
               delay,
               gain,
               integrator,
               kinematics,
               lowpass,
               lti,
               pid,
               plate_motion,
               reference,
               ros2_ball,
               ros2_command,
               ros2_joint_states,
               rotation_residual,
               safety_gate,
               stop,
               summing,
               tracking_error,
               wiring,
               wrist_ik,
)
from .core import REGISTRY, Block, Param, Port, State, register

__all__ = ["REGISTRY", "Block", "Param", "Port", "State", "register"]
