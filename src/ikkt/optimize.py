"""Augmented Lagrangian + damped Gauss–Newton on the banded system (the forward problem).

For fixed multipliers ``λ`` (inequalities), ``κ`` (equalities) and penalties ``μ``, ``ν`` the
inner objective is (Powell–Hestenes–Rockafellar form, C¹ in ``x``)::

    F(x) = Σ w φ² + Σ_ineq μ·max(0, g + λ/(2μ))² + Σ_eq ν·(h + κ/(2ν))²  (+ const)

a sum of squares that damped Gauss–Newton minimises with a banded Cholesky solve per step and a
backtracking line search. The outer loop updates ``λ ← max(λ + 2μg, 0)``, ``κ ← κ + 2νh``, and
raises the penalties when the violation does not shrink. At the new multipliers, the gradient of
the Lagrangian ``∇f + J_gᵀλ + J_hᵀκ`` equals ``∇F``, so the inner tolerance is the KKT tolerance.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validate import as_float_array
from .banded import NotPositiveDefiniteError, cholesky_banded_lower, solve_banded_cholesky
from .errors import InvalidInputError
from .problem import Evaluation, MotionProblem

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


@dataclass
class OptimizerOptions:
    """Settings of :func:`optimize`.

    Attributes:
        max_iterations: total Gauss–Newton steps (linear solves) over all outer iterations.
        max_outer: Augmented Lagrangian multiplier updates.
        max_inner: Gauss–Newton steps per outer iteration.
        tol_violation: feasibility tolerance on ``max(|h|, max(g, 0))``.
        tol_stationarity: tolerance on the relative KKT residual (see
            :attr:`Solution.kkt_residual_rel`), for the final inner solves and at the end.
        inner_tol_max: the inner solves stop at relative stationarity
            ``max(tol_stationarity, min(inner_tol_max, violation))``: loose while the
            constraints are far from satisfied, tight at the end.
        tol_step: stop an inner solve when ``‖Δx‖∞`` falls below this [rad].
        penalty_init: initial penalties ``μ = ν``.
        penalty_growth: factor on the penalties when the violation shrank by less than
            ``penalty_shrink_ratio``.
        penalty_shrink_ratio: required violation decrease per outer iteration.
        penalty_max: penalties stop growing here; a problem still infeasible then is reported so.
        damping_init: initial Levenberg–Marquardt damping relative to the mean of diag(H).
        damping_min, damping_max: bounds of the relative damping.
        armijo: sufficient-decrease constant of the line search.
        max_backtracks: line-search halvings before the damping is increased.
        active_tol: an inequality row with ``g ≥ −active_tol`` or ``λ > 0`` is reported active.
        acceptable_stationarity: when the KKT residual stalls above ``tol_stationarity`` (the
            floating-point floor of long, finely discretised horizons is ~1e-7) but below this,
            the solution is reported converged, with the reason saying so.
        max_extrapolation: after an accepted full step, the step length of the minimum of the
            parabola through ``F(0)``, ``F'(0)``, ``F(1)`` is tried when it exceeds 1.5, up to
            this (1 disables it). Recovers the slow linear convergence of Gauss–Newton where
            the ignored constraint curvature makes full steps too short.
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
    penalty_init: float = 10.0
    penalty_growth: float = 10.0
    penalty_shrink_ratio: float = 0.25
    penalty_max: float = 1e10
    damping_init: float = 1e-8
    damping_min: float = 1e-12
    damping_max: float = 1e6
    armijo: float = 1e-4
    max_backtracks: int = 30
    active_tol: float = 1e-6
    stall_outer: int = 4
    max_extrapolation: float = 20.0

    def validate(self) -> None:
        for name in ("max_iterations", "max_outer", "max_inner", "max_backtracks"):
            if int(getattr(self, name)) < 1:
                raise InvalidInputError(f"OptimizerOptions.{name} must be ≥ 1")
        for name in (
            "tol_violation",
            "tol_stationarity",
            "penalty_init",
            "penalty_growth",
            "penalty_max",
            "damping_init",
            "damping_min",
            "damping_max",
        ):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise InvalidInputError(f"OptimizerOptions.{name} must be finite and > 0, got {v}")


