"""Inverse KKT learning: cost parameters θ from demonstrations (paper §4): :func:`learn`.

Per demonstration the KKT system gives ``Q_d`` (:mod:`ikkt.learning.kkt`); then
``Q = Σ_d Q_d`` and θ solves ``min θᵀQθ`` over ``θ ≥ 0, Σθ = 1`` (default, convex), or the
paper's ``‖θ‖² ≥ 1`` (non-convex, projected Newton), or, beyond the paper, the joint problem
over ``(θ, λ)`` with ``λ_ineq ≥ 0`` (:mod:`ikkt.learning.qp`). Parameters the data cannot
determine are named (:mod:`ikkt.learning.identifiability`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .. import progress
from ..demos import Demonstration
from ..errors import DemonstrationError, InvalidInputError, LearningError
from ..problem import MotionProblem
from .heldout_notes import LearnNote, collect_learn_note
from .identifiability import excitation_analysis, identifiability_report
from .kkt import DemoKKT, kkt_system, qr_r, warn_once
from .options import LearnOptions
from .qp import simplex_qp, solve_joint, sphere_qp
from .result import LearnResult, demo_result, gradient_size2
from .starts import start_jump_message, start_jumps

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


def learn(
    problem: MotionProblem,
    demos: Sequence[Demonstration | str | Path] | Demonstration | str | Path,
    options: LearnOptions | None = None,
) -> LearnResult:
    """Learn the cost parameters θ of ``problem`` from demonstrations (inverse KKT).

    Args:
        problem: the motion problem whose cost parameters are learned (``problem.parameters``).
        demos: demonstrations (or paths of demonstration files), each with ``T``, ``n`` and
            environment matching the problem.
        options: settings (:class:`LearnOptions`).

    Returns:
        A :class:`LearnResult`: θ (``Σθ = 1``), multipliers and KKT residuals per
        demonstration, and the identifiability report.

    Raises:
        LearningError: no demonstrations, no cost parameters, zero features (by default),
            or no information at all (``Q = 0``: the constraints explain every cost gradient).
        DemonstrationError: a demonstration that does not fit the problem, or that violates
            its constraints by more than ``options.constraint_tol`` (names the demonstration,
            the term and the time step; ``constraint_violations="report"`` learns anyway).
        UnknownParameterError: ``options.exclude`` names an unknown parameter.

    Warnings are logged (each one line): a demonstration given twice (it counts double),
    demonstrations that no θ of the family makes optimal (:attr:`LearnResult.inconsistent`:
    their relative KKT residual stays above :data:`~ikkt.learning.result.INCONSISTENT_RESIDUAL`
    after learning; the summary says so too), and demonstrations whose first step jumps from
    ``x₀`` (:attr:`LearnResult.notes`, :mod:`ikkt.learning.starts`: a missing prefix).
    """
    demo_list = demonstrations(demos)
    warn_repeats(demo_list)
    result = learn_quietly(problem, demo_list, options)
    warn_inconsistent(result)
    return result


def learn_quietly(
    problem: MotionProblem,
    demos: Sequence[Demonstration | str | Path] | Demonstration | str | Path,
    options: LearnOptions | None = None,
) -> LearnResult:
    """:func:`learn` without its two warnings, for estimators that start from it and judge the
    fit themselves (the robust learner; ``ikkt learn``'s default, which warns once itself)."""
    t0 = time.perf_counter()
    opt = _checked_options(problem, options)
    names = problem.parameters
    p = len(names)
    if p == 0:
        raise LearningError(
            "the problem has no cost parameters: add cost terms (problem.add_cost) to learn"
        )
    demo_list = demonstrations(demos)
    systems, R_all = _kkt_systems(problem, demo_list, opt)
    result = fit_systems([problem] * len(systems), systems, R_all, opt, t0)
    return with_start_jumps(result, [problem] * len(demo_list), demo_list)


def with_start_jumps(
    result: LearnResult, problems: Sequence[MotionProblem], demos: Sequence[Demonstration]
) -> LearnResult:
    """``result`` with the demonstrations whose first step jumps (:func:`start_jumps`, with
    ``problems[i]`` for ``demos[i]``) in its :attr:`~LearnResult.start_jumps` and their note
    in its :attr:`~LearnResult.notes`."""
    jumps = start_jumps(problems, demos)
    if not jumps:
        return result
    return replace(result, notes=[start_jump_message(jumps)], start_jumps=jumps)


def warn_inconsistent(result: LearnResult) -> None:
    """The warning line on demonstrations that no θ makes optimal, if any
    (:meth:`LearnResult.inconsistency_note`; once per :func:`violations_warned_once` scope),
    else one per :attr:`LearnResult.notes` (the start jumps). In a fold of
    :func:`ikkt.cross_validate` both are recorded instead, for its one line over the folds
    (:func:`~.heldout_notes.learn_note_summary`)."""
    residuals, jumps = result.inconsistent_residuals, tuple(result.start_jumps)
    if (residuals or jumps) and collect_learn_note(LearnNote(residuals, jumps)):
        return  # in a cross_validate, which says them over its folds
    note = result.inconsistency_note()
    if note:
        warn_once(log, note, kind="inconsistent")
    for other in [] if note else result.notes:
        warn_once(log, other, kind="start_jump")


def warn_repeats(demos: Sequence[Demonstration]) -> None:
    """One warning line per demonstration given again (:func:`identical_pairs`)."""
    for i, j in identical_pairs(demos):
        warn_once(
            log,
            f"{demos[i].label} and {demos[j].label} (demos[{i}] and demos[{j}]) are the same "
            "demonstration (same x and scene): it counts twice in Q, weighing its scene double; "
            "pass it once unless that is meant",
        )


def fit_systems(
    problems: Sequence[MotionProblem],
    systems: Sequence[DemoKKT],
    R_all: Array,
    opt: LearnOptions,
    t0: float,
) -> LearnResult:
    """θ, the identifiability report and the :class:`LearnResult` from the KKT systems.

    Args:
        problems: each system's problem (all with the same parameters; the first is reported).
        systems: the demonstrations' KKT systems.
        R_all: the R factor of all systems' stacked R's (``R_allᵀR_all = Σ_d Q_d``).
        opt: the validated settings.
        t0: ``time.perf_counter()`` at the start (for ``seconds``).

    Raises:
        LearningError: no information about θ (``Q = 0`` on every parameter).
    """
    problem = problems[0]
    names = problem.parameters
    p = len(names)
    systems = list(systems)
    Q = sum((s.Q for s in systems), np.zeros((p, p)))
    gram = sum((s.gram for s in systems), np.zeros((p, p)))

    reasons, excitation = excitation_analysis(names, Q, gram, opt)
    fit = [j for j in range(p) if names[j] not in reasons]
    if not fit:
        raise LearningError(
            "no information about θ: Q = Σ_d Q_d is zero on every parameter, i.e. the active "
            f"constraints explain every cost gradient at every demonstration ({reasons})"
        )
    fit_idx = np.array(fit, dtype=np.intp)
    Rf = R_all[:, fit_idx]
    th_f, lam_joint = _solve_qp(systems, Rf, Q[np.ix_(fit_idx, fit_idx)], fit_idx, opt)
    theta = np.zeros(p)
    theta[fit_idx] = np.maximum(th_f, 0.0)
    theta /= theta.sum()

    report = identifiability_report(names, Rf, [names[j] for j in fit], reasons, excitation, opt)

    theta_before = np.zeros(p)
    theta_before[fit_idx] = 1.0 / fit_idx.size
    results = [
        demo_result(pb, s, theta, theta_before, None if lam_joint is None else lam_joint[i])
        for i, (pb, s) in enumerate(zip(problems, systems, strict=True))
    ]
    obj = float(np.sum((R_all @ theta) ** 2))
    grad2 = sum(gradient_size2(s.gram, theta) for s in systems)
    return LearnResult(
        parameters=names,
        theta=dict(zip(names, map(float, theta), strict=True)),
        theta_vector=theta,
        method=opt.method,
        objective=obj,
        objective_relative=obj / grad2 if grad2 > 0 else float("nan"),
        Q=Q,
        identifiability=report,
        demos=results,
        options=opt,
        problem=problem.describe(),
        seconds=time.perf_counter() - t0,
        source_problem=problem,
    )


def _checked_options(problem: MotionProblem, options: LearnOptions | None) -> LearnOptions:
    """The settings, validated against the problem (which must be a MotionProblem)."""
    if not isinstance(problem, MotionProblem):
        several = isinstance(problem, (list, tuple)) and all(
            isinstance(p, MotionProblem) for p in problem
        )
        raise InvalidInputError(
            f"learn needs a MotionProblem first, got {type(problem).__name__}: "
            "learn(problem, demos, options)",
            hint=(
                "for one problem per demonstration use ikkt.learning.learn_multi(problems, "
                "demos) (or ikkt.learn_robust(problems, demos))"
                if several
                else None
            ),
        )
    if options is not None and not isinstance(options, LearnOptions):
        raise InvalidInputError(f"options must be LearnOptions, got {type(options).__name__}")
    opt = options or LearnOptions()
    opt.validate(problem)
    return opt


def _kkt_systems(
    problem: MotionProblem, demos: list[Demonstration], opt: LearnOptions
) -> tuple[list[DemoKKT], Array]:
    """The KKT system of each demonstration and the R factor of all their stacked R's."""
    systems: list[DemoKKT] = []
    R_all = np.zeros((0, len(problem.parameters)))
    for d in progress.track(demos, "inverse KKT", unit="demo"):
        sysd = kkt_system(problem, d, opt, keep_matrices=False)
        systems.append(sysd)
        R_all = qr_r(np.vstack([R_all, sysd.R]))
        log.debug("demo %s: %d active rows", d.name, sysd.active.size)
    return systems, R_all


def demonstrations(
    demos: Sequence[Demonstration | str | Path] | Demonstration | str | Path,
) -> list[Demonstration]:
    """The demonstrations as objects: one or a sequence of :class:`Demonstration` objects or
    file paths (loaded), as :func:`learn` takes them.

    Raises:
        LearningError: none given (``None`` or empty).
        InvalidInputError: not a demonstration, a path or a sequence of them.
        DemonstrationError: an item that is neither, a file that cannot be read, or NaN/inf
            written into a demonstration's arrays (:meth:`Demonstration.check_finite`).
    """
    if demos is None:
        raise LearningError("no demonstrations given (demos is None)")
    if isinstance(demos, (str, Path, Demonstration)):
        demos = [demos]
    try:
        items = list(demos)
    except TypeError:
        raise InvalidInputError(
            f"demos must be a list of Demonstration objects or file paths, got "
            f"{type(demos).__name__}"
        ) from None
    out = []
    for i, d in enumerate(items):
        if isinstance(d, Demonstration):
            d.check_finite()
            out.append(d)
        elif isinstance(d, (str, Path)):
            out.append(Demonstration.load(d))
        else:
            raise DemonstrationError(
                f"demos[{i}]: expected a Demonstration or a file path, got {type(d).__name__}"
            )
    if not out:
        raise LearningError("no demonstrations given")
    return out


def identical_pairs(demos: Sequence[Demonstration]) -> list[tuple[int, int]]:
    """Index pairs ``(i, j)``, ``i < j``, of demonstrations with the same motion ``x`` and the
    same scene ``y`` (bit for bit): ``j`` repeats the first ``i`` it equals."""
    first: dict[tuple[object, ...], int] = {}
    out = []
    for j, d in enumerate(demos):
        x = np.asarray(d.x, dtype=float)
        key = (
            x.shape,
            x.tobytes(),
            *((k, np.asarray(d.y[k], dtype=float).tobytes()) for k in sorted(d.y)),
        )
        if key in first:
            out.append((first[key], j))
        else:
            first[key] = j
    return out


def _solve_qp(
    systems: list[DemoKKT], Rf: Array, Qf: Array, fit_idx: IntArray, opt: LearnOptions
) -> tuple[Array, list[Array] | None]:
    """θ over the fitted parameters (and, for ``"joint"``, the inequality multipliers)."""
    if opt.method == "joint":
        th_f, lam_joint = solve_joint(systems, fit_idx)
        return th_f, lam_joint
    Rq = Rf
    if opt.ridge > 0:
        rho = opt.ridge * float(np.trace(Qf)) / fit_idx.size
        Rq = np.vstack([Rf, np.sqrt(rho) * np.eye(fit_idx.size)])
    th_f = simplex_qp(Rq)
    if opt.method == "sphere":
        th_s = sphere_qp(Qf, [th_f], max_iterations=opt.newton_max_iterations, tol=opt.newton_tol)
        th_f = th_s / th_s.sum() if th_s.sum() > 0 else th_f
    return th_f, None
