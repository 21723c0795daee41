"""Robot layer: the MMO-700 description (omnidirectional base + UR10e + VG10 suction cup), its
kinematics, whole-body Jacobian and limits. Knows nothing about how commands are produced.

See ``docs/robot.md`` for frames, joint order, parameters and their sources.
"""

from __future__ import annotations

from proact.robot.model import RobotModel, RobotState
from proact.robot.urdf import ARM_JOINTS

__all__ = ["ARM_JOINTS", "RobotModel", "RobotState"]
