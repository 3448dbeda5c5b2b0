"""Constraints the start violates.

The prefix ``x_{1-k}..x_0`` (the start ``x0``, at rest by default) is given, not optimised, and
the constraints are imposed at ``t ≥ 1`` only. A start inside an obstacle or outside a limit is
therefore no error for the solver: the first step jumps out of the violation (a tool that
starts inside an obstacle leaves it at metres per second) and the solution reads "converged".
:func:`start_violations` evaluates every constraint term imposed from ``t = 1`` at the
configurations before ``x_1``: order-0 features at each prefix configuration, a feature of
order ``o`` at the times ``t ≤ 0`` whose ``o`` predecessors the prefix holds (with ``k = 0``,
order-0 features at ``x0``). :func:`ikkt.optimize` puts the result in
:attr:`ikkt.Solution.start_violations` and a note in :attr:`ikkt.Solution.notes`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidInputError
from ..features.base import Context
from ..problem import MotionProblem
from ..scaling import typical_scale
from .options import Termination


@dataclass(frozen=True)
class StartViolation:
    """The largest violation of one constraint term before ``x_1``.

    Attributes:
        term: the term's name.
        kind: ``"eq"`` (violation ``|h|``) or ``"ineq"`` (violation ``max(g, 0)``).
        violation: the largest violation over its rows at the times checked [``unit``].
        time: the time step ``t ≤ 0`` of that violation (0: ``x0``).
        unit: the unit of the feature's values (``""``: unknown or none).
    """

    term: str
    kind: str
    violation: float
    time: int
    unit: str


def start_violations(
    problem: MotionProblem, y: Mapping[str, ArrayLike] | None = None, tol: float | None = None
) -> list[StartViolation]:
    """The constraint terms imposed from ``t = 1`` that the start violates by more than
    ``tol`` (default: :attr:`Termination.tol_violation`), worst first (module docstring).

    Raises:
        MissingEnvironmentError, InvalidInputError: ``y`` as :meth:`MotionProblem.check_env`.
    """
    ok = isinstance(tol, (int, float, np.integer, np.floating)) and not isinstance(tol, bool)
    if tol is not None and not (ok and math.isfinite(tol) and tol >= 0):  # type: ignore[arg-type]
        # a tol < 0 listed every term, as violated by 0.0
        raise InvalidInputError(f"start_violations: tol must be a finite number ≥ 0, got {tol!r}")
    tol_v = Termination().tol_violation if tol is None else float(tol)
    return violations_before_start(problem, problem.check_env(y), tol_v)


def violations_before_start(
    problem: MotionProblem, env: Mapping[str, NDArray[np.float64]], tol: float
) -> list[StartViolation]:
    """:func:`start_violations` for an ``env`` already checked."""
    terms = [t for t in problem.terms if t.kind != "cost" and t.times.size and t.times[0] == 1]
    if not terms:
        return []
    pre = problem.prefix if problem.order else problem.x0[None, :]
    K = len(pre)  # row r holds time r - K + 1 (≤ 0)
    kin = problem.layout().kinematics(problem.robot, pre)
    ctx = Context(problem.robot, pre, K, problem.tau, env, kin)
    out = []
    for term in terms:
        rows = np.arange(term.feature.order, K, dtype=np.intp)
        if not rows.size:
            continue
        value = term.feature.values(ctx, rows)
        viol = np.abs(value) if term.kind == "eq" else np.maximum(value, 0.0)
        per_row = viol.max(axis=1)
        i = per_row.size - 1 - int(np.argmax(per_row[::-1]))  # the latest of equal ones
        if per_row[i] > tol:
            unit = typical_scale(term.feature, problem.T * problem.tau, problem.x0).unit
            t = int(rows[i]) - K + 1
            out.append(StartViolation(term.name, term.kind, float(per_row[i]), t, unit))
    return sorted(out, key=lambda v: -v.violation)


def start_notes(
    problem: MotionProblem, found: list[StartViolation], x: NDArray[np.float64]
) -> list[str]:
    """A note per violation of :func:`start_violations`, with the first step's fastest joint
    (``x`` the solution's ``(T, n)`` configurations)."""
    notes = []
    step = ""
    if problem.order and found:
        moved = np.abs(x[0] - problem.prefix[-1])
        j = int(np.argmax(moved))
        step = (
            f" (the first step, {problem.tau:g} s, moves joint "
            f"{problem.robot.joint_names[j]!r} by {moved[j]:.3g})"
        )
    for v in found:
        what = "equality" if v.kind == "eq" else "inequality"
        u = f" {v.unit}" if v.unit else ""
        at = "the start x0 (t=0)" if v.time == 0 else f"the prefix at t={v.time}"
        notes.append(
            f"{at} violates {what} term {v.term!r} by {v.violation:.3g}{u}: constraints are "
            f"imposed from t=1 only, so the motion jumps out of it{step}; move the start or "
            "the scene"
        )
    return notes
