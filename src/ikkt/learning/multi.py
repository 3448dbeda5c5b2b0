"""Inverse KKT learning where each demonstration has its own problem: :func:`learn_multi`.

Demonstrations of one task may differ in timing: their contact step (found by
:func:`ikkt.learning.keytimes.scan_key_times`), their horizon ``T`` or their time step ``τ``
(demonstrations at another speed, :mod:`ikkt.learning.alignment`). Each is then evaluated in the
problem built for its own timing, and the KKT systems add up exactly as in :func:`ikkt.learn`:
``Q = Σ_d Q_d(problem_d)``, one θ for all. The problems must share the parameter names (θ).

A *learner* is any callable ``(problems, demos) → LearnResult or (p,) θ`` (problems[i] for
demos[i]); :func:`multi_learner` gives the plain inverse KKT one, :func:`single_problem_learner`
adapts a learner of the ``(problem, demos)`` form (e.g. the robust learner) for the case where
all demonstrations share one problem.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..demos import Demonstration
from ..errors import InvalidInputError, LearningError
from ..problem import MotionProblem
from .kkt import kkt_system, qr_r
from .learner import fit_systems, warn_inconsistent, warn_repeats, with_start_jumps
from .options import LearnOptions
from .result import LearnResult

Array = NDArray[np.float64]
#: ``(problems, demos) → LearnResult | (p,) θ``: problems[i] is demos[i]'s problem
MultiLearner = Callable[[Sequence[MotionProblem], Sequence[Demonstration]], Any]


def learn_multi(
    problems: Sequence[MotionProblem],
    demos: Sequence[Demonstration],
    options: LearnOptions | None = None,
) -> LearnResult:
    """Learn one θ from demonstrations that each have their own problem (module docstring).

    Args:
        problems: ``problems[i]`` is the problem of ``demos[i]`` (e.g. built for its contact
            step or its duration); all with the same :attr:`~ikkt.MotionProblem.parameters`.
        demos: the demonstrations.
        options: learning settings (:class:`LearnOptions`).

    Returns:
        A :class:`LearnResult` as :func:`ikkt.learn` gives (its ``problem`` is the first one).

    Raises:
        InvalidInputError: lengths differ, or problems with different parameters.
        LearningError: no demonstrations, or no information about θ.

    Like :func:`ikkt.learn`, it warns (one line) about demonstrations that no θ of the family
    makes optimal (:attr:`LearnResult.inconsistent`) and about a demonstration given twice.
    """
    warn_repeats(list(demos))
    result = learn_multi_quietly(problems, demos, options)
    warn_inconsistent(result)
    return result


def learn_multi_quietly(
    problems: Sequence[MotionProblem],
    demos: Sequence[Demonstration],
    options: LearnOptions | None = None,
) -> LearnResult:
    """:func:`learn_multi` without its warning, for estimators that judge the fit themselves
    (the robust learner's start)."""
    t0 = time.perf_counter()
    pbs, ds = list(problems), list(demos)
    if not ds:
        raise LearningError("no demonstrations given")
    if len(pbs) != len(ds):
        raise InvalidInputError(
            f"learn_multi needs one problem per demonstration: {len(pbs)} problems for "
            f"{len(ds)} demonstrations"
        )
    names = pbs[0].parameters
    for pb in pbs[1:]:
        if pb.parameters != names:
            raise InvalidInputError(
                f"the problems' parameters differ: {list(pb.parameters)} vs {list(names)}; "
                "build every demonstration's problem with the same cost parameters"
            )
    opt = options or LearnOptions()
    for pb in pbs:
        opt.validate(pb)
    systems = [kkt_system(pb, d, opt, keep_matrices=False) for pb, d in zip(pbs, ds, strict=True)]
    result = fit_systems(pbs, systems, qr_r(np.vstack([s.R for s in systems])), opt, t0)
    return with_start_jumps(result, pbs, ds)


def multi_learner(options: LearnOptions | None = None) -> MultiLearner:
    """Plain inverse KKT over per-demonstration problems (:func:`learn_multi`) as a learner."""

    def run(problems: Sequence[MotionProblem], demos: Sequence[Demonstration]) -> LearnResult:
        return learn_multi(problems, demos, options)

    return run


def single_problem_learner(
    learner: Callable[[MotionProblem, Sequence[Demonstration]], Any],
) -> MultiLearner:
    """Adapt a ``(problem, demos)`` learner (e.g. the robust one) to the multi-problem form.

    The adapted learner requires every demonstration to share one problem (the same object, or
    problems with equal descriptions): that is the case after time alignment onto a reference
    problem (:func:`ikkt.learning.alignment.align_demos`).

    Raises:
        InvalidInputError: (when called) the demonstrations' problems differ.
    """

    def run(problems: Sequence[MotionProblem], demos: Sequence[Demonstration]) -> Any:
        pbs = list(problems)
        ref = pbs[0].describe()
        if any(pb is not pbs[0] and pb.describe() != ref for pb in pbs[1:]):
            raise InvalidInputError(
                "this learner takes one problem for all demonstrations, but their problems "
                "differ (e.g. per-demonstration key times): align the demonstrations onto one "
                "problem (align_demos) or use multi_learner"
            )
        return learner(pbs[0], list(demos))

    return run


def theta_of(result: Any, problem: MotionProblem) -> Array:
    """The ``(p,)`` θ (``Σθ = 1``) of a learner's result: a LearnResult-like object with
    ``theta_vector`` or ``theta``, or an array."""
    th = getattr(result, "theta_vector", None)
    if th is None:
        th = getattr(result, "theta", result)
    vec = problem.theta_vector(th)
    s = float(vec.sum())
    return vec / s if s > 0 else vec
