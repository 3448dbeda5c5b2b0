"""ikkt: inverse KKT motion optimization.

KOMO-style constrained trajectory optimization (:class:`MotionProblem`, :func:`optimize`) and
learning cost weights from demonstrations.
"""

from __future__ import annotations

from . import features, robots
from .errors import (
    DemonstrationError,
    IkktError,
    InvalidInputError,
    LearningError,
    MissingEnvironmentError,
    RobotModelError,
    UnknownFrameError,
    UnknownJointError,
    UnknownNameError,
    UnknownParameterError,
)
from .optimize import OptimizerOptions, Solution, optimize
from .problem import Evaluation, MotionProblem, Structure, Term
from .robot import FrameKinematics, Robot

__version__ = "0.1.0"

__all__ = [
    "DemonstrationError",
    "Evaluation",
    "FrameKinematics",
    "IkktError",
    "InvalidInputError",
    "LearningError",
    "MissingEnvironmentError",
    "MotionProblem",
    "OptimizerOptions",
    "Robot",
    "RobotModelError",
    "Solution",
    "Structure",
    "Term",
    "UnknownFrameError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownParameterError",
    "__version__",
    "features",
    "optimize",
    "robots",
]
