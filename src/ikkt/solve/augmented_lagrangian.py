"""Augmented Lagrangian outer loop: the forward problem's solver (:func:`optimize`).

Each outer iteration minimises the inner objective ``F`` (:mod:`ikkt.solve.gauss_newton`) at
fixed multipliers and penalties, then updates ``λ ← max(λ + 2μg, 0)``, ``κ ← κ + 2νh`` and
raises the penalties when the violation did not shrink enough. At the new multipliers the
gradient of the Lagrangian ``∇f + J_gᵀλ + J_hᵀκ`` equals ``∇F``, so the inner tolerance is the
KKT tolerance. The solver stops when feasible and stationary, when stationarity stalls while
feasible, when the penalties reach their cap while constraints are still violated (locally
infeasible: no feasible point found from this start, not a proof that none exists), or at the
iteration limits; the :class:`~ikkt.solve.solution.Solution` says which.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidInputError
from ..evaluation import Evaluation
from ..problem import MotionProblem
from .endgame import active_row_count, run_endgame
from .gauss_newton import SolverState, initial_multipliers, inner_solve
from .options import OptimizerOptions
from .solution import INFEASIBLE, Solution, make_solution

log = logging.getLogger(__name__)


@dataclass
class _Progress:
    """What the termination test remembers between outer iterations.

    ``endgame_failed_at`` is the violation at the last endgame attempt that did not improve
    the point (``inf``: none yet)."""

    prev_violation: float
    feasible_kkt: list[float]
    endgame_failed_at: float = float("inf")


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
            default all ones. Not zero on every parameter (:func:`solve_theta`).
        y: environment values by name.
        init: ``(T, n)`` initial trajectory (warm start); default ``x0`` repeated.
        options: solver settings (:class:`~ikkt.solve.options.OptimizerOptions`).
        multipliers: initial multipliers by constraint term name (e.g. a previous
            ``Solution.multipliers``, to warm-start both primal and dual); default zeros.

    Returns:
        A :class:`Solution`. An infeasible or unconverged problem is reported with
        ``converged=False`` and a reason, not an exception.

    Raises:
        InvalidInputError, UnknownParameterError, MissingEnvironmentError: bad inputs, e.g.
            θ = 0 on every parameter of a problem with cost parameters.
    """
    t_start = time.perf_counter()
    if not isinstance(problem, MotionProblem):
        raise InvalidInputError(
            f"optimize needs a MotionProblem first, got {type(problem).__name__}"
        )
    opt = options or OptimizerOptions()
    if not isinstance(opt, OptimizerOptions):
        raise InvalidInputError(f"options must be OptimizerOptions, got {type(opt).__name__}")
    theta_vec = solve_theta(problem, theta)
    env = problem.check_env(y)
    x = problem.initial_trajectory() if init is None else problem.check_trajectory(init, "init")
    return solve_checked(problem, theta_vec, env, x, opt, multipliers, t_start)


def solve_checked(
    problem: MotionProblem,
    theta_vec: NDArray[np.float64],
    env: dict[str, NDArray[np.float64]],
    x: NDArray[np.float64],
    opt: OptimizerOptions,
    multipliers: Mapping[str, ArrayLike] | None = None,
    t_start: float | None = None,
) -> Solution:
    """The solver loop of :func:`optimize` on inputs it has checked (``theta_vec`` from
    :func:`solve_theta`, ``env`` from :meth:`~MotionProblem.check_env`, ``x`` ``(T, n)``).

    Any θ ≥ 0 runs here, also θ = 0 (cost rows without weight: the solver's tests of a
    problem without cost gradient); :func:`optimize` refuses that for callers."""
    t_start = time.perf_counter() if t_start is None else t_start
    state, ev = start_state(problem, theta_vec, env, x, opt, multipliers)
    progress = _Progress(prev_violation=ev.max_violation(), feasible_kkt=[])
    converged, reason, outer = False, "outer iteration limit reached", 0
    for outer in range(1, opt.termination.max_outer + 1):
        # inexact inner solves while far from feasible (tightened as the violation shrinks)
        term = opt.termination
        inner_tol = max(term.tol_stationarity, min(term.inner_tol_max, progress.prev_violation))
        before = state.iterations
        ev = inner_solve(state, ev, inner_tol)
        crawled = state.iterations - before >= term.max_inner  # at its cap: not converging
        viol = ev.max_violation()
        _update_multipliers(state, ev)
        kkt_rel = ev.stationarity(state.theta, state.multipliers).relative
        _record(state, ev, outer, viol, kkt_rel)
        done = _termination(state, progress, viol, kkt_rel)
        if done is None:
            ev, done = _try_endgame(state, progress, ev, outer, viol, crawled)
        if done is not None:
            converged, reason = done
            break
        progress.prev_violation = ev.max_violation()
    return make_solution(state, ev, outer, converged, reason, time.perf_counter() - t_start)


