"""The θ of a held-out evaluation, checked (:func:`checked_thetas`, :func:`checked_theta`), its
learners and predictors checked (:func:`checked_methods`), the θ
a learner's result plans with (:func:`planning_theta`) and its fit (:func:`fit_info`), for
:mod:`ikkt.learning.heldout`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import IkktError, InvalidInputError, UnknownParameterError
from ..problem import MotionProblem
from ..solve.augmented_lagrangian import solve_theta


def checked_thetas(
    problem: MotionProblem, thetas: Mapping[str, Any] | None
) -> dict[str, dict[str, float] | list[dict[str, float]]]:
    """The fixed θ of :func:`evaluate_generalisation` by method, each checked as
    :func:`ikkt.optimize` checks its θ (:meth:`ikkt.MotionProblem.theta_vector`: every
    parameter by name, or ``(p,)`` numbers in ``problem.parameters`` order) and returned by
    name; a sequence of such θ (random draws) gives a list.

    Raises:
        InvalidInputError, UnknownParameterError: as :meth:`~ikkt.MotionProblem.theta_vector`,
            the message starting with ``thetas['<method>']`` (and ``[<draw>]``).
    """
    if thetas is None:
        return {}
    if not isinstance(thetas, Mapping):
        raise InvalidInputError(
            f"thetas must map method names to θ, got {type(thetas).__name__}; e.g. "
            "thetas={'uniform': ikkt.learning.uniform_theta(problem)}"
        )
    out: dict[str, dict[str, float] | list[dict[str, float]]] = {}
    for method, th in thetas.items():
        what = f"thetas[{method!r}]"
        if _is_draws(th):
            out[method] = [checked_theta(problem, f"{what}[{j}]", t) for j, t in enumerate(th)]
        else:
            out[method] = checked_theta(problem, what, th)
    return out


#: how each kind of method of a held-out evaluation is given, for the messages
_METHOD_EXAMPLES = {
    "learners": "learners={'robust': ikkt.learning.robust_learner()} (a learner: (problem, "
    "train) → result or θ)",
    "predictors": "predictors={'mine': my_predictor} (a predictor: (problem, train, y) → "
    "(T, n) motion)",
}


def checked_methods(methods: Any, what: str) -> dict[str, Any]:
    """The ``learners`` or ``predictors`` (``what``) of :func:`evaluate_generalisation` and
    :func:`cross_validate`: a mapping of method names to callables (``None``: none).

    Raises:
        InvalidInputError: not a mapping (a learner given alone, a list of them), or a value
            that is not callable, named with the form expected, before anything is planned
            (a list raised ``AttributeError: 'list' object has no attribute 'items'`` from
            inside; a value that is not callable failed in every fold).
    """
    if methods is None:
        return {}
    if not isinstance(methods, Mapping):
        raise InvalidInputError(
            f"{what} must map method names to {what[:-1]}s, got {type(methods).__name__}; "
            f"e.g. {_METHOD_EXAMPLES[what]}"
        )
    for name, fn in methods.items():
        if not callable(fn):
            raise InvalidInputError(
                f"{what}[{name!r}] is a {type(fn).__name__}, not callable; e.g. "
                f"{_METHOD_EXAMPLES[what]}"
            )
    return dict(methods)


def _is_draws(theta: Any) -> bool:
    """A sequence of θ (each a mapping or a row of numbers), not one θ."""
    if isinstance(theta, (Mapping, str, bytes)) or np.ndim(theta) == 0:
        return False
    try:
        items = list(theta)
    except TypeError:
        return False
    return bool(items) and all(isinstance(t, Mapping) or np.ndim(t) == 1 for t in items)


def checked_theta(problem: MotionProblem, what: str, theta: Any) -> dict[str, float]:
    """``theta`` by name, checked as :func:`ikkt.optimize` checks it; errors start with
    ``what`` (and name the parameters of a mapping whose weight is NaN, inf or < 0)."""
    try:
        vec = solve_theta(problem, theta)  # as optimize checks it (also: not all zero)
    except (InvalidInputError, UnknownParameterError) as exc:
        cause = exc.cause
        if isinstance(theta, Mapping) and isinstance(exc, InvalidInputError):
            bad = {k: v for k, v in theta.items() if not _weight(v)}
            cause = (
                f"{', '.join(f'{k} = {v!r}' for k, v in bad.items())}: {cause}" if bad else cause
            )
        raise type(exc)(f"{what}: {cause}", hint=exc.hint, cli_hint=exc.cli_hint) from None
    return dict(zip(problem.parameters, map(float, vec), strict=True))


def _weight(v: Any) -> bool:
    """A finite weight ≥ 0."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return False
    return math.isfinite(f) and f >= 0


