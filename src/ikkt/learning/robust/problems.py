"""One problem per demonstration for the robust learner.

Demonstrations of one task may need their own problem (their contact step, horizon ``T`` or
time step ``τ``: :mod:`ikkt.learning.multi`). The robust learner's per-demonstration work is
already a pure function of ``(problem, demonstration, θ, state)``
(:func:`ikkt.learning.robust.newton.demo_reduction`); each demonstration's data carries its
problem (:class:`ikkt.learning.robust.demo.DemoData`), and the fit over θ only needs what the
problems share: the parameter names and the configuration dimension ``n``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ...errors import InvalidInputError, LearningError
from ...problem import MotionProblem

#: one problem for all demonstrations, or ``problems[i]`` for ``demos[i]``
Problems = MotionProblem | Sequence[MotionProblem]

__all__ = ["Problems", "first_problem", "per_demo_problems", "with_prefix"]


def with_prefix(problem: MotionProblem, prefix: NDArray[np.float64]) -> MotionProblem:
    """``problem`` itself when its prefix is ``prefix`` (a demonstration's, checked), else a
    shallow copy with that prefix (for planning the demonstration's own start)."""
    if np.array_equal(problem.prefix, prefix):
        return problem
    pb = copy.copy(problem)
    pb.set_prefix(prefix=prefix)
    return pb


def first_problem(problem: Problems, who: str = "learn_robust") -> MotionProblem:
    """The problem itself, or the first of one-per-demonstration problems (the reference for
    parameter names, ``n`` and option checks; ``who``: the function that needs them, for the
    message).

    Raises:
        LearningError: an empty sequence.
        InvalidInputError: neither a problem nor a sequence, or an element that is not a
            :class:`~ikkt.MotionProblem`.
    """
    if isinstance(problem, MotionProblem):
        return problem
    if isinstance(problem, (str, bytes)) or not isinstance(problem, Sequence):
        raise InvalidInputError(
            f"{who} needs a MotionProblem, or one per demonstration, got {type(problem).__name__}"
        )
    pbs = list(problem)
    if not pbs:
        raise LearningError("no problems given: pass one problem or one per demonstration")
    bad = [type(pb).__name__ for pb in pbs if not isinstance(pb, MotionProblem)]
    if bad:
        raise InvalidInputError(f"expected MotionProblem objects, got {sorted(set(bad))}")
    return pbs[0]


def per_demo_problems(
    problem: Problems, count: int, who: str = "learn_robust"
) -> list[MotionProblem]:
    """``count`` problems, one per demonstration: one problem repeated, or the given ones
    (``who``: the function that needs them, for the message).

    Raises:
        InvalidInputError: neither a problem nor a sequence of them, a sequence whose length
            is not ``count``, or problems whose parameters or configuration dimension differ.
    """
    ref = first_problem(problem, who)
    if isinstance(problem, MotionProblem):
        return [problem] * count
    pbs = list(problem)
    if len(pbs) != count:
        raise InvalidInputError(
            f"{who} needs one problem per demonstration: {len(pbs)} problems for "
            f"{count} demonstrations (or pass a single problem for all)"
        )
    for i, pb in enumerate(pbs):
        if pb.parameters != ref.parameters:
            raise InvalidInputError(
                f"problem {i} has parameters {list(pb.parameters)}, problem 0 has "
                f"{list(ref.parameters)}: build every demonstration's problem with the same "
                "cost parameters"
            )
        if pb.n != ref.n:
            raise InvalidInputError(
                f"problem {i} has {pb.n} joints, problem 0 has {ref.n}: the problems must be "
                "for the same robot"
            )
    return pbs
