"""The solution of the forward problem: trajectory, multipliers and convergence facts."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..checks import did_you_mean
from ..errors import UnknownNameError
from ..evaluation import Evaluation
from ..features.custom import CustomFeature
from ..scaling import solution_notes
from .gauss_newton import SolverState
from .start import StartViolation, start_notes, violations_before_start

if TYPE_CHECKING:
    from ..problem import MotionProblem

Array = NDArray[np.float64]
V = TypeVar("V")


class ByTerm(dict[str, V]):
    """A dict by term name (:attr:`Solution.multipliers`, ...) whose missing name raises
    :class:`~ikkt.errors.UnknownNameError` (a ``KeyError``) naming the close matches and every
    term it has, instead of a bare ``KeyError``.

    Args:
        items: the entries.
        what: the attribute's name, for the message.
        kinds: the kind of every term of the problem, by name: a term of another kind
            than those held is named as one (``active`` holds inequality terms only).
    """

    def __init__(
        self,
        items: Iterable[tuple[str, V]] = (),
        what: str = "terms",
        kinds: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(items)
        self.what = what
        self.kinds = dict(kinds or {})

    def __missing__(self, key: str) -> V:
        kind = self.kinds.get(key) if isinstance(key, str) else None
        if kind is not None:
            why = f": {key!r} is {_KIND_WORDS.get(kind, f'a {kind} term')}"
            if self.what == "active" and kind == "eq":
                why += " (every row of an equality term is active)"
        else:
            why = did_you_mean(str(key), self)
        raise UnknownNameError(
            f"Solution.{self.what} has no term {key!r}{why}; its terms: {', '.join(self) or 'none'}"
        )


#: how a term's kind is said in :class:`ByTerm`'s message
_KIND_WORDS = {"cost": "a cost term", "eq": "an equality term", "ineq": "an inequality term"}


@dataclass
class Solution:
    """Result of :func:`optimize`.

    The dicts by term name (``multipliers``, ``active``, ``constraint_values``,
    ``cost_terms``, ``violations``) raise :class:`~ikkt.errors.UnknownNameError` (a
    ``KeyError``) listing their terms for a name they do not have (:class:`ByTerm`).

    Attributes:
        x: ``(T, n)`` optimised configurations ``x_1..x_T``.
        prefix: ``(k, n)`` the fixed configurations before ``x_1``.
        theta: the cost parameters used, by name.
        multipliers: per constraint term, ``(nt, dim)`` Lagrange multipliers (inequalities ≥ 0).
        active: per inequality term, ``(nt, dim)`` True where the row is active.
        constraint_values: per constraint term, ``(nt, dim)`` values ``h`` or ``g`` at ``x``.
        cost: total cost ``Σ w φ²``.
        cost_terms: cost per cost term.
        max_violation: ``max(|h|, max(g, 0))`` over all constraint rows.
        violations: maximum violation per constraint term.
        kkt_residual: ``‖∇f + J_hᵀκ + J_gᵀλ‖∞``.
        kkt_residual_rel: that divided by the largest of ``‖∇f‖∞`` and the per-term gradients
            (``‖2J_tᵀW_tφ_t‖∞`` of each cost term, ``‖J_tᵀλ_t‖∞`` of each constraint term).
        cost_gradient_norm: ``‖∇f‖∞``.
        iterations: Gauss–Newton steps taken.
        outer_iterations: multiplier updates taken.
        converged: feasibility and stationarity tolerances both met.
        reason: why the solver stopped, naming violated terms when infeasible; starting with
            ``"infeasible"`` when the penalties reached their cap with constraints violated
            (locally infeasible: no feasible point found from this start, which does not
            prove that none exists; the reason says what to try).
        seconds: wall time.
        notes: warnings about the result: a start that violates a constraint imposed from
            ``t = 1`` (:mod:`ikkt.solve.start`), soft targets missed by far, a cost dominated
            by one term (:func:`ikkt.scaling.solution_notes`).
        start_violations: the constraint terms the start violates
            (:func:`ikkt.solve.start_violations`), worst first; empty when it violates none.
        robot: the :attr:`~ikkt.Robot.identity` of the robot the problem moves (name, joints,
            model hash), so :meth:`ikkt.Demonstration.from_solution` can refuse the solution
            of another robot's problem; empty when unknown.
    """

    x: Array
    prefix: Array
    theta: dict[str, float]
    multipliers: dict[str, Array]
    active: dict[str, NDArray[np.bool_]]
    constraint_values: dict[str, Array]
    cost: float
    cost_terms: dict[str, float]
    max_violation: float
    violations: dict[str, float]
    kkt_residual: float
    kkt_residual_rel: float
    cost_gradient_norm: float
    iterations: int
    outer_iterations: int
    converged: bool
    reason: str
    seconds: float
    history: list[dict[str, float]] = field(default_factory=list, repr=False)
    notes: list[str] = field(default_factory=list)
    start_violations: list[StartViolation] = field(default_factory=list)
    robot: dict[str, object] = field(default_factory=dict)

    def summary(self) -> str:
        """A few human-readable lines."""
        state = "converged" if self.converged else "NOT converged"
        lines = [
            f"{state}: {self.reason}",
            f"  cost {self.cost:.6g}, max violation {self.max_violation:.2e}, "
            f"KKT residual {self.kkt_residual:.2e} (relative {self.kkt_residual_rel:.2e})",
            f"  {self.iterations} Gauss-Newton iterations, {self.outer_iterations} multiplier "
            f"updates, {self.seconds:.3f} s",
        ]
        n_act = sum(int(a.sum()) for a in self.active.values())
        if self.active:
            per = ", ".join(f"{n} {int(a.sum())}" for n, a in self.active.items() if a.any())
            lines.append(f"  active inequality rows: {n_act}" + (f" ({per})" if per else ""))
        lines += [f"  note: {note}" for note in self.notes]
        return "\n".join(lines)


#: the reason (its first word) when the penalties reached their cap with constraints violated:
#: kept for programs; the full reason says it is a local dead end (:func:`_locally_infeasible`)
INFEASIBLE = "infeasible"


def _locally_infeasible(names: str) -> str:
    """The reason of an :data:`INFEASIBLE` stop, with the violated terms ``names``: what is
    known (no feasible point found from this start), not more (none exists)."""
    return (
        f"{INFEASIBLE}: no feasible point found (locally infeasible: the penalties reached "
        f"their cap with violated constraint terms: {names}); the problem may still have "
        "feasible points elsewhere: try another start (init), or lower the weights of the "
        "costs that push against the constraints"
    )


def _own_jacobians_note(problem: MotionProblem) -> str:
    """For a solve that stopped short: the terms whose Jacobian is the user's own (a
    :class:`~ikkt.features.CustomFeature`'s ``jacobian``), which a wrong sign or entry makes
    stop as an infeasible or unconverged problem would; else ``""``."""
    own = [
        t.name
        for t in problem.terms
        if isinstance(t.feature, CustomFeature) and t.feature.jacobian_fn is not None
    ]
    if not own:
        return ""
    return (
        f"; term(s) {', '.join(own)} have your own Jacobian, and a wrong one also stops the "
        "solver: check them with ikkt.check_jacobians(problem, x, y)"
    )


def make_solution(
    state: SolverState,
    ev: Evaluation,
    outer: int,
    converged: bool,
    reason: str,
    seconds: float,
) -> Solution:
    """The :class:`Solution` at the last evaluation; an unconverged reason names the cause."""
    problem, opt = state.problem, state.options
    per = ev.violations()
    viol = max(per.values(), default=0.0)
    st = ev.stationarity(state.theta, state.multipliers)
    cost_terms = ev.cost_terms(state.theta)
    if not converged:
        bad = sorted(
            ((v, n) for n, v in per.items() if v > opt.termination.tol_violation), reverse=True
        )
        if bad:
            names = ", ".join(f"{n} (violation {v:.2e})" for v, n in bad[:5])
            if reason == INFEASIBLE:
                reason = _locally_infeasible(names)
            else:
                reason = f"{reason}; violated constraint terms: {names}"
        else:
            reason = (
                f"{reason}; feasible but KKT residual {st.relative:.2e} > "
                f"{opt.termination.tol_stationarity:.1e}"
            )
        reason += _own_jacobians_note(problem)
    mult = state.multipliers
    at_start = violations_before_start(problem, state.env, opt.termination.tol_violation)
    theta = dict(zip(problem.parameters, map(float, state.theta), strict=True))
    active = {
        te.term.name: (state.lam[te.term.name] > 0) | (te.value >= -opt.active_tol)
        for te in ev.of_kind("ineq")
    }
    kinds = {t.name: t.kind for t in problem.terms}
    return Solution(
        x=ev.x.copy(),
        prefix=ev.prefix.copy(),
        theta=theta,
        multipliers=ByTerm(
            ((t.name, mult[t.name]) for t in problem.terms if t.kind != "cost"),
            "multipliers",
            kinds,
        ),
        active=ByTerm(active.items(), "active", kinds),
        constraint_values=ByTerm(
            ((te.term.name, te.value.copy()) for te in ev.terms if te.term.kind != "cost"),
            "constraint_values",
            kinds,
        ),
        cost=float(sum(cost_terms.values())),
        cost_terms=ByTerm(cost_terms.items(), "cost_terms", kinds),
        max_violation=viol,
        violations=ByTerm(per.items(), "violations", kinds),
        kkt_residual=st.residual,
        kkt_residual_rel=st.relative,
        cost_gradient_norm=st.cost_gradient,
        iterations=state.iterations,
        outer_iterations=outer,
        converged=converged,
        reason=reason,
        seconds=seconds,
        history=state.history,
        notes=start_notes(problem, at_start, ev.x) + solution_notes(ev, theta),
        start_violations=at_start,
        robot=problem.robot.identity,
    )
