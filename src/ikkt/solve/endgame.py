"""The constrained endgame: SQP steps on the active rows (:class:`~ikkt.solve.options.Endgame`).

Near a solution the Augmented Lagrangian loop spends most of its iterations re-solving the
inner problem after each multiplier update and raising the penalty. The endgame instead takes
Newton-type steps on the KKT conditions of the active rows 𝒜 (all equalities, and the
inequalities with a positive multiplier or ``g ≥ −active_tol``)::

    min_Δ  ½ Δᵀ H Δ + ∇fᵀ Δ   s.t.   c_𝒜 + J_𝒜 Δ = 0,
    H = 2 Σ_cost (JᵀWJ + Σ_r w_r φ_r ∇²φ_r) + Σ_𝒜 ν_r ∇²c_r  (+ ρ J_νᵀ J_ν when needed)

``H`` is banded: the Gauss–Newton cost curvature (its band is cached for linear costs), the
curvature of the cost residuals (costs that keep a residual at the solution: without it the
steps converge only linearly), the multiplier-weighted constraint curvature of the few rows
with ``ν ≠ 0`` (both by :meth:`~ikkt.features.Feature.curvature`; zero for features without
it), and, when that is indefinite, ``ρ`` times the Gauss–Newton curvature of those rows —
which does not change the step on the constraint manifold, only the multipliers by ``ρ·c``.
Where ``ρ`` cannot mend it, the step drops the residuals' curvature, then all second-order
terms. With the banded Cholesky
factor ``H = LLᵀ``, ``W = L⁻¹J_𝒜ᵀ``, ``w = L⁻¹∇f`` and the small Schur complement
``S = WᵀW = J_𝒜H⁻¹J_𝒜ᵀ``: ``S ν' = c_𝒜 − Wᵀw``, ``Δ = −L⁻ᵀ(w + Wν')``. A small
active-set loop solves the inequality part of the QP: the most negative inequality
multiplier leaves the working set, and a row the linearised step would violate enters it.
``O(N·b·a)`` per step for ``a`` active rows; no ``N × N`` matrix. With no active row (the outer
loop asks for that only when Gauss–Newton crawls at a feasible point) the step is the Newton
step ``Δ = −H⁻¹∇f``, or the constrained one when it would violate an inactive inequality.

A step is judged by ``e = max(violation / tol_violation, KKT / tol_stationarity)``, the KKT
residual taken with least-squares multipliers on the active rows (so ``e ≤ 1`` is the
solver's convergence test). The best point is kept; after ``patience`` steps in a row without
a lower ``e`` the endgame gives up and the Augmented Lagrangian loop continues from the best
point with its least-squares multipliers.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve, lapack

from ..evaluation import Evaluation
from ..features.base import checked_curvature
from ..linalg.banded import (
    NotPositiveDefiniteError,
    cholesky_banded_lower,
    solve_banded_triangular,
)
from .gauss_newton import SolverState

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
Masks = dict[int, NDArray[np.bool_]]
Multipliers = dict[int, Array]  # per term index in problem.terms, (nt, dim)

_RHO_TRIES = 7  # ρ from 1e-3·μ up to 1e3·μ


@dataclass
class EndgameResult:
    """What an endgame attempt gives back to the outer loop.

    Attributes:
        ev: the best point (the starting point when no step improved it).
        done: ``(converged, reason)`` when the solver should stop, else ``None``.
        improved: some step lowered the KKT error (the multipliers were replaced).
        steps: steps taken (each counts as one Gauss–Newton iteration).
    """

    ev: Evaluation
    done: tuple[bool, str] | None
    improved: bool
    steps: int


@dataclass
class _Point:
    ev: Evaluation
    mult: Multipliers  # least-squares multipliers
    error: float
    violation: float
    kkt: float
    cost_gradient: Array


def run_endgame(state: SolverState, ev: Evaluation) -> EndgameResult:
    """SQP steps from ``ev`` (see the module docstring); ``state``'s multipliers are the
    least-squares ones of the returned point when a step improved it, unchanged otherwise."""
    opt = state.options
    term, eg = opt.termination, opt.endgame
    best = _judge(state, ev, _masks(state, ev, _term_multipliers(state)))
    hess_mult = best.mult  # least-squares multipliers: better than the AL estimates
    start_error = best.error
    point, fails, stalls, steps = best, 0, 0, 0
    done: tuple[bool, str] | None = None
    while state.iterations_left():
        step = _step(state, point, hess_mult)
        if step is None:
            break
        dx, hess_mult, masks = step
        state.iterations += 1
        steps += 1
        cur = state.evaluate(point.ev.x + dx.reshape(point.ev.x.shape))
        point = _judge(state, cur, masks)
        log.debug(
            "endgame %d: viol %.3e kkt %.3e error %.3e (best %.3e) |dx| %.2e rho %.1e",
            state.iterations,
            point.violation,
            point.kkt,
            point.error,
            best.error,
            float(np.max(np.abs(dx), initial=0.0)),
            state.endgame_rho,
        )
        if point.error < best.error:
            best, fails = point, 0
            if point.violation <= term.tol_violation and point.kkt <= term.tol_stationarity:
                done = (True, "feasible and stationary")
                break
        else:
            fails += 1
        small = float(np.max(np.abs(dx), initial=0.0)) <= eg.stall_step
        at_floor = (
            point.violation <= term.tol_violation and point.kkt <= term.acceptable_stationarity
        )
        stalls = stalls + 1 if small and at_floor else 0
        if stalls >= eg.patience:
            done = (
                True,
                f"feasible; stationarity {best.kkt:.1e} stalled at the floating-point limit "
                "(below acceptable_stationarity)",
            )
            break
        if fails >= eg.patience:
            break
    improved = best.error < start_error
    if improved or done is not None:
        _set_multipliers(state, best.mult)
    return EndgameResult(best.ev, done, improved, steps)


def active_row_count(state: SolverState, ev: Evaluation) -> int:
    """The number of rows the endgame would treat as active at ``ev``."""
    return sum(int(m.sum()) for m in _masks(state, ev, _term_multipliers(state)).values())


# ---------------------------------------------------------------------------- active rows
def _term_multipliers(state: SolverState) -> Multipliers:
    """The state's multipliers by term index."""
    out: Multipliers = {}
    for i, t in enumerate(state.problem.terms):
        if t.kind == "ineq":
            out[i] = state.lam[t.name].copy()
        elif t.kind == "eq":
            out[i] = state.kap[t.name].copy()
    return out


