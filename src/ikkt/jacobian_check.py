"""Checking the analytic Jacobians of a problem's terms (or of one feature) against finite
differences: :func:`check_jacobians`.

A wrong Jacobian does not make the solver fail: it converges to a point that is not the
optimum (its stationarity is measured with the same wrong Jacobian), and :func:`ikkt.learn`
then returns wrong weights without a flag. Run this check on every feature you write.

Every term is evaluated at one trajectory exactly as the solver evaluates it
(:meth:`MotionProblem.evaluate`); its window Jacobians (``∂φ_t/∂x_{t−o..t}``, the prefix rows
included) are compared row by row with central differences of the term's values
(:func:`~ikkt.features._differences.compare_rows`). A feature at time ``t`` reads only
``x_{t−o}..x_t`` and ``o ≤ k``, so the configurations ``k + 1`` apart are perturbed together:
``2·(k + 1)·n`` values-only evaluations check the whole trajectory whatever ``T``. A feature
that reads rows outside its window shows up as a Jacobian error. Features have no derivatives
with respect to the environment values ``y`` (ikkt never uses them), so none are checked.
Each term's feature is also checked for what it promises beyond its Jacobian
(:mod:`ikkt._feature_contract`: its declared frames and environment values, ``linear``, its
``curvature()``), which costs a few evaluations of that feature alone.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._feature_contract import contract_problems
from .checks import as_float_array
from .errors import InvalidInputError
from .features._differences import STEP, TOL, compare_rows, strided_differences
from .features.base import Feature

if TYPE_CHECKING:
    from .evaluation import Evaluation
    from .problem import MotionProblem, Term

Array = NDArray[np.float64]
#: the relative difference between ``Feature.values`` and ``Feature.compute``'s values allowed
VALUE_TOL = 1e-9


@dataclass(frozen=True)
class WorstEntry:
    """The Jacobian entry with the largest relative error of a term.

    Attributes:
        time: the time step ``t`` of the row.
        row: the feature row (0..dim-1).
        wrt_time: the time of the configuration differentiated (``t − o .. t``; ≤ 0: prefix).
        joint: the joint differentiated.
        analytic: the feature's value of ``∂φ/∂x``.
        finite_difference: the central difference.
        relative_error: the row's error divided by its size.
    """

    time: int
    row: int
    wrt_time: int
    joint: str
    analytic: float
    finite_difference: float
    relative_error: float

    def describe(self) -> str:
        return (
            f"t={self.time} row {self.row}, d/dx_{self.wrt_time}[{self.joint}]: analytic "
            f"{self.analytic:.6g}, finite differences {self.finite_difference:.6g}"
        )


@dataclass(frozen=True)
class TermJacobianCheck:
    """The check of one term.

    Attributes:
        term: the term's name.
        kind: ``"cost"``, ``"eq"`` or ``"ineq"``.
        feature: the feature's class name.
        rows: number of scalar rows checked (time steps × dim).
        max_abs_error: largest ``|J − J_fd|`` over the smooth rows.
        max_rel_error: largest row error relative to the row's size, over the smooth rows.
        non_smooth_rows: rows on a kink here (one-sided differences disagree): not judged.
        value_error: relative difference of ``Feature.values`` and ``compute``'s values
            (the line search uses the first, the Jacobian goes with the second).
        passed: ``max_rel_error ≤ tol``, ``value_error ≤`` :data:`VALUE_TOL` and no
            ``problems``.
        worst: the entry of ``max_rel_error`` (``None`` when no row was judged).
        problems: what else is wrong with the feature, a sentence each
            (:mod:`ikkt._feature_contract`): a frame or environment value read but not
            declared, ``linear = True`` with a Jacobian that changes with ``x``, a
            ``curvature()`` that disagrees with differences of the Jacobian.
    """

    term: str
    kind: str
    feature: str
    rows: int
    max_abs_error: float
    max_rel_error: float
    non_smooth_rows: int
    value_error: float
    passed: bool
    worst: WorstEntry | None
    problems: tuple[str, ...] = ()


@dataclass(frozen=True)
class JacobianCheck:
    """What :func:`check_jacobians` found, per term.

    Attributes:
        terms: one :class:`TermJacobianCheck` per term checked, in the problem's order.
        tol: the relative tolerance.
        step: the finite-difference step (relative to ``max(1, |x|)``).
        evaluations: number of problem evaluations made.
        seconds: wall time of the check.
    """

    terms: list[TermJacobianCheck]
    tol: float
    step: float
    evaluations: int
    seconds: float

    @property
    def passed(self) -> bool:
        """Every term passed."""
        return all(t.passed for t in self.terms)

    @property
    def failed(self) -> list[str]:
        """Names of the terms that failed."""
        return [t.term for t in self.terms if not t.passed]

    def term(self, name: str) -> TermJacobianCheck:
        """The check of the term called ``name``."""
        for t in self.terms:
            if t.term == name:
                return t
        raise InvalidInputError(
            f"no term {name!r} was checked; checked: {', '.join(t.term for t in self.terms)}"
        )

    def summary(self) -> str:
        """A table of the terms and a line per failed or non-smooth term."""
        head = "passed" if self.passed else f"FAILED: {', '.join(self.failed)}"
        lines = [
            f"Jacobian check: {len(self.terms)} term{'s' if len(self.terms) != 1 else ''}, "
            f"{head} (relative tolerance {self.tol:g}, "
            f"step {self.step:g}; {self.evaluations} evaluations, {self.seconds:.2f} s)"
        ]
        width = max([4, *(len(t.term) for t in self.terms)])
        fwidth = max([7, *(len(t.feature) for t in self.terms)])
        lines.append(
            f"  {'term':<{width}}  kind  {'feature':<{fwidth}}  {'rows':>6}  "
            "max abs err  max rel err  result"
        )
        for t in self.terms:
            lines.append(
                f"  {t.term:<{width}}  {t.kind:<4}  {t.feature:<{fwidth}}  {t.rows:>6}  "
                f"{t.max_abs_error:>11.2e}  {t.max_rel_error:>11.2e}  "
                f"{'ok' if t.passed else 'FAILED'}"
            )
        for t in self.terms:
            lines += [f"  {t.term}: {note}" for note in _notes(t, self.tol)]
        return "\n".join(lines)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: the settings, ``passed``, ``failed`` and every term's numbers."""
        return {
            "passed": self.passed,
            "failed": self.failed,
            "tol": self.tol,
            "step": self.step,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "terms": [asdict(t) for t in self.terms],
        }


