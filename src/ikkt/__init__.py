"""ikkt: inverse KKT motion optimization.

KOMO-style constrained trajectory optimization (:class:`MotionProblem`, :func:`optimize`) and
learning cost weights from demonstrations (:class:`Demonstration`, :func:`learn`).
"""

from __future__ import annotations

from . import features, robots
from .demos import Demonstration, ValidationReport, load_demonstrations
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
from .learn import LearnedModel, LearnOptions, LearnResult, learn
from .optimize import OptimizerOptions, Solution, optimize, optimize_multistart
from .problem import Evaluation, MotionProblem, Structure, Term
from .robot import FrameKinematics, Robot

__version__ = "0.1.0"

__all__ = [
    "Demonstration",
    "DemonstrationError",
    "Evaluation",
    "FrameKinematics",
    "IkktError",
    "InvalidInputError",
    "LearnOptions",
    "LearnResult",
    "LearnedModel",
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
    "ValidationReport",
    "__version__",
    "features",
    "learn",
    "load_demonstrations",
    "optimize",
    "optimize_multistart",
    "robots",
]