def _masks(state: SolverState, ev: Evaluation, mult: Multipliers) -> Masks:
    """Active rows per constraint term: equalities; inequalities with ``ν > 0`` or
    ``g ≥ −active_tol``."""
    out: Masks = {}
    for i, te in enumerate(ev.terms):
        if te.term.kind == "eq":
            out[i] = np.ones(te.value.shape, dtype=bool)
        elif te.term.kind == "ineq":
            out[i] = (mult[i] > 0) | (te.value >= -state.options.active_tol)
    return out


def _rows(ev: Evaluation, masks: Masks) -> tuple[Array, Array, NDArray[np.bool_], list[tuple]]:
    """Dense ``(a, N)`` Jacobian, values and inequality flags of the active rows, and for each
    term ``(term index, steps, rows)`` of its rows in that order."""
    pb = ev.problem
    first, N = pb.first_free, pb.N
    parts, vals, ineq, where = [], [], [], []
    for i, mask in masks.items():
        step, row = np.nonzero(mask)
        if step.size == 0:
            continue
        te = ev.terms[i]
        jac = te.blocks.jac[step, row]  # (r, W)
        cols = te.blocks.col0[step][:, None] + np.arange(jac.shape[1])[None, :] - first
        dense = np.zeros((step.size, N + jac.shape[1]))
        ok = cols >= 0
        rr = np.broadcast_to(np.arange(step.size)[:, None], cols.shape)
        dense[rr[ok], cols[ok]] = jac[ok]
        parts.append(dense[:, :N])
        vals.append(te.value[step, row])
        ineq.append(np.full(step.size, te.term.kind == "ineq"))
        where.append((i, step, row))
    if not parts:
        return np.zeros((0, N)), np.zeros(0), np.zeros(0, dtype=bool), []
    return np.vstack(parts), np.concatenate(vals), np.concatenate(ineq), where