def solve_theta(
    problem: MotionProblem, theta: ArrayLike | Mapping[str, float] | None
) -> NDArray[np.float64]:
    """θ as :func:`optimize` takes it: :meth:`MotionProblem.theta_vector`, and not zero on
    every parameter. With θ = 0 there is no cost: any motion that meets the constraints is
    "converged" with cost 0, never what a caller means (no part of ikkt solves with it: the
    learners' θ lie on the simplex ``Σθ = 1``).

    Raises:
        InvalidInputError: θ = 0 on every parameter (naming them), or as
            :meth:`~MotionProblem.theta_vector`.
        UnknownParameterError: as :meth:`~MotionProblem.theta_vector`.
    """
    vec = problem.theta_vector(theta)
    if vec.size and not np.any(vec):
        raise InvalidInputError(
            f"theta is zero for every parameter ({', '.join(problem.parameters)}), so nothing "
            "is optimised: any motion that meets the constraints would be reported as "
            "converged with cost 0",
            hint="give at least one weight > 0 (theta=None weighs every parameter 1)",
        )
    return vec


def start_state(
    problem: MotionProblem,
    theta_vec: NDArray[np.float64],
    env: dict[str, NDArray[np.float64]],
    x: NDArray[np.float64],
    options: OptimizerOptions,
    multipliers: Mapping[str, ArrayLike] | None = None,
) -> tuple[SolverState, Evaluation]:
    """The solver's state at its start and the evaluation at ``x``: the initial multipliers
    (zeros, or ``multipliers``), the damping's initial value and the penalties at their
    initial value times :func:`penalty_scale` at ``x`` (the inputs already checked)."""
    lam, kap = initial_multipliers(problem, multipliers)
    state = SolverState(
        problem=problem,
        env=env,
        options=options,
        theta=theta_vec,
        cost_weights=problem.cost_weights(theta_vec),
        lam=lam,
        kap=kap,
        mu=options.penalty.init,
        nu=options.penalty.init,
        penalty_cap=options.penalty.max,
        damping=options.damping.init,
    )
    ev = state.evaluate(x)
    with np.errstate(over="ignore", invalid="ignore"):  # overflowing weights: refused below
        scale = penalty_scale(ev, state.cost_weights)
        finite = np.isfinite(scale) and np.isfinite(ev.cost(theta_vec))
    if not finite:
        raise InvalidInputError(
            f"theta's weights overflow: θ = {theta_vec.tolist()} makes the cost or its "
            "curvature at the start infinite in double precision; scale θ down (only its "
            "ratios change the motion, e.g. θ / sum(θ))"
        )
    state.mu = state.nu = options.penalty.init * scale
    state.penalty_cap = options.penalty.max * scale
    return state, ev


def penalty_scale(ev: Evaluation, cost_weights: Sequence[NDArray[np.float64]]) -> float:
    """The unit of the penalties: cost curvature per unit of constraint curvature.

    ``s = mean diag(2 Σ_cost Jᵀ diag(w) J) / mean diag(2 Σ_constraint JᵀJ)`` at ``ev`` (the
    initial trajectory), over the free variables. :attr:`Penalty.init` and :attr:`Penalty.max`
    are multiples of ``s``, so scaling the cost (θ, feature weights, the time step of a
    transition cost) scales the penalties with it and the iterates do not change: the same
    scene converges to the same ``x`` at every cost scale. ``s = 1`` when the problem has no
    cost curvature (θ = 0, no cost terms) or no constraint rows.
    """
    weights = iter(cost_weights)
    cost_w, cons_w = [], []
    for te in ev.terms:
        if te.term.kind == "cost":
            cost_w.append(2.0 * next(weights))
            cons_w.append(np.zeros_like(te.value))
        else:
            cost_w.append(np.zeros_like(te.value))
            cons_w.append(np.full_like(te.value, 2.0))
    if not ev.terms or ev.problem.N == 0:
        return 1.0
    hc = float(np.mean(ev.gauss_newton_matrix(cost_w)[0]))
    hk = float(np.mean(ev.gauss_newton_matrix(cons_w)[0]))
    if not np.isfinite(hc):
        return math.inf  # the cost weights overflow (start_state refuses them)
    if not np.isfinite(hk) or hc <= 0.0 or hk <= 0.0:
        return 1.0
    return hc / hk