def _notes(t: TermJacobianCheck, tol: float) -> list[str]:
    notes = list(t.problems)
    if t.max_rel_error > tol and t.worst is not None:
        notes.append(
            f"Jacobian off by {t.max_rel_error:.3g} (relative to the row) at "
            f"{t.worst.describe()}: the {t.feature} returns a wrong Jacobian"
        )
    if t.value_error > VALUE_TOL:
        notes.append(
            f"values() and compute() disagree by {t.value_error:.3g} (relative); they must "
            "return the same values"
        )
    if t.non_smooth_rows:
        notes.append(
            f"{t.non_smooth_rows} of {t.rows} rows are non-smooth here (a kink: the one-sided "
            "differences disagree) and were not judged; check at another x as well"
        )
    return notes


def check_jacobians(
    problem: MotionProblem | Feature,
    x: ArrayLike | None = None,
    y: Mapping[str, ArrayLike] | None = None,
    *,
    prefix: ArrayLike | None = None,
    terms: Sequence[str] | None = None,
    tol: float = TOL,
    step: float = STEP,
    seed: int = 0,
    spread: float = 0.05,
    tau: float | None = None,
) -> JacobianCheck:
    """Compare every term's analytic Jacobian with central finite differences.

    Args:
        problem: the problem, or one feature (checked as the only term of a problem with
            ``T = 4`` (or ``len(x)``), ``k`` = its order, time step ``tau`` (default 0.1 s) and
            ``x0`` = the robot's home).
        x: ``(T, n)`` the trajectory to check at; default: the problem's initial trajectory
            plus Gaussian noise of ``spread`` [rad or m] (inside the joint limits), so that
            the configurations differ and the derivatives are general. Check at the points
            you care about too (a solution, a demonstration).
        y: the environment values the features read.
        prefix: ``(k, n)`` the configurations before ``x_1`` (default: the problem's).
        terms: names of the terms to report (default: all).
        tol: largest relative row error that passes (rounding gives ≈ 1e-9).
        step: finite-difference step, relative to ``max(1, |x|)``.
        seed: seed of the default trajectory's noise.
        spread: size of the default trajectory's noise.
        tau: a feature's time step; for a problem, its own.

    Returns:
        the :class:`JacobianCheck`: ``passed``, per term the errors and the worst entry,
        ``summary()`` and ``to_dict()``.

    Raises:
        InvalidInputError: ``x``, ``prefix`` of the wrong shape or not finite, unknown term
            names, bad ``tol``/``step``/``spread``/``seed``; a feature returning NaN or wrong
            shapes.
        MissingEnvironmentError: ``y`` lacks a value a feature reads.
    """
    start = time.perf_counter()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"seed must be an int ≥ 0, got {seed!r}")
    tol, step, spread = (_positive(v, what) for v, what in _settings(tol, step, spread))
    pb = _as_problem(problem, x, tau)
    xe, env = _inputs(pb, x, y, prefix, seed, spread)
    chosen = _chosen_terms(pb, terms)
    analytic, values = _analytic(pb, xe, env)
    center, fd, count = _differences(pb, xe, env, step)
    out = [_term_check(pb, i, analytic[i], fd[i], values[i], center[i], tol) for i in chosen]
    for j, i in enumerate(chosen):  # the feature's other promises (declarations, linear, ...)
        problems = tuple(contract_problems(pb, i, xe, env, step, tol))
        if problems:
            out[j] = replace(out[j], problems=problems, passed=False)
    return JacobianCheck(out, tol, step, count + 2, time.perf_counter() - start)