def _scatter(ev: Evaluation, where: list[tuple], values: Array) -> Multipliers:
    """Row values (in :func:`_rows` order) as per-term ``(nt, dim)`` arrays (0 elsewhere)."""
    out: Multipliers = {
        i: np.zeros(te.value.shape) for i, te in enumerate(ev.terms) if te.term.kind != "cost"
    }
    off = 0
    for i, step, row in where:
        out[i][step, row] = values[off : off + step.size]
        off += step.size
    return out


def _set_multipliers(state: SolverState, mult: Multipliers) -> None:
    for i, t in enumerate(state.problem.terms):
        if t.kind == "ineq":
            state.lam[t.name] = mult[i]
        elif t.kind == "eq":
            state.kap[t.name] = mult[i]


def _judge(state: SolverState, ev: Evaluation, masks: Masks) -> _Point:
    """Least-squares multipliers on the active rows and the error ``e`` at ``ev``."""
    term = state.options.termination
    J, _, ineq, where = _rows(ev, masks)
    gf = ev.cost_gradient(state.theta)
    nu = _least_squares(J, gf, ineq)
    mult = _scatter(ev, where, nu)
    by_name = {ev.terms[i].term.name: m for i, m in mult.items()}
    kkt = ev.stationarity(state.theta, by_name).relative
    viol = ev.max_violation()
    error = max(viol / term.tol_violation, kkt / term.tol_stationarity)
    return _Point(ev, mult, error, viol, kkt, gf)


def _least_squares(J: Array, gf: Array, ineq: NDArray[np.bool_]) -> Array:
    """``argmin ‖∇f + Jᵀν‖`` (normal equations ``J Jᵀ ν = −J ∇f``, minimum-norm for
    redundant rows), inequality rows with ``ν < 0`` removed (and set to 0)."""
    keep = np.ones(J.shape[0], dtype=bool)
    nu = np.zeros(J.shape[0])
    G, b = J @ J.T, -(J @ gf)
    for _ in range(J.shape[0] + 1):
        idx = np.flatnonzero(keep)
        if idx.size == 0:
            return nu
        sol = _spd_solve(G[np.ix_(idx, idx)], b[idx])
        neg = ineq[idx] & (sol < 0)
        if not neg.any():
            nu[idx] = sol
            return nu
        keep[idx[neg]] = False
    return nu


def _spd_solve(A: Array, b: Array) -> Array:
    """``A⁻¹ b`` for a small symmetric positive semidefinite ``A``: Cholesky, or the
    minimum-norm least-squares solution when ``A`` is singular (redundant rows)."""
    if A.shape[0] and A.dtype == np.float64 and b.dtype == np.float64:
        # the LAPACK calls of scipy's cho_factor/cho_solve without their wrappers (~0.1 ms)
        c, info = lapack.dpotrf(A, lower=1, clean=0)
        if info == 0:
            x, info = lapack.dpotrs(c, b, lower=1)
            if info == 0:
                return np.asarray(x)
        return np.asarray(np.linalg.lstsq(A, b, rcond=None)[0])
    try:
        return np.asarray(cho_solve(cho_factor(A, lower=True, check_finite=False), b))
    except (np.linalg.LinAlgError, ValueError):
        return np.asarray(np.linalg.lstsq(A, b, rcond=None)[0])