def _try_endgame(
    state: SolverState,
    progress: _Progress,
    ev: Evaluation,
    outer: int,
    viol: float,
    crawled: bool = False,
) -> tuple[Evaluation, tuple[bool, str] | None]:
    """The constrained endgame from ``ev`` when enabled and due (:mod:`ikkt.solve.endgame`);
    the point to continue from and, if the solver should stop, ``(converged, reason)``.

    Due with 1 to ``max_rows`` active rows; with none only when the inner solve ``crawled``
    (used all ``max_inner`` steps) at a feasible point: Gauss–Newton converges only linearly
    where the costs keep large residuals (a target out of reach: thousands of steps), the
    endgame's Newton steps, with the residuals' curvature, in a few."""
    eg = state.options.endgame
    if not eg.enabled or viol > eg.retry_shrink * progress.endgame_failed_at:
        return ev, None
    rows = active_row_count(state, ev)
    free = rows == 0 and crawled and viol <= state.options.termination.tol_violation
    if not (0 < rows <= eg.max_rows or free):
        return ev, None
    res = run_endgame(state, ev)
    if not res.improved:
        progress.endgame_failed_at = viol
    if res.steps == 0:
        return ev, None
    st = res.ev.stationarity(state.theta, state.multipliers)
    _record(state, res.ev, outer, res.ev.max_violation(), st.relative, res.steps)
    return res.ev, res.done


def _update_multipliers(state: SolverState, ev: Evaluation) -> None:
    """``λ ← max(λ + 2μg, 0)``, ``κ ← κ + 2νh``."""
    for te in ev.of_kind("ineq"):
        name = te.term.name
        state.lam[name] = np.maximum(state.lam[name] + 2 * state.mu * te.value, 0.0)
    for te in ev.of_kind("eq"):
        name = te.term.name
        state.kap[name] = state.kap[name] + 2 * state.nu * te.value


def _record(
    state: SolverState,
    ev: Evaluation,
    outer: int,
    viol: float,
    kkt_rel: float,
    endgame_steps: int = 0,
) -> None:
    state.history.append(
        {
            "outer": outer,
            "iterations": state.iterations,
            "violation": viol,
            "kkt_rel": kkt_rel,
            "penalty": state.mu,
            "cost": ev.cost(state.theta),
            "endgame_steps": endgame_steps,
        }
    )
    log.debug(
        "outer %d: viol %.3e kkt %.3e mu %.1e iters %d",
        outer,
        viol,
        kkt_rel,
        state.mu,
        state.iterations,
    )


def _termination(
    state: SolverState, progress: _Progress, viol: float, kkt_rel: float
) -> tuple[bool, str] | None:
    """``(converged, reason)`` when the solver should stop, else ``None`` (after raising the
    penalties when the violation did not shrink enough)."""
    term, pen = state.options.termination, state.options.penalty
    feasible = viol <= term.tol_violation
    if feasible and kkt_rel <= term.tol_stationarity:
        return True, "feasible and stationary"
    if feasible:
        progress.feasible_kkt.append(kkt_rel)
        recent = progress.feasible_kkt[-term.stall_outer :]
        before = progress.feasible_kkt[: -term.stall_outer]
        if before and min(recent) >= min(before):
            best = min(progress.feasible_kkt)
            if best <= term.acceptable_stationarity:
                return True, (
                    f"feasible; stationarity {best:.1e} stalled at the floating-point "
                    "limit (below acceptable_stationarity)"
                )
            return False, (
                f"stalled: KKT residual stays at {kkt_rel:.2e}; loosen "
                "tol_stationarity or rescale the problem"
            )
    if not state.iterations_left():
        return False, "iteration limit reached"
    if not feasible and viol > pen.shrink_ratio * progress.prev_violation:
        if state.mu >= state.penalty_cap:
            return False, INFEASIBLE  # locally: make_solution says what is known
        state.mu = min(state.mu * pen.growth, state.penalty_cap)
        state.nu = min(state.nu * pen.growth, state.penalty_cap)
    return None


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
        inits: initial trajectories (a sequence, or an ``(S, T, n)`` array of ``S`` starts);
            ``None`` is the default start (``x0`` repeated).
        max_violation: extra acceptance bound on :attr:`Solution.max_violation`.

    Raises:
        InvalidInputError: no start, or one ``(T, n)`` trajectory given as ``inits`` (its
            rows would be taken for starts).
    """
    if isinstance(inits, np.ndarray):
        if inits.ndim != 3:
            raise InvalidInputError(
                f"optimize_multistart takes a sequence of starts, got one array of shape "
                f"{inits.shape}",
                hint="give a list of (T, n) trajectories, e.g. [x] for one start "
                "(or an (S, T, n) array of S starts)",
            )
        inits = list(inits)
    if len(inits) == 0:
        raise InvalidInputError("optimize_multistart needs at least one start")
    runs = [optimize(problem, theta, y, init=init, options=options) for init in inits]
    good = [
        r
        for r in runs
        if r.converged and (max_violation is None or r.max_violation <= max_violation)
    ]
    return min(good or runs, key=lambda r: r.cost)