def _settings(tol: float, step: float, spread: float) -> list[tuple[float, str]]:
    return [(tol, "tol"), (step, "step"), (spread, "spread")]


def _positive(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"{what} must be a number > 0, got {value!r}")
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise InvalidInputError(f"{what} must be finite and > 0, got {value!r}")
    return v


def _as_problem(problem: object, x: ArrayLike | None, tau: float | None) -> MotionProblem:
    from .problem import MotionProblem

    if isinstance(problem, MotionProblem):
        if tau is not None:
            raise InvalidInputError("tau is for checking a feature; a problem has its own tau")
        return problem
    if not isinstance(problem, Feature):
        raise InvalidInputError(
            f"check_jacobians takes a MotionProblem or a Feature, got {type(problem).__name__}"
        )
    T = 4
    if x is not None:
        T = as_float_array(x, "x (a (T, n) trajectory)", (None, problem.robot.n)).shape[0]
        if T < 1:
            raise InvalidInputError("x (a (T, n) trajectory) must have at least one row")
    step = 0.1 if tau is None else _positive(tau, "tau")
    pb = MotionProblem(problem.robot, T=T, tau=step, order=problem.order, name=problem.name)
    pb.add_eq(problem, "all", name=problem.name)
    return pb


def _inputs(
    pb: MotionProblem,
    x: ArrayLike | None,
    y: Mapping[str, ArrayLike] | None,
    prefix: ArrayLike | None,
    seed: int,
    spread: float,
) -> tuple[Array, dict[str, Array]]:
    """The extended trajectory ``[prefix; x]`` and the checked environment."""
    k, n = pb.order, pb.n
    pre = pb.prefix if prefix is None else as_float_array(prefix, "prefix", (k, n))
    if x is None:
        rng = np.random.default_rng(seed)
        xa = pb.initial_trajectory() + spread * rng.standard_normal((pb.T, n))
        lo, hi = pb.robot.lower, pb.robot.upper
        margin = np.minimum(0.1 * (hi - lo), 0.05)  # perturbed steps stay inside
        xa = np.clip(xa, lo + margin, hi - margin)
    else:
        xa = pb.check_trajectory(x)
    return np.vstack([pre, xa]), pb.check_env(y)