# ---------------------------------------------------------------------------- the step
def _step(
    state: SolverState, point: _Point, mult: Multipliers
) -> tuple[Array, Multipliers, Masks] | None:
    """One SQP step ``Δ`` (over the free variables) from ``point``, its multipliers and the
    active rows, or ``None`` when the step cannot be computed. ``state.endgame_rho`` is the
    ``ρ`` that made ``H`` factorise (kept for the next step)."""
    ev = point.ev
    masks = _masks(state, ev, mult)
    J, c, ineq, where = _rows(ev, masks)
    max_rows = state.options.endgame.max_rows
    if J.shape[0] == 0:  # no active rows (the outer loop asks only when Gauss–Newton crawls)
        free = _free_step(state, ev, point.cost_gradient, mult)
        if free is None:
            return None
        added = _violated(ev, masks, free)
        if not added:
            return free, mult, masks
        for i, st, rw in added:  # rows the Newton step would violate: the constrained step
            masks[i][st, rw] = True
        J, c, ineq, where = _rows(ev, masks)
    if J.shape[0] > max_rows:
        return None
    curved = np.concatenate([mult[i][s, r] != 0.0 for i, s, r in where])
    factor, rho = _factor(state, ev, mult, state.endgame_rho)
    if factor is None:
        return None
    state.endgame_rho = rho
    # with H = L Lᵀ: W = L⁻¹J_𝒜ᵀ, w = L⁻¹∇f; S = WᵀW, S ν' = c − Wᵀw, Δ = −L⁻ᵀ(w + Wν')
    W = solve_banded_triangular(factor, np.ascontiguousarray(J.T))
    w = solve_banded_triangular(factor, point.cost_gradient)
    work = np.ones(J.shape[0], dtype=bool)  # the working set of the QP's active-set loop
    S, rhs = W.T @ W, c - W.T @ w
    if not (np.all(np.isfinite(S)) and np.all(np.isfinite(rhs))):
        return None
    for _ in range(2 * max_rows + 4):
        idx = np.flatnonzero(work)
        nu_p = _spd_solve(S[np.ix_(idx, idx)], rhs[idx])
        true = nu_p - rho * c[idx] * curved[idx]
        neg = ineq[idx] & (true < 0)
        if neg.any():  # the most negative inequality multiplier leaves the working set
            work[idx[np.argmin(np.where(neg, true, np.inf))]] = False
            continue
        dx = -solve_banded_triangular(factor, w + W[:, idx] @ nu_p, transpose=True)
        lin = np.where(ineq & ~work, c + J @ dx, -np.inf)
        if np.max(lin, initial=-np.inf) > 0.0:  # a dropped row the step would violate
            work[int(np.argmax(lin))] = True
            continue
        added = _violated(ev, masks, dx)
        if not added or J.shape[0] + sum(st.size for _, st, _ in added) > max_rows:
            break
        Jn, cn, _, _ = _rows(ev, {i: _mask_of(ev, i, st, rw) for i, st, rw in added})
        for i, st, rw in added:
            masks[i][st, rw] = True
        Wn = solve_banded_triangular(factor, np.ascontiguousarray(Jn.T))
        cross = W.T @ Wn
        S = np.block([[S, cross], [cross.T, Wn.T @ Wn]])
        rhs = np.concatenate([rhs, cn - Wn.T @ w])
        J, c, W = np.vstack([J, Jn]), np.concatenate([c, cn]), np.hstack([W, Wn])
        ineq = np.concatenate([ineq, np.ones(cn.size, dtype=bool)])
        curved = np.concatenate([curved, np.zeros(cn.size, dtype=bool)])
        work = np.concatenate([work, np.ones(cn.size, dtype=bool)])
        where += added
    # the last solve's step (the loop may stop at its cap)
    dx = -solve_banded_triangular(factor, w + W[:, idx] @ nu_p, transpose=True)
    nu = np.zeros(J.shape[0])
    nu[idx] = np.where(ineq[idx], np.maximum(true, 0.0), true)
    if not np.all(np.isfinite(dx)):
        return None
    return dx, _scatter(ev, where, nu), masks


def _free_step(
    state: SolverState, ev: Evaluation, cost_gradient: Array, mult: Multipliers
) -> Array | None:
    """The Newton step ``Δ = −H⁻¹∇f`` of the costs alone (no active rows), or ``None`` when
    ``H`` does not factorise or the step is not finite."""
    factor, rho = _factor(state, ev, mult, state.endgame_rho)
    if factor is None:
        return None
    state.endgame_rho = rho
    w = solve_banded_triangular(factor, cost_gradient)
    dx = -solve_banded_triangular(factor, w, transpose=True)
    return dx if np.all(np.isfinite(dx)) else None


