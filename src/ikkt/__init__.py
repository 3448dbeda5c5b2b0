"""ikkt: inverse KKT motion optimization.

KOMO-style constrained trajectory optimization (:class:`MotionProblem`, :func:`optimize`) and
learning cost weights from demonstrations (:class:`Demonstration`, :func:`learn`).

The core library is ``robot``, ``features``, ``problem``, ``scaling``, ``evaluation``,
``linalg``, ``solve``, ``learning``, ``demos`` and ``task`` (task files); ``experiments``,
``bench`` and ``cli`` are applications built on the public API below (docs/architecture.md).
"""

from __future__ import annotations

from . import features, robots
from .demos import Demonstration, ValidationReport, add_noise, load_demonstrations
from .errors import (
    DemonstrationError,
    IkktError,
    InvalidInputError,
    LearningError,
    MissingEnvironmentError,
    RobotModelError,
    TaskError,
    UnknownFrameError,
    UnknownJointError,
    UnknownNameError,
    UnknownParameterError,
)
from .evaluation import ActiveSet, Evaluation, Stationarity, TermEvaluation, TermViolation
from .learning import (
    HeldoutReport,
    IdentifiabilityReport,
    LearnedModel,
    LearnOptions,
    LearnResult,
    RefineOptions,
    RobustOptions,
    RobustResult,
    cramer_rao,
    cross_validate,
    estimate_noise,
    evaluate_generalisation,
    learn,
    learn_robust,
    refine_theta,
)
from .problem import MotionProblem, Structure, Term
from .robot import FrameKinematics, Robot
from .solve import (
    Damping,
    Endgame,
    LineSearch,
    OptimizerOptions,
    Penalty,
    Solution,
    Termination,
    optimize,
    optimize_multistart,
)

__version__ = "0.1.0"

__all__ = [
    "ActiveSet",
    "Damping",
    "Demonstration",
    "DemonstrationError",
    "Endgame",
    "Evaluation",
    "FrameKinematics",
    "HeldoutReport",
    "IdentifiabilityReport",
    "IkktError",
    "InvalidInputError",
    "LearnOptions",
    "LearnResult",
    "LearnedModel",
    "LearningError",
    "LineSearch",
    "MissingEnvironmentError",
    "MotionProblem",
    "OptimizerOptions",
    "Penalty",
    "RefineOptions",
    "Robot",
    "RobotModelError",
    "RobustOptions",
    "RobustResult",
    "Solution",
    "Stationarity",
    "Structure",
    "TaskError",
    "Term",
    "TermEvaluation",
    "TermViolation",
    "Termination",
    "UnknownFrameError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownParameterError",
    "ValidationReport",
    "__version__",
    "add_noise",
    "cramer_rao",
    "cross_validate",
    "estimate_noise",
    "evaluate_generalisation",
    "features",
    "learn",
    "learn_robust",
    "load_demonstrations",
    "optimize",
    "optimize_multistart",
    "refine_theta",
    "robots",
]
