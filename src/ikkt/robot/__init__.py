"""Robot models: URDF reduction, joints, limits, frames, and vectorised kinematics."""

from .kinematics import FrameKinematics
from .model import Robot

__all__ = ["FrameKinematics", "Robot"]