def _chosen_terms(pb: MotionProblem, terms: Sequence[str] | None) -> list[int]:
    names = list(pb.term_names)
    if terms is None:
        if not names:
            raise InvalidInputError("the problem has no terms; add costs or constraints")
        return list(range(len(names)))
    chosen = [terms] if isinstance(terms, str) else list(terms)
    unknown = [t for t in chosen if t not in names]
    if unknown:
        raise InvalidInputError(f"no term(s) {unknown}; the terms are {names}")
    return [names.index(t) for t in dict.fromkeys(chosen)]


def _evaluate(pb: MotionProblem, xe: Array, env: dict[str, Array], jacobians: bool) -> Evaluation:
    k = pb.order
    pre = xe[:k] if k else None
    return pb.evaluate(xe[k:], env, env_checked=True, prefix=pre, jacobians=jacobians)


def _analytic(
    pb: MotionProblem, xe: Array, env: dict[str, Array]
) -> tuple[list[Array], list[Array]]:
    """Per term, its Jacobian ``(nt, dim, k + 1, n)`` (the window in the last ``o + 1``
    slots, zero before) and ``compute``'s values."""
    k, n = pb.order, pb.n
    ev = _evaluate(pb, xe, env, True)
    jacs, values = [], []
    for te in ev.terms:
        f = te.term.feature
        nt, dim = te.value.shape
        full = np.zeros((nt, dim, k + 1, n))
        full[:, :, k - f.order :] = te.blocks.jac.reshape(nt, dim, f.order + 1, n)
        jacs.append(full)
        values.append(te.value)
    return jacs, values


def _differences(
    pb: MotionProblem, xe: Array, env: dict[str, Array], step: float
) -> tuple[list[Array], list[Array], int]:
    """Per term, the values (values-only path) and ``(3, nt, dim, k + 1, n)`` central,
    forward and backward differences; and the number of evaluations."""

    def values(x: Array) -> list[Array]:
        return [te.value for te in _evaluate(pb, x, env, False).terms]

    center = values(xe)
    stride = pb.order + 1
    fd = strided_differences(values, xe, pb.layout().rows, stride, step, center)
    return center, fd, 2 * stride * pb.n


def _term_check(
    pb: MotionProblem,
    i: int,
    analytic: Array,
    fd: Array,
    values: Array,
    center: Array,
    tol: float,
) -> TermJacobianCheck:
    term: Term = pb.terms[i]
    nt, dim = values.shape
    width = analytic.shape[2] * analytic.shape[3]
    flat = [a.reshape(nt * dim, width) for a in (analytic, fd[0], fd[1], fd[2])]
    err = compare_rows(*flat)
    smooth = ~err.non_smooth
    rel = np.where(smooth, err.relative, 0.0)
    worst = None
    if smooth.any():
        r = int(rel.argmax())
        c = int(err.column[r])
        step, row = divmod(r, dim)
        offset, joint = divmod(c, pb.n)
        t = int(term.times[step])
        worst = WorstEntry(
            t,
            row,
            t - pb.order + offset,
            pb.robot.joint_names[joint],
            float(flat[0][r, c]),
            float(flat[1][r, c]),
            float(rel[r]),
        )
    scale = max(float(np.abs(values).max(initial=0.0)), np.finfo(float).tiny)
    value_error = float(np.abs(values - center).max(initial=0.0)) / scale
    max_rel = float(rel.max(initial=0.0))
    return TermJacobianCheck(
        term=term.name,
        kind=term.kind,
        feature=type(term.feature).__name__,
        rows=nt * dim,
        max_abs_error=float(np.where(smooth, err.absolute, 0.0).max(initial=0.0)),
        max_rel_error=max_rel,
        non_smooth_rows=int(err.non_smooth.sum()),
        value_error=value_error,
        passed=bool(max_rel <= tol and value_error <= VALUE_TOL),
        worst=worst,
    )
