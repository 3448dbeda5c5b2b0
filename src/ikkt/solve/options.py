"""Settings of :func:`ikkt.optimize`, grouped into small frozen dataclasses.

Every field is validated when the object is created, so a bad value fails where it is written,
with the field's name in the message. Change a setting with :func:`dataclasses.replace` or build
the group you need::

    OptimizerOptions(termination=Termination(tol_stationarity=1e-10, tol_violation=1e-10))
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, fields

from ..checks import check_fields
from ..errors import InvalidInputError

#: the smallest ``tol_violation`` and ``tol_stationarity``: double precision's machine epsilon.
#: A violation of an O(1) feature (m, rad) and a relative KKT residual are rounded at this
#: level, so a smaller tolerance cannot be met (``violation=1e-300`` reported a feasible motion
#: as infeasible at a violation of 1.1e-16)
MIN_TOLERANCE = sys.float_info.epsilon


@dataclass(frozen=True)
class Termination:
    """When the solver stops.

    Attributes:
        max_iterations: total Gauss–Newton steps (linear solves) over all outer iterations.
        max_outer: Augmented Lagrangian multiplier updates.
        max_inner: Gauss–Newton steps per outer iteration.
        tol_violation: feasibility tolerance on ``max(|h|, max(g, 0))`` [the features' units],
            at least :data:`MIN_TOLERANCE`.
        tol_stationarity: tolerance on the relative KKT residual
            (:attr:`ikkt.Solution.kkt_residual_rel`), for the final inner solves and at the end;
            at least :data:`MIN_TOLERANCE`.
        acceptable_stationarity: when the KKT residual stalls above ``tol_stationarity`` (the
            floating-point floor of long, finely discretised horizons is ~1e-7) but below this,
            the solution is reported converged, with the reason saying so.
        inner_tol_max: the inner solves stop at relative stationarity
            ``max(tol_stationarity, min(inner_tol_max, violation))``: loose while the
            constraints are far from satisfied, tight at the end.
        tol_step: stop an inner solve when ``‖Δx‖∞`` falls below this [rad].
        stall_outer: stop when, while feasible, this many multiplier updates in a row did not
            improve the best KKT residual.
    """

    max_iterations: int = 2000
    max_outer: int = 60
    max_inner: int = 200
    tol_violation: float = 1e-6
    tol_stationarity: float = 1e-7
    acceptable_stationarity: float = 1e-6
    inner_tol_max: float = 1e-2
    tol_step: float = 1e-12
    stall_outer: int = 4

    def __post_init__(self) -> None:
        check_fields(
            self,
            counts=("max_iterations", "max_outer", "max_inner", "stall_outer"),
            positive=(
                "tol_violation",
                "tol_stationarity",
                "acceptable_stationarity",
                "inner_tol_max",
                "tol_step",
            ),
        )
        for name in ("tol_violation", "tol_stationarity"):
            if getattr(self, name) < MIN_TOLERANCE:
                raise InvalidInputError(
                    f"Termination.{name} must be ≥ {MIN_TOLERANCE:.3g} (double precision's "
                    f"machine epsilon: values and residuals are rounded at that level, so a "
                    f"smaller tolerance cannot be met), got {getattr(self, name)!r}"
                )
        if self.acceptable_stationarity < self.tol_stationarity:
            raise InvalidInputError(
                "Termination.acceptable_stationarity must be ≥ tol_stationarity, got "
                f"{self.acceptable_stationarity!r} < {self.tol_stationarity!r}"
            )


@dataclass(frozen=True)
class Penalty:
    """Augmented Lagrangian penalties ``μ`` (inequalities) and ``ν`` (equalities).

    ``init`` and ``max`` are relative: multiples of the problem's penalty scale ``s``, the
    mean Gauss–Newton curvature of the cost per unit of constraint curvature at the initial
    trajectory (:func:`ikkt.solve.penalty_scale`; 1 without cost or constraints). Scaling the
    cost therefore scales the penalties, and the solver's iterates (and its answer) do not
    depend on the cost scale.

    Attributes:
        init: initial penalties ``μ = ν = init·s``.
        growth: factor on the penalties when the violation shrank by less than
            ``shrink_ratio`` in one outer iteration (> 1).
        shrink_ratio: required violation decrease per outer iteration, in (0, 1).
        max: penalties stop growing at ``max·s``; a solve that still violates constraints
            then stops, reported as locally infeasible (:attr:`Solution.reason` starts with
            ``"infeasible"``: no feasible point found from this start).
    """

    init: float = 3e-3
    growth: float = 10.0
    shrink_ratio: float = 0.25
    max: float = 1e8

    def __post_init__(self) -> None:
        check_fields(self, positive=("init", "growth", "shrink_ratio", "max"))
        if self.growth <= 1:
            raise InvalidInputError(f"Penalty.growth must be > 1, got {self.growth!r}")
        if not self.shrink_ratio < 1:
            raise InvalidInputError(f"Penalty.shrink_ratio must be < 1, got {self.shrink_ratio!r}")
        if self.max < self.init:
            raise InvalidInputError(
                f"Penalty.max must be ≥ Penalty.init, got {self.max!r} < {self.init!r}"
            )


@dataclass(frozen=True)
class Damping:
    """Levenberg–Marquardt damping, relative to the mean of diag(H).

    Attributes:
        init: initial relative damping.
        min: smallest relative damping.
        max: largest relative damping; a step that fails at this damping ends the inner solve.
    """

    init: float = 1e-8
    min: float = 1e-12
    max: float = 1e6

    def __post_init__(self) -> None:
        check_fields(self, positive=("init", "min", "max"))
        if not self.min <= self.init <= self.max:
            raise InvalidInputError(
                f"Damping needs min ≤ init ≤ max, got {self.min!r}, {self.init!r}, {self.max!r}"
            )


@dataclass(frozen=True)
class LineSearch:
    """Backtracking line search and extrapolation.

    Attributes:
        armijo: sufficient-decrease constant, in (0, 1).
        max_backtracks: step halvings before the damping is increased.
        max_extrapolation: after an accepted full step, the step length of the minimum of the
            parabola through ``F(0)``, ``F'(0)``, ``F(1)`` is tried when it exceeds 1.5, up to
            this (1 disables it). Recovers the slow linear convergence of Gauss–Newton where
            the ignored constraint curvature makes full steps too short.
        cap_at_release: the extrapolation stops at the length at which the first inequality
            row active at the full step would become inactive (its shifted residual linear in
            the step length): an extrapolated step that carries contact points off an obstacle
            leaves the next Gauss–Newton model without them, and its full step drives them
            back in. Off by default: it changes the iterates (not the solutions) for better
            or worse by problem. The reaching problem from rest takes 41 instead of 50
            iterations at T = 400, but from an interpolated start 69 instead of 53 (205
            instead of 129 at T = 800).
    """

    armijo: float = 1e-4
    max_backtracks: int = 30
    max_extrapolation: float = 20.0
    cap_at_release: bool = False

    def __post_init__(self) -> None:
        check_fields(self, positive=("armijo", "max_extrapolation"), counts=("max_backtracks",))
        if not isinstance(self.cap_at_release, bool):
            raise InvalidInputError(
                f"LineSearch.cap_at_release must be True or False, got {self.cap_at_release!r}"
            )
        if not self.armijo < 1:
            raise InvalidInputError(f"LineSearch.armijo must be < 1, got {self.armijo!r}")
        if self.max_extrapolation < 1:
            raise InvalidInputError(
                f"LineSearch.max_extrapolation must be ≥ 1, got {self.max_extrapolation!r}"
            )


@dataclass(frozen=True)
class Endgame:
    """The constrained endgame: SQP steps on the active rows after the multiplier updates.

    Once an outer iteration has brought ``x`` near a solution, each step solves the
    equality-constrained Gauss–Newton problem on the active constraint rows exactly (banded
    factor of the Lagrangian curvature plus a Schur complement of the active rows), with the
    multiplier-weighted constraint curvature of the features that provide it
    (:meth:`ikkt.features.Feature.curvature`); the multipliers come out of the step. A step is
    kept when it lowers ``max(violation/tol_violation, KKT/tol_stationarity)`` (KKT with
    least-squares multipliers) within ``patience`` steps; otherwise the solver returns to
    the best point and the Augmented Lagrangian loop continues from it. Without active rows
    the endgame runs only after an inner solve that used all ``max_inner`` steps at a feasible
    point: its steps are then Newton steps on the costs (Gauss–Newton crawls where the costs
    keep large residuals, e.g. a target out of reach).

    Attributes:
        enabled: try the endgame after every multiplier update.
        max_rows: no endgame with more active rows than this (its Schur complement is dense).
        patience: steps in a row that may fail to lower the KKT error.
        stall_step: while feasible with stationarity ≤ ``acceptable_stationarity``, steps this
            small [rad or m] that no longer lower the error mean the floating-point floor:
            the solution is reported converged, with the reason saying so.
        retry_shrink: after a failed attempt, the next one waits until the violation is below
            this fraction of the violation at the failure, in (0, 1].
    """

    enabled: bool = True
    max_rows: int = 64
    patience: int = 3
    stall_step: float = 1e-9
    retry_shrink: float = 0.1

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise InvalidInputError(f"Endgame.enabled must be True or False, got {self.enabled!r}")
        check_fields(self, counts=("max_rows", "patience"), positive=("stall_step", "retry_shrink"))
        if self.retry_shrink > 1:
            raise InvalidInputError(f"Endgame.retry_shrink must be ≤ 1, got {self.retry_shrink!r}")


@dataclass(frozen=True)
class OptimizerOptions:
    """Settings of :func:`ikkt.optimize`.

    Attributes:
        termination: tolerances and iteration limits (:class:`Termination`).
        penalty: Augmented Lagrangian penalties (:class:`Penalty`).
        damping: Levenberg–Marquardt damping (:class:`Damping`).
        line_search: line search and extrapolation (:class:`LineSearch`).
        endgame: the constrained endgame (:class:`Endgame`).
        active_tol: an inequality row with ``g ≥ −active_tol`` or ``λ > 0`` is reported active
            [the feature's unit].
    """

    termination: Termination = field(default_factory=Termination)
    penalty: Penalty = field(default_factory=Penalty)
    damping: Damping = field(default_factory=Damping)
    line_search: LineSearch = field(default_factory=LineSearch)
    endgame: Endgame = field(default_factory=Endgame)
    active_tol: float = 1e-6

    def __post_init__(self) -> None:
        for f in fields(self):
            want = {
                "termination": Termination,
                "penalty": Penalty,
                "damping": Damping,
                "line_search": LineSearch,
                "endgame": Endgame,
            }.get(f.name)
            if want is not None and not isinstance(getattr(self, f.name), want):
                raise InvalidInputError(
                    f"OptimizerOptions.{f.name} must be a {want.__name__}, "
                    f"got {type(getattr(self, f.name)).__name__}"
                )
        check_fields(self, positive=("active_tol",))

    @classmethod
    def with_tolerances(cls, violation: float, stationarity: float) -> OptimizerOptions:
        """Default options with the feasibility and relative-stationarity tolerances set.

        Raises:
            InvalidInputError: a tolerance ≤ 0 or below :data:`MIN_TOLERANCE` (named as the
                :class:`Termination` field it sets).
        """
        return cls(
            termination=Termination(
                tol_violation=violation,
                tol_stationarity=stationarity,
                acceptable_stationarity=max(stationarity, Termination.acceptable_stationarity),
            )
        )
