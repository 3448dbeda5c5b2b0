"""Features: differentiable functions of the k-order state used as costs and constraints.

Every feature takes the robot first, then its required arguments, then keyword-only options.
One family per module: ``joint`` (posture, velocity, acceleration, limits), ``frame``
(positions, orientations, alignment, velocities), ``geometry`` (planes, spheres), ``contact``
(boxes, axes), ``dynamics`` (joint torques), ``custom`` (your own function).
"""

from ._shared import Sphere
from .base import Context, Feature, Target
from .contact import AxisCoordinates, BoxClearance, axis_frame
from .custom import CustomFeature
from .dynamics import JointTorques
from .frame import (
    FrameLinearVelocity,
    FrameOrientation,
    FramePosition,
    FrameVectorAlignment,
    RelativePosition,
)
from .geometry import HalfSpace, PlaneDistance, SphereDistance
from .joint import (
    JointAcceleration,
    JointDerivative,
    JointLimits,
    JointPosition,
    JointVelocity,
)

__all__ = [
    "AxisCoordinates",
    "BoxClearance",
    "Context",
    "CustomFeature",
    "Feature",
    "FrameLinearVelocity",
    "FrameOrientation",
    "FramePosition",
    "FrameVectorAlignment",
    "HalfSpace",
    "JointAcceleration",
    "JointDerivative",
    "JointLimits",
    "JointPosition",
    "JointTorques",
    "JointVelocity",
    "PlaneDistance",
    "RelativePosition",
    "Sphere",
    "SphereDistance",
    "Target",
    "axis_frame",
]