@dataclass
class Solution:
    """Result of :func:`optimize`.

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
        reason: why the solver stopped, naming violated terms when infeasible.
        seconds: wall time.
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
            lines.append(f"  active inequality rows: {n_act}")
        return "\n".join(lines)


class _State:
    """Residuals, weights and derived quantities of the inner objective at one point."""

    def __init__(
        self,
        ev: Evaluation,
        w_cost: list[Array],
        lam: dict[str, Array],
        kap: dict[str, Array],
        mu: float,
        nu: float,
    ) -> None:
        self.ev = ev
        res: list[Array] = []
        wts: list[Array] = []
        ci = 0
        F = 0.0
        for te in ev.terms:
            t = te.term
            if t.kind == "cost":
                r = te.value
                w = w_cost[ci]
                ci += 1
            elif t.kind == "ineq":
                r = np.maximum(te.value + lam[t.name] / (2 * mu), 0.0)
                w = np.where(r > 0, mu, 0.0)
            else:
                r = te.value + kap[t.name] / (2 * nu)
                w = np.full_like(r, nu)
            res.append(r)
            wts.append(w)
            F += float(np.sum(w * r * r))
        self.res = res
        self.wts = wts
        self.F = F

    def gradient(self, size: int, first: int) -> tuple[Array, float]:
        """``∇F`` over the free variables and the largest per-term gradient ``‖·‖∞``."""
        g = np.zeros(size)
        largest = 0.0
        for te, r, w in zip(self.ev.terms, self.res, self.wts, strict=True):
            gt = te.blocks.rmatvec(2.0 * w * r, size)
            largest = max(largest, float(np.max(np.abs(gt[first:]), initial=0.0)))
            g += gt
        return g[first:], largest


def _cost_weights(problem: MotionProblem, theta_vec: Array) -> list[Array]:
    w = np.asarray(problem.layout().A @ theta_vec)
    out, off = [], 0
    for t in problem.terms:
        if t.kind == "cost":
            out.append(w[off : off + t.rows].reshape(t.times.size, t.feature.dim))
            off += t.rows
    return out


def optimize(
    problem: MotionProblem,
    theta: ArrayLike | Mapping[str, float] | None = None,
    y: Mapping[str, ArrayLike] | None = None,
    init: ArrayLike | None = None,
    options: OptimizerOptions | None = None,
    multipliers: Mapping[str, ArrayLike] | None = None,
) -> Solution:
    """Solve the constrained trajectory optimization problem.

    Args:
        problem: the problem.
        theta: cost parameters (mapping by name, or ``(p,)`` in ``problem.parameters`` order);
            default all ones.
        y: environment values by name.
        init: ``(T, n)`` initial trajectory (warm start); default ``x0`` repeated.
        options: solver settings.
        multipliers: initial multipliers by constraint term name (e.g. a previous
            ``Solution.multipliers``, to warm-start both primal and dual); default zeros.

    Returns:
        A :class:`Solution`. An infeasible or unconverged problem is reported with
        ``converged=False`` and a reason, not an exception.

    Raises:
        InvalidInputError, UnknownParameterError, MissingEnvironmentError: bad inputs.
    """
    t_start = time.perf_counter()
    opt = options or OptimizerOptions()
    opt.validate()
    theta_vec = problem.theta_vector(theta)
    env = problem.check_env(y)
    x = problem.initial_trajectory() if init is None else problem.check_trajectory(init, "init")
    lay = problem.layout()
    k, n = problem.order, problem.n
    size, first = problem.extended_size, k * n
    w_cost = _cost_weights(problem, theta_vec)
    cons = [t for t in problem.terms if t.kind != "cost"]
    lam = {t.name: np.zeros((t.times.size, t.feature.dim)) for t in cons if t.kind == "ineq"}
    kap = {t.name: np.zeros((t.times.size, t.feature.dim)) for t in cons if t.kind == "eq"}
    ev = problem.evaluate(x, env, env_checked=True)
    for tname, val in (multipliers or {}).items():
        store = lam if tname in lam else kap if tname in kap else None
        if store is None:
            raise InvalidInputError(
                f"multipliers given for {tname!r}, which is not a constraint term of the problem"
            )
        arr = as_float_array(val, f"multipliers[{tname!r}]", store[tname].shape)
        store[tname] = np.maximum(arr, 0.0) if store is lam else arr
    mu = nu = opt.penalty_init
    mu_max = opt.penalty_max
    damping = opt.damping_init
    iters = 0
    history: list[dict[str, float]] = []

    prev_viol = _violation(ev)[0]
    feasible_kkt: list[float] = []
    converged = False
    reason = "iteration limit reached"
    outer = 0
    for outer in range(1, opt.max_outer + 1):
        state = _State(ev, w_cost, lam, kap, mu, nu)
        # inexact inner solves while far from feasible (tightened as the violation shrinks)
        inner_tol = max(opt.tol_stationarity, min(opt.inner_tol_max, prev_viol))
        # ---------------- inner loop: damped Gauss–Newton on F
        for _ in range(opt.max_inner):
            grad, scale = state.gradient(size, first)
            gnorm = float(np.max(np.abs(grad), initial=0.0))
            if gnorm <= inner_tol * max(scale, gnorm) or gnorm == 0.0:
                break
            if iters >= opt.max_iterations:
                break
            ab = lay.accumulator.assemble(
                [te.blocks for te in state.ev.terms], [2.0 * w for w in state.wts]
            )[:, first:]
            diag_mean = float(np.mean(ab[0])) if ab.shape[1] else 1.0
            step_ok = False
            while True:
                abd = ab.copy()
                abd[0] += damping * max(diag_mean, 1e-12) + 1e-14
                try:
                    fac = cholesky_banded_lower(abd)
                except NotPositiveDefiniteError:
                    damping = min(damping * 100, opt.damping_max)
                    if damping >= opt.damping_max:
                        break
                    continue
                dx = -solve_banded_cholesky(fac, grad)
                iters += 1
                slope = float(grad @ dx)
                alpha = 1.0
                for _bt in range(opt.max_backtracks):
                    x_try = state.ev.x + alpha * dx.reshape(problem.T, n)
                    ev_try = problem.evaluate(x_try, env, env_checked=True)
                    st_try = _State(ev_try, w_cost, lam, kap, mu, nu)
                    if st_try.F <= state.F + opt.armijo * alpha * slope:
                        step_ok = True
                        break
                    if alpha == 1.0 and -slope <= 1e-12 * max(abs(state.F), 1e-300):
                        # predicted decrease below the precision of F: judge by the gradient
                        g_try, _ = st_try.gradient(size, first)
                        if np.max(np.abs(g_try), initial=0.0) < gnorm:
                            step_ok = True
                            break
                    alpha *= 0.5
                if step_ok and alpha == 1.0 and opt.max_extrapolation > 1.0:
                    # Gauss–Newton ignores the multiplier-weighted constraint curvature; where
                    # that makes it overestimate the curvature, full steps shrink geometrically
                    # along one direction. The parabola through F(0), F'(0), F(1) then has its
                    # minimum beyond 1: try it (one evaluation) and keep it if it is better.
                    curv = st_try.F - state.F - slope
                    if curv > 0:
                        a_star = min(-slope / (2.0 * curv), opt.max_extrapolation)
                        if a_star > 1.5:
                            x_ext = state.ev.x + a_star * dx.reshape(problem.T, n)
                            ev_ext = problem.evaluate(x_ext, env, env_checked=True)
                            st_ext = _State(ev_ext, w_cost, lam, kap, mu, nu)
                            if st_ext.F < st_try.F:
                                st_try, alpha = st_ext, a_star
                if step_ok:
                    damping = (
                        max(damping / 3.0, opt.damping_min)
                        if alpha >= 1.0
                        else min(damping * 3.0, opt.damping_max)
                    )
                    break
                damping = min(damping * 10.0, opt.damping_max)
                if damping >= opt.damping_max or iters >= opt.max_iterations:
                    break
            if not step_ok:
                log.debug("inner: no acceptable step (|g| %.3e, F %.17g)", gnorm, state.F)
                break
            log.debug(
                "inner: |g| %.3e rel %.3e alpha %.3g F %.17g -> %.17g",
                gnorm,
                gnorm / max(scale, 1e-300),
                alpha,
                state.F,
                st_try.F,
            )
            step = float(np.max(np.abs(alpha * dx)))
            state = st_try
            if step <= opt.tol_step:
                break
        ev = state.ev
        # ---------------- multiplier update
        viol, _ = _violation(ev)
        for te in ev.of_kind("ineq"):
            lam[te.term.name] = np.maximum(lam[te.term.name] + 2 * mu * te.value, 0.0)
        for te in ev.of_kind("eq"):
            kap[te.term.name] = kap[te.term.name] + 2 * nu * te.value
        kkt_abs, kkt_rel, _ = _kkt(ev, w_cost, lam, kap, size, first)
        history.append(
            {
                "outer": outer,
                "iterations": iters,
                "violation": viol,
                "kkt_rel": kkt_rel,
                "penalty": mu,
                "cost": ev.cost(theta_vec),
            }
        )
        log.debug("outer %d: viol %.3e kkt %.3e mu %.1e iters %d", outer, viol, kkt_rel, mu, iters)
        if viol <= opt.tol_violation and kkt_rel <= opt.tol_stationarity:
            converged = True
            reason = "feasible and stationary"
            break
        if viol <= opt.tol_violation:
            feasible_kkt.append(kkt_rel)
            recent, before = feasible_kkt[-opt.stall_outer :], feasible_kkt[: -opt.stall_outer]
            if before and min(recent) >= min(before):
                best = min(feasible_kkt)
                if best <= opt.acceptable_stationarity:
                    converged = True
                    reason = (
                        f"feasible; stationarity {best:.1e} stalled at the floating-point "
                        "limit (below acceptable_stationarity)"
                    )
                else:
                    reason = (
                        f"stalled: KKT residual stays at {kkt_rel:.2e}; loosen "
                        "tol_stationarity or rescale the problem"
                    )
                break
        if iters >= opt.max_iterations:
            reason = "iteration limit reached"
            break
        if viol > opt.tol_violation and viol > opt.penalty_shrink_ratio * prev_viol:
            if mu >= mu_max:
                reason = "infeasible"
                break
            mu = min(mu * opt.penalty_growth, mu_max)
            nu = min(nu * opt.penalty_growth, mu_max)
        prev_viol = viol
    else:
        reason = "outer iteration limit reached"
    return _make_solution(
        problem,
        ev,
        theta_vec,
        w_cost,
        lam,
        kap,
        size,
        first,
        iters,
        outer,
        converged,
        reason,
        opt,
        time.perf_counter() - t_start,
        history,
    )


def optimize_multistart(
    problem: MotionProblem,
    theta: ArrayLike | Mapping[str, float] | None,
    y: Mapping[str, ArrayLike] | None,
    inits: Sequence[ArrayLike | None],
    options: OptimizerOptions | None = None,
    max_violation: float | None = None,
) -> Solution:
    """The lowest-cost solution over several starts (a problem with several local minima).

    Solutions that converged (and, if given, violate no constraint by more than
    ``max_violation``) are preferred; if none did, the lowest-cost run is returned as it is.
    Fixed starts make the result a function of ``theta`` and ``y`` only, the same for
    generating demonstrations and for reproducing them.

    Args:
        problem, theta, y, options: as for :func:`optimize`.
        inits: initial trajectories; ``None`` is the default start (``x0`` repeated).
        max_violation: extra acceptance bound on :attr:`Solution.max_violation`.
    """
    if not inits:
        raise InvalidInputError("optimize_multistart needs at least one start")
    runs = [optimize(problem, theta, y, init=init, options=options) for init in inits]
    good = [
        r
        for r in runs
        if r.converged and (max_violation is None or r.max_violation <= max_violation)
    ]
    return min(good or runs, key=lambda r: r.cost)


def _violation(ev: Evaluation) -> tuple[float, dict[str, float]]:
    per: dict[str, float] = {}
    for te in ev.terms:
        if te.term.kind == "eq":
            per[te.term.name] = float(np.max(np.abs(te.value)))
        elif te.term.kind == "ineq":
            per[te.term.name] = float(max(np.max(te.value), 0.0))
    return (max(per.values()) if per else 0.0), per


def _kkt(
    ev: Evaluation,
    w_cost: list[Array],
    lam: dict[str, Array],
    kap: dict[str, Array],
    size: int,
    first: int,
) -> tuple[float, float, float]:
    """``‖∇L‖∞``, its relative size, and ``‖∇f‖∞``.

    The relative size divides by the largest of ``‖∇f‖∞`` and the per-term gradients
    ``‖2 J_tᵀ W_t φ_t‖∞`` (costs) and ``‖J_tᵀ λ_t‖∞`` (constraints), so it stays meaningful both
    when constraints balance the cost gradient and when cost terms balance each other.
    """
    gf = np.zeros(size)
    gc = np.zeros(size)
    largest = 0.0
    ci = 0
    for te in ev.terms:
        t = te.term
        if t.kind == "cost":
            gt = te.blocks.rmatvec(2.0 * w_cost[ci] * te.value, size)
            ci += 1
            gf += gt
        else:
            gt = te.blocks.rmatvec(lam[t.name] if t.kind == "ineq" else kap[t.name], size)
            gc += gt
        largest = max(largest, float(np.max(np.abs(gt[first:]), initial=0.0)))
    gl = (gf + gc)[first:]
    kkt = float(np.max(np.abs(gl), initial=0.0))
    gfn = float(np.max(np.abs(gf[first:]), initial=0.0))
    denom = max(largest, gfn)
    rel = kkt / denom if denom > 0 else (0.0 if kkt == 0 else np.inf)
    return kkt, rel, gfn


def _make_solution(
    problem: MotionProblem,
    ev: Evaluation,
    theta_vec: Array,
    w_cost: list[Array],
    lam: dict[str, Array],
    kap: dict[str, Array],
    size: int,
    first: int,
    iters: int,
    outer: int,
    converged: bool,
    reason: str,
    opt: OptimizerOptions,
    seconds: float,
    history: list[dict[str, float]],
) -> Solution:
    viol, per = _violation(ev)
    kkt_abs, kkt_rel, gfn = _kkt(ev, w_cost, lam, kap, size, first)
    cost_terms: dict[str, float] = {}
    ci = 0
    for te in ev.of_kind("cost"):
        cost_terms[te.term.name] = float(np.sum(w_cost[ci] * te.value**2))
        ci += 1
    if not converged:
        bad = sorted(((v, n) for n, v in per.items() if v > opt.tol_violation), reverse=True)
        if bad:
            names = ", ".join(f"{n} (violation {v:.2e})" for v, n in bad[:5])
            reason = f"{reason}; violated constraint terms: {names}"
        else:
            reason = (
                f"{reason}; feasible but KKT residual {kkt_rel:.2e} > {opt.tol_stationarity:.1e}"
            )
    mult: dict[str, Array] = {**kap, **lam}
    active = {
        te.term.name: (lam[te.term.name] > 0) | (te.value >= -opt.active_tol)
        for te in ev.of_kind("ineq")
    }
    return Solution(
        x=ev.x.copy(),
        prefix=problem.prefix.copy(),
        theta=dict(zip(problem.parameters, map(float, theta_vec), strict=True)),
        multipliers={t.name: mult[t.name] for t in problem.terms if t.kind != "cost"},
        active=active,
        constraint_values={
            te.term.name: te.value.copy() for te in ev.terms if te.term.kind != "cost"
        },
        cost=float(sum(cost_terms.values())),
        cost_terms=cost_terms,
        max_violation=viol,
        violations=per,
        kkt_residual=kkt_abs,
        kkt_residual_rel=kkt_rel,
        cost_gradient_norm=gfn,
        iterations=iters,
        outer_iterations=outer,
        converged=converged,
        reason=reason,
        seconds=seconds,
        history=history,
    )