def _violated(ev: Evaluation, masks: Masks, dx: Array) -> list[tuple]:
    """Inequality rows outside ``masks`` that the linearisation says ``dx`` violates."""
    pb = ev.problem
    v = np.zeros(pb.extended_size)
    v[pb.first_free :] = dx
    out = []
    for i, mask in masks.items():
        te = ev.terms[i]
        if te.term.kind != "ineq":
            continue
        lin = te.value + te.blocks.matvec(v)
        step, row = np.nonzero((lin > 0.0) & ~mask)
        if step.size:
            out.append((i, step, row))
    return out


def _mask_of(
    ev: Evaluation, i: int, step: NDArray[np.intp], row: NDArray[np.intp]
) -> NDArray[np.bool_]:
    mask = np.zeros(ev.terms[i].value.shape, dtype=bool)
    mask[step, row] = True
    return mask


def _factor(
    state: SolverState, ev: Evaluation, mult: Multipliers, rho: float
) -> tuple[Array | None, float]:
    """Banded Cholesky factor of ``H`` (module docstring), raising ``ρ`` until it exists."""
    weights = iter(state.cost_weights)
    base: list[Array] = []
    curved: list[Array] = []
    for i, te in enumerate(ev.terms):
        if te.term.kind == "cost":
            base.append(2.0 * next(weights))
            curved.append(np.zeros_like(te.value))
        else:
            base.append(np.zeros_like(te.value))
            curved.append((mult[i] != 0.0).astype(np.float64))
    gn = ev.gauss_newton_matrix(base)
    scale = float(np.mean(np.abs(gn[0]))) if gn.shape[1] else 0.0
    if not (np.isfinite(scale) and scale > 0.0):  # no cost curvature (θ = 0, no cost terms)
        return None, rho
    gn[0] += state.options.damping.min * scale
    JJ = ev.gauss_newton_matrix(curved)
    floor = 1e-3 * state.mu
    # the Newton Hessian first (Gauss–Newton plus the cost residuals' and the multiplier-weighted
    # constraint curvature); where that is indefinite beyond what ρ can mend, without the cost
    # residuals' curvature, then Gauss–Newton curvature only (slower but safe steps)
    curv = _curvature(ev, mult)
    tiers = [(gn if curv is None else gn + curv, rho), (gn, 0.0)]
    residual = _curvature(ev, None, state.cost_weights)
    if residual is not None:
        tiers.insert(0, (tiers[0][0] + residual, rho))
    for H, start in tiers:
        rho = start
        for _ in range(_RHO_TRIES):
            try:
                return cholesky_banded_lower(H + rho * JJ if rho else H), rho
            except NotPositiveDefiniteError:
                rho = max(10.0 * rho, floor)
    return None, rho


def _curvature(
    ev: Evaluation, mult: Multipliers | None, cost_weights: list[Array] | None = None
) -> Array | None:
    """``Σ_𝒜 ν_r ∇²c_r`` (with ``mult``) or the cost residuals' curvature ``Σ 2 w φ ∇²φ``
    (with ``cost_weights``, per cost term its row weights ``w``) in lower banded storage over
    the free variables (features without :meth:`~ikkt.features.Feature.curvature` contribute
    nothing). Without the residuals' term the step is Gauss–Newton's in the costs, which
    converges only linearly where the costs keep residuals at the solution (box-slide: rate
    ≈ 0.92 per step, 100–260 endgame steps per solve at T = 20, against 4–25 with it).
    ``None`` when nothing contributes."""
    pb = ev.problem
    lay = pb.layout()
    ctx = ev.context
    items = []
    weights = iter(cost_weights) if cost_weights is not None else None
    for i, te in enumerate(ev.terms):
        f = te.term.feature
        if te.term.kind == "cost":
            w = None if weights is None else next(weights)  # one per cost term, in order
            if w is None or f.linear or ctx is None:
                continue
            rw = 2.0 * np.broadcast_to(w, te.value.shape) * te.value
        elif mult is None or f.linear or ctx is None:
            continue
        else:
            rw = mult[i]
        steps = np.flatnonzero(np.any(rw != 0.0, axis=1))
        if steps.size == 0:
            continue
        hess = checked_curvature(f, ctx, lay.rows[i][steps], rw[steps])
        if hess is not None:
            items.append((i, steps, hess))
    if not items:
        return None
    ab = lay.accumulator.assemble_matrices(items)
    return ab[:, pb.first_free :]
