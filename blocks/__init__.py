"""plateflow blocks: the block contract (core) and every registered block type.

Importing the package registers the blocks; `REGISTRY` maps YAML type names to classes.
"""

from . import clip, integrator, kinematics, lowpass, pid, rotation_residual, tracking_error, wiring, wrist_ik
from .core import REGISTRY, Block, Param, Port, State, register

__all__ = ["REGISTRY", "Block", "Param", "Port", "State", "register",
           "clip", "integrator", "kinematics", "lowpass", "pid", "rotation_residual", "tracking_error",
           "wiring", "wrist_ik"]
