"""The inner loop: damped Gauss–Newton with a backtracking line search on the banded system.

For fixed multipliers ``λ`` (inequalities), ``κ`` (equalities) and penalties ``μ``, ``ν`` the
inner objective (Powell–Hestenes–Rockafellar form, C¹ in ``x``) is the sum of squares::

    F(x) = Σ w φ² + Σ_ineq μ·max(0, g + λ/(2μ))² + Σ_eq ν·(h + κ/(2ν))²  (+ const)

(:class:`Merit`). Each step solves ``(H + δ·mean(diag H)·I) Δx = −∇F`` with the banded Cholesky
factor of the Gauss–Newton matrix ``H = 2 Σ Jᵀ W J`` (:func:`damped_direction`), then
backtracks (:func:`line_search`); the damping ``δ`` adapts to the accepted step length.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .. import speedups
from ..checks import as_float_array
from ..evaluation import Evaluation, TermEvaluation, check_multiplier_names
from ..linalg.banded import NotPositiveDefiniteError, cholesky_banded_lower, solve_banded_cholesky
from ..problem import MotionProblem
from .options import OptimizerOptions

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
# the reductions behind ndarray.sum() and .max(), called directly: the same results without
# the Python wrappers of the methods (a few µs each, tens of calls per iteration)
_sum = np.add.reduce
_max = np.maximum.reduce
_min = np.minimum.reduce


@dataclass
class SolverState:
    """What the inner and outer loops share and update.

    Attributes:
        problem: the problem.
        env: the checked environment values.
        options: the settings.
        theta: ``(p,)`` cost parameters.
        cost_weights: per cost term, ``(nt, dim)`` row weights ``w = Aθ``.
        lam: per inequality term, ``(nt, dim)`` multipliers (≥ 0).
        kap: per equality term, ``(nt, dim)`` multipliers.
        mu: inequality penalty.
        nu: equality penalty.
        penalty_cap: the penalties stop growing here (:attr:`Penalty.max` times the penalty
            scale).
        damping: current relative Levenberg–Marquardt damping.
        iterations: Gauss–Newton steps (linear solves) taken so far.
        endgame_rho: the augmentation ``ρ`` that last made the endgame's matrix factorise
            (:mod:`ikkt.solve.endgame`; 0 until then).
    """

    problem: MotionProblem
    env: dict[str, Array]
    options: OptimizerOptions
    theta: Array
    cost_weights: list[Array]
    lam: dict[str, Array]
    kap: dict[str, Array]
    mu: float
    nu: float
    penalty_cap: float
    damping: float
    iterations: int = 0
    endgame_rho: float = 0.0
    history: list[dict[str, float]] = field(default_factory=list)

    @functools.cached_property
    def has_cost(self) -> bool:
        """Whether some cost row has a non-zero weight (θ = 0 or no cost terms: no)."""
        return any(bool(np.any(w)) for w in self.cost_weights)

    @property
    def multipliers(self) -> dict[str, Array]:
        """All constraint multipliers by term name."""
        return {**self.kap, **self.lam}

    def evaluate(self, x: Array, jacobians: bool = True) -> Evaluation:
        """The problem evaluated at ``x`` in the state's environment (``jacobians=False``:
        values only)."""
        return self.problem.evaluate(x, self.env, env_checked=True, jacobians=jacobians)

    def trial(self, x: Array) -> Merit:
        """The merit at a line-search trial point: values only with the ``values_first``
        speed-up (:meth:`Merit.complete` adds the Jacobians to the accepted point)."""
        return Merit(self.evaluate(x, jacobians=not speedups.current().values_first), self)

    def shifted(self, te: TermEvaluation) -> Array:
        """``g + λ/(2μ)`` of an inequality term's evaluation: the PHR merit's residual is its
        positive part."""
        out: Array = te.value + self.lam[te.term.name] / (2 * self.mu)
        return out

    def iterations_left(self) -> bool:
        """False once ``max_iterations`` Gauss–Newton steps were taken."""
        return self.iterations < self.options.termination.max_iterations


class Merit:
    """The inner objective ``F`` at one evaluation: residuals, weights and value.

    Args:
        ev: the evaluation.
        state: supplies the cost weights, multipliers and penalties.
    """

    def __init__(self, ev: Evaluation, state: SolverState) -> None:
        self.ev = ev
        res: list[Array] = []
        scales: list[Array | float] = []
        weights = iter(state.cost_weights)
        F = 0.0
        for te in ev.terms:
            t = te.term
            if t.kind == "cost":
                r = te.value
                w: Array | float = next(weights)
            elif t.kind == "ineq":
                r = np.maximum(state.shifted(te), 0.0)
                w = state.mu  # on the rows with r > 0; r = 0 elsewhere (see wts)
            else:
                r = te.value + state.kap[t.name] / (2 * state.nu)
                w = state.nu
            res.append(r)
            scales.append(w)
            # (w·r)·r as with the weight arrays of wts: the same products, the same F
            F += float(_sum(w * r * r, axis=None))
        self.res = res
        self._has_cost = state.has_cost
        self._scales = scales
        self._wts: list[Array] | None = None
        self.F = F

    @property
    def wts(self) -> list[Array]:
        """Per term, the ``(nt, dim)`` row weights of ``F = Σ w r²``: the cost weights, ``μ``
        on the inequality rows with ``r > 0`` (0 on the others), ``ν`` on the equality rows
        (made on first use: a rejected line-search trial needs ``F`` only)."""
        if self._wts is None:
            wts = []
            for te, r, w in zip(self.ev.terms, self.res, self._scales, strict=True):
                kind = te.term.kind
                if kind == "ineq":
                    w = np.where(r > 0, w, 0.0)
                elif kind == "eq":
                    w = np.full_like(r, w)
                assert isinstance(w, np.ndarray)
                wts.append(w)
            self._wts = wts
        return self._wts

    def complete(self) -> Merit:
        """This merit with the Jacobians of its evaluation (values and weights unchanged).

        With the ``active_jacobians`` speed-up, a term whose weights vanish at most of its
        time steps (inactive inequality rows) gets the Jacobian rows of the others only:
        ``∇F`` and the Gauss–Newton matrix are the same (:meth:`Evaluation.complete`)."""
        if all(te.jacobian_blocks is not None for te in self.ev.terms):  # (some rows: enough)
            return self
        steps = self._weighted_steps()
        done = Merit.__new__(Merit)  # a shallow copy (copy.copy is several times slower)
        done.__dict__.update(self.__dict__)
        done.ev = self.ev.complete(steps)
        return done

    def _weighted_steps(self) -> list[NDArray[np.intp] | None] | None:
        """Per term, the time steps with a non-zero weight when they are fewer than half of
        the term's (``None``: all, and for linear features, whose Jacobian is cached whole),
        or ``None`` without the ``active_jacobians`` speed-up."""
        if not speedups.current().active_jacobians:
            return None
        out: list[NDArray[np.intp] | None] = []
        for te, w in zip(self.ev.terms, self.wts, strict=True):
            live = None
            if w.shape[0] > 1 and not te.term.feature.linear:
                live = np.flatnonzero(np.logical_or.reduce(w, axis=1))
            out.append(live if live is not None and 2 * live.size < w.shape[0] else None)
        return out

    def gradient(self) -> tuple[Array, float]:
        """``∇F`` over the free variables and the scale of the inner stationarity test: the
        largest per-term gradient ``‖·‖∞`` (1 when no cost term has a gradient)."""
        pb = self.ev.problem
        size, first = pb.extended_size, pb.first_free
        g = np.zeros(size)
        largest = 0.0
        cost_part = 0.0
        for te, r, w in zip(self.ev.terms, self.res, self.wts, strict=True):
            gt = te.weighted_blocks.rmatvec(2.0 * w * r, size)
            part = float(_max(np.abs(gt[first:]), axis=None, initial=0.0))
            largest = max(largest, part)
            if te.term.kind == "cost":
                cost_part = max(cost_part, part)
            g += gt
        # without cost terms (θ = 0 or none) the penalty terms alone are minimised: judge
        # absolutely. A cost that is merely flat here (a start at rest under an acceleration
        # cost) is not that case: judged absolutely, a small cost scale (θ = 1e-6) ended the
        # inner solve before its first step
        flat = cost_part == 0.0 and not self._has_cost
        return g[first:], 1.0 if flat else largest

    def gauss_newton_matrix(self) -> Array:
        """``2 Σ Jᵀ W J`` in lower banded storage ``(b + 1, N)``."""
        pb = self.ev.problem
        blocks = [te.weighted_blocks for te in self.ev.terms]
        ab = pb.layout().accumulator.assemble(blocks, [2.0 * w for w in self.wts])
        return ab[:, pb.first_free :]


def damped_direction(state: SolverState, ab: Array, grad: Array) -> Array | None:
    """``−(H + δ·mean(diag H)·I)⁻¹ ∇F``, raising ``δ`` until ``H + δ…`` factorises.

    Returns ``None`` when the damping reached its maximum without a factorisation.
    """
    d = state.options.damping
    diag_mean = float(np.mean(ab[0])) if ab.shape[1] else 1.0
    while True:
        abd = np.array(ab, order="F")  # LAPACK's layout: factorised in place, one copy
        abd[0] += state.damping * max(diag_mean, 1e-12) + 1e-14
        try:
            fac = cholesky_banded_lower(abd, overwrite=True)
        except NotPositiveDefiniteError:
            state.damping = min(state.damping * 100, d.max)
            if state.damping >= d.max:
                return None
            continue
        return -solve_banded_cholesky(fac, grad)


def line_search(
    state: SolverState, merit: Merit, dx: Array, grad: Array, gnorm: float
) -> tuple[Merit, float] | None:
    """Backtracking Armijo search along ``dx``, then parabolic extrapolation after full steps.

    The accepted step is the longest of ``1, 1/2, 1/4, …`` (at most ``max_backtracks``
    lengths) that passes the Armijo test. Returns the accepted point and its step length, or
    ``None`` when none passed.
    """
    ls = state.options.line_search
    slope = float(grad @ dx)
    trial = state.trial(merit.ev.x + dx.reshape(merit.ev.x.shape))
    if not _armijo(merit, trial, 1.0, slope, ls.armijo):
        if not (-slope <= 1e-12 * max(abs(merit.F), 1e-300)):
            return _backtrack(state, merit, dx, slope, trial)
        # predicted decrease below the precision of F: judge by the gradient
        trial = trial.complete()
        g_try, _ = trial.gradient()
        if not _max(np.abs(g_try), axis=None, initial=0.0) < gnorm:
            return _backtrack(state, merit, dx, slope, trial)
    if ls.max_extrapolation > 1.0:
        # Gauss–Newton ignores the multiplier-weighted constraint curvature; where that makes it
        # overestimate the curvature, full steps shrink geometrically along one direction. The
        # parabola through F(0), F'(0), F(1) then has its minimum beyond 1: try it (one
        # evaluation) and keep it if it is better.
        curv = trial.F - merit.F - slope
        if curv > 0:
            a_star = min(-slope / (2.0 * curv), ls.max_extrapolation)
            if a_star > 1.5 and ls.cap_at_release:  # not beyond where an active row is released
                a_star = min(a_star, _release(merit, trial))
            if a_star > 1.5:
                ext = state.trial(merit.ev.x + a_star * dx.reshape(merit.ev.x.shape))
                if ext.F < trial.F:
                    return ext.complete(), a_star
    return trial.complete(), 1.0


def _release(merit: Merit, full: Merit) -> float:
    """The step length beyond 1 at which the first inequality row active at the full step
    leaves the active set, its shifted residual ``g + λ/(2μ)`` linear in the step length
    between ``α = 0`` and ``α = 1`` (``inf`` when none leaves).

    The parabola that the extrapolation minimises holds only while the active rows stay
    active: an extrapolated step that releases them (a contact point carried off the surface
    of an obstacle) leaves the next Gauss–Newton model without them, and its full step then
    drives those points back in (a crawl of tiny and extrapolated steps in turn)."""
    release = np.inf
    for te, r0, r1 in zip(merit.ev.terms, merit.res, full.res, strict=True):
        if te.term.kind != "ineq":
            continue
        # active at α = 1 and falling towards 0; there r0 > r1 > 0, so the merit's residuals
        # max(0, g + λ/(2μ)) are the shifted residuals themselves
        leaving = (r1 > 0.0) & (r0 > r1)
        if leaving.any():
            a0 = r0[leaving]
            release = min(release, float(_min(a0 / (a0 - r1[leaving]), axis=None)))
    return release


def _armijo(merit: Merit, trial: Merit, alpha: float, slope: float, armijo: float) -> bool:
    return trial.F <= merit.F + armijo * alpha * slope


def _backtrack(
    state: SolverState, merit: Merit, dx: Array, slope: float, full: Merit
) -> tuple[Merit, float] | None:
    """The longest passing step ``2^-k``, ``1 ≤ k < max_backtracks``, after the full step
    failed. Halving from 1 tests every length; with the ``skip_halvings`` speed-up the search
    starts at the length :func:`_predicted_exponent` gives, then walks to longer lengths while
    they pass (or to shorter ones until one passes). Either way the accepted length is the
    longest of the lengths that pass the Armijo test whenever they form an interval (the usual
    case); the prediction only saves trial points."""
    ls = state.options.line_search
    k_max = ls.max_backtracks - 1
    shape = merit.ev.x.shape

    def test(k: int) -> Merit | None:
        trial = state.trial(merit.ev.x + 0.5**k * dx.reshape(shape))
        return trial if _armijo(merit, trial, 0.5**k, slope, ls.armijo) else None

    if k_max < 1:
        return None
    k = 1
    if speedups.current().skip_halvings:
        k = _predicted_exponent(state, merit, full, slope, k_max)
    found = test(k)
    if found is not None:
        while k > 1:  # 2^-k passes: the longest passing length is 2^-k or longer
            longer = test(k - 1)
            if longer is None:
                break
            found, k = longer, k - 1
        return found.complete(), 0.5**k
    for j in range(k + 1, k_max + 1):
        found = test(j)
        if found is not None:
            return found.complete(), 0.5**j
    return None


def _predicted_exponent(
    state: SolverState, merit: Merit, full: Merit, slope: float, k_max: int
) -> int:
    """The smallest ``k`` in ``1..k_max`` whose length ``2^-k`` passes the Armijo test under
    a model of ``F`` along the step (1 when none does, or ``F(1)`` is not finite).

    The model is the parabola through ``F(0)``, ``F'(0)`` and ``F(1)`` without the inequality
    rows that the full step newly violates, plus those rows' penalty with each residual linear
    in the step length (``μ·max(0, a₀ + α(a₁ − a₀))²``: zero until the row becomes active).
    A full step rejected for driving rows deep into a constraint (``F(1)`` thousands of times
    ``F(0)``) is then predicted to pass just beyond where the first of them becomes active,
    where the parabola alone would predict a length several halvings too short."""
    F0 = merit.F
    if not np.isfinite(full.F):
        return 1
    new_penalty = 0.0
    starts: list[Array] = []
    ends: list[Array] = []
    for te, r0, r1 in zip(merit.ev.terms, merit.res, full.res, strict=True):
        if te.term.kind != "ineq":
            continue
        new = (r1 > 0.0) & (r0 <= 0.0)
        if not new.any():
            continue
        a1 = r1[new]
        starts.append(state.shifted(te)[new])
        ends.append(a1)
        new_penalty += state.mu * float(_sum(a1 * a1, axis=None))
    curv = full.F - new_penalty - F0 - slope
    alphas = 0.5 ** np.arange(1, k_max + 1)
    model = F0 + slope * alphas + curv * alphas * alphas
    if starts:
        a0, a1 = np.concatenate(starts), np.concatenate(ends)
        lin = np.maximum(a0[None, :] + alphas[:, None] * (a1 - a0)[None, :], 0.0)
        model += state.mu * _sum(lin * lin, axis=1)
    passing = np.flatnonzero(model <= F0 + state.options.line_search.armijo * alphas * slope)
    return int(passing[0]) + 1 if passing.size else 1


def gauss_newton_step(
    state: SolverState, merit: Merit, grad: Array, gnorm: float
) -> tuple[Merit, float] | None:
    """One accepted damped Gauss–Newton step from ``merit``, or ``None`` when none is found.

    A failed line search raises the damping (×10) and tries again; an accepted step lowers
    it (÷3) after a full step and raises it (×3) after a shortened one.
    """
    d = state.options.damping
    ab = merit.gauss_newton_matrix()
    while True:
        dx = damped_direction(state, ab, grad)
        if dx is None:
            return None
        state.iterations += 1
        accepted = line_search(state, merit, dx, grad, gnorm)
        if accepted is not None:
            alpha = accepted[1]
            state.damping = (
                max(state.damping / 3.0, d.min) if alpha >= 1.0 else min(state.damping * 3.0, d.max)
            )
            return accepted[0], float(_max(np.abs(alpha * dx), axis=None))
        state.damping = min(state.damping * 10.0, d.max)
        if state.damping >= d.max or not state.iterations_left():
            return None


def inner_solve(state: SolverState, ev: Evaluation, inner_tol: float) -> Evaluation:
    """Minimise ``F`` at fixed multipliers and penalties, from ``ev``, to relative
    stationarity ``inner_tol``; returns the last accepted evaluation."""
    term = state.options.termination
    merit = Merit(ev, state)
    for _ in range(term.max_inner):
        grad, scale = merit.gradient()
        gnorm = float(_max(np.abs(grad), axis=None, initial=0.0))
        if gnorm <= inner_tol * max(scale, gnorm) or gnorm == 0.0:
            break
        if not state.iterations_left():
            break
        step = gauss_newton_step(state, merit, grad, gnorm)
        if step is None:
            log.debug("inner: no acceptable step (|g| %.3e, F %.17g)", gnorm, merit.F)
            break
        trial, step_size = step
        log.debug(
            "inner: |g| %.3e rel %.3e F %.17g -> %.17g",
            gnorm,
            gnorm / max(scale, 1e-300),
            merit.F,
            trial.F,
        )
        merit = trial
        if step_size <= term.tol_step:
            break
    return merit.ev.complete()  # all Jacobian rows (the accepted points may have some only)


def initial_multipliers(
    problem: MotionProblem, given: Mapping[str, object] | None
) -> tuple[dict[str, Array], dict[str, Array]]:
    """Zero multipliers per constraint term, overwritten by ``given`` (a warm start)."""
    lam = {
        t.name: np.zeros((t.times.size, t.feature.dim)) for t in problem.terms if t.kind == "ineq"
    }
    kap = {t.name: np.zeros((t.times.size, t.feature.dim)) for t in problem.terms if t.kind == "eq"}
    for tname, val in check_multiplier_names(problem, given).items():
        store = lam if tname in lam else kap
        arr = as_float_array(val, f"multipliers[{tname!r}]", store[tname].shape)  # type: ignore[arg-type]
        store[tname] = np.maximum(arr, 0.0) if store is lam else arr
    return lam, kap
