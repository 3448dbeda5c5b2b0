"""Features: differentiable functions of the k-order state used as costs and constraints."""

from .base import Context, Feature, Target
from .contact import AxisCoordinates, BoxClearance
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
    "SphereDistance",
    "Target",
]
