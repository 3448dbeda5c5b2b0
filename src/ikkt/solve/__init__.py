"""The forward problem: Augmented Lagrangian + damped Gauss–Newton on the banded system.

``augmented_lagrangian`` holds :func:`optimize` (the outer loop), ``gauss_newton`` the inner
loop (step, line search, the state they share), ``options`` the grouped settings and
``solution`` the result, ``start`` the constraints a start violates.
"""

from .augmented_lagrangian import optimize, optimize_multistart, penalty_scale
from .options import Damping, Endgame, LineSearch, OptimizerOptions, Penalty, Termination
from .solution import Solution
from .start import StartViolation, start_violations

__all__ = [
    "Damping",
    "Endgame",
    "LineSearch",
    "OptimizerOptions",
    "Penalty",
    "Solution",
    "StartViolation",
    "Termination",
    "optimize",
    "optimize_multistart",
    "penalty_scale",
    "start_violations",
]