def planning_theta(result: Any) -> Mapping[str, float]:
    """θ by name to re-plan with from a learner's result: a mapping itself, else the result's
    ``planning_theta()`` where it has one (:meth:`ikkt.LearnResult.planning_theta`,
    :meth:`ikkt.RobustResult.planning_theta`: the weights of the inert parameters filled in —
    the θ its saved model plans with, ``result.model().theta_for(problem)``), else its
    ``.theta``."""
    if isinstance(result, Mapping):
        return result
    if hasattr(result, "planning_theta"):
        return dict(result.planning_theta())
    return dict(result.theta)


def fit_info(result: Any) -> dict[str, Any]:
    """How well a learner's result explains its training data (JSON-ready).

    ``misfit`` and ``sigma_too_large`` (a learner's own verdict, e.g. the robust learner's)
    are passed through;
    inverse KKT gives ``objective_relative`` (share of the cost gradient left unexplained,
    ``θᵀQθ / θᵀGθ``; ``None`` where the cost gradient vanishes, as at an unconstrained
    optimum) and ``kkt_relative`` per demonstration; refinement gives ``rms_rad``. A result
    that says it itself (a ``fit_info()`` method, e.g. the command line's learner, which
    chooses between two fits: the chosen one's and which it chose) is asked.
    """
    own = getattr(result, "fit_info", None)
    if callable(own):
        return dict(own())
    out: dict[str, Any] = {}
    if hasattr(result, "misfit"):
        out["misfit"] = result.misfit
    if hasattr(result, "sigma_too_large"):
        out["sigma_too_large"] = bool(result.sigma_too_large)
    std = getattr(result, "std", None)  # a learner's standard deviations of θ, by name
    if isinstance(std, Mapping):
        out["theta_std"] = {str(k): _finite(v) for k, v in std.items()}
    if hasattr(result, "objective_relative"):
        out["objective"] = _finite(result.objective)
        out["objective_relative"] = _finite(result.objective_relative)
        out["kkt_relative"] = {d.name: _finite(d.kkt_relative_after) for d in result.demos}
    if hasattr(result, "rms") and hasattr(result, "rms_start"):
        out["rms_rad"] = float(result.rms)
        out["rms_start_rad"] = float(result.rms_start)
    return out


def _finite(v: Any) -> float | None:
    """``float(v)``, or ``None`` when it is not finite (JSON has no NaN)."""
    f = float(v)
    return f if math.isfinite(f) else None


def learned_theta(
    problem: MotionProblem, method: str, result: Any
) -> tuple[dict[str, float], dict[str, float]]:
    """The θ a learner's ``result`` plans with and the θ it reports, both checked as fixed
    ``thetas=`` are (every parameter by name, finite, ≥ 0, not all zero: a misspelt or
    missing name is refused, not planned with weight 0).

    Raises:
        InvalidInputError, UnknownParameterError: naming ``learners[<method>]``.
    """
    what = f"learners[{method!r}] returned θ"
    if not isinstance(result, Mapping) and not hasattr(result, "theta"):
        raise InvalidInputError(
            f"learners[{method!r}] returned {type(result).__name__}, not θ: a learner returns "
            "θ by parameter name (a dict) or a result with .theta (ikkt.LearnResult...)"
        )
    plan = checked_theta(problem, what, planning_theta(result))
    if isinstance(result, Mapping):
        return plan, plan
    try:  # the learner's own θ (its inert parameters at 0), by name
        vec = problem.theta_vector(result.theta)
    except (InvalidInputError, UnknownParameterError) as exc:
        raise type(exc)(f"{what}: {exc.cause}", hint=exc.hint) from None
    return plan, dict(zip(problem.parameters, map(float, vec), strict=True))


def checked_motion(problem: MotionProblem, method: str, scene: str, x: Any) -> Any:
    """A predictor's motion ``(T, n)`` as float, finite.

    Raises:
        InvalidInputError: another shape, or NaN/inf (naming ``predictors[<method>]``).
    """
    want = (problem.T, problem.n)
    arr = np.asarray(x, dtype=float)
    if arr.shape != want:
        raise InvalidInputError(
            f"predictors[{method!r}] returned a motion of shape {arr.shape} for scene "
            f"{scene!r}; a predictor returns x of shape (T, n) = {want}"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidInputError(
            f"predictors[{method!r}] returned NaN/inf for scene {scene!r} (first at step "
            f"{int(bad[0]) + 1}, joint {problem.robot.joint_names[int(bad[1])]!r})"
        )
    return arr


def failure(exc: BaseException) -> str:
    """What a user's learner or predictor raised, for a report's ``status`` (the exception's
    type named unless it is an ikkt error, whose message says what it is)."""
    if isinstance(exc, IkktError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"
