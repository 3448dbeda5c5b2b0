"""ikkt: inverse KKT motion optimization.

KOMO-style constrained trajectory optimization (:class:`MotionProblem`, :func:`optimize`) and
learning cost weights from demonstrations (:class:`Demonstration`, :func:`learn`).

The core library is ``robot``, ``features``, ``problem``, ``scaling``, ``evaluation``,
``linalg``, ``solve``, ``learning``, ``demos`` and ``task`` (task files); ``experiments``,
``bench`` and ``cli`` are applications built on the public API below (docs/architecture.md).

The names below are imported on first use (``import ikkt`` alone loads no numpy, SciPy or
pinocchio), so that the command line can refuse a bad call before paying for them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from . import demos, features, learning, parallel, robots, task, timebasis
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
    from .jacobian_check import JacobianCheck, TermJacobianCheck, check_jacobians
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
        StartViolation,
        Termination,
        optimize,
        optimize_multistart,
        start_violations,
    )

#: public name → the submodule that defines it (imported on first use, PEP 562); the core
#: subpackages the documentation names as ``ikkt.task.load_task``, ``ikkt.timebasis...``
#: are attributes too (without an ``import ikkt.task`` of its own, ``ikkt.task`` was an
#: AttributeError until another name had imported it)
_LAZY = {
    "demos": "ikkt.demos",
    "learning": "ikkt.learning",
    "task": "ikkt.task",
    "timebasis": "ikkt.timebasis",
    "features": "ikkt.features",
    "parallel": "ikkt.parallel",
    "robots": "ikkt.robots",
    "Demonstration": "ikkt.demos",
    "ValidationReport": "ikkt.demos",
    "add_noise": "ikkt.demos",
    "load_demonstrations": "ikkt.demos",
    "DemonstrationError": "ikkt.errors",
    "IkktError": "ikkt.errors",
    "InvalidInputError": "ikkt.errors",
    "LearningError": "ikkt.errors",
    "MissingEnvironmentError": "ikkt.errors",
    "RobotModelError": "ikkt.errors",
    "TaskError": "ikkt.errors",
    "UnknownFrameError": "ikkt.errors",
    "UnknownJointError": "ikkt.errors",
    "UnknownNameError": "ikkt.errors",
    "UnknownParameterError": "ikkt.errors",
    "ActiveSet": "ikkt.evaluation",
    "Evaluation": "ikkt.evaluation",
    "Stationarity": "ikkt.evaluation",
    "TermEvaluation": "ikkt.evaluation",
    "TermViolation": "ikkt.evaluation",
    "JacobianCheck": "ikkt.jacobian_check",
    "TermJacobianCheck": "ikkt.jacobian_check",
    "check_jacobians": "ikkt.jacobian_check",
    "HeldoutReport": "ikkt.learning",
    "IdentifiabilityReport": "ikkt.learning",
    "LearnedModel": "ikkt.learning",
    "LearnOptions": "ikkt.learning",
    "LearnResult": "ikkt.learning",
    "RefineOptions": "ikkt.learning",
    "RobustOptions": "ikkt.learning",
    "RobustResult": "ikkt.learning",
    "cramer_rao": "ikkt.learning",
    "estimate_noise": "ikkt.learning",
    "learn_robust": "ikkt.learning",
    "cross_validate": "ikkt.learning",
    "evaluate_generalisation": "ikkt.learning",
    "learn": "ikkt.learning",
    "refine_theta": "ikkt.learning",
    "MotionProblem": "ikkt.problem",
    "Structure": "ikkt.problem",
    "Term": "ikkt.problem",
    "FrameKinematics": "ikkt.robot",
    "Robot": "ikkt.robot",
    "Damping": "ikkt.solve",
    "Endgame": "ikkt.solve",
    "LineSearch": "ikkt.solve",
    "OptimizerOptions": "ikkt.solve",
    "Penalty": "ikkt.solve",
    "Solution": "ikkt.solve",
    "StartViolation": "ikkt.solve",
    "Termination": "ikkt.solve",
    "optimize": "ikkt.solve",
    "optimize_multistart": "ikkt.solve",
    "start_violations": "ikkt.solve",
}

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
    "JacobianCheck",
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
    "StartViolation",
    "Stationarity",
    "Structure",
    "TaskError",
    "Term",
    "TermEvaluation",
    "TermJacobianCheck",
    "TermViolation",
    "Termination",
    "UnknownFrameError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownParameterError",
    "ValidationReport",
    "__version__",
    "add_noise",
    "check_jacobians",
    "cramer_rao",
    "cross_validate",
    "demos",
    "estimate_noise",
    "evaluate_generalisation",
    "features",
    "learn",
    "learn_robust",
    "learning",
    "load_demonstrations",
    "optimize",
    "optimize_multistart",
    "parallel",
    "refine_theta",
    "robots",
    "start_violations",
    "task",
    "timebasis",
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ikkt' has no attribute {name!r}")
    mod = importlib.import_module(module)
    value = mod if module == f"ikkt.{name}" else getattr(mod, name)
    globals()[name] = value  # later look-ups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
