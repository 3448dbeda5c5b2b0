"""The estimator's iterations: Levenberg–Marquardt on the likelihood with Newton on the KKT
conditions per demonstration (from the one-step start of :mod:`.start`), reweighting,
uncertainty and the result."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ... import progress
from ...demos import Demonstration
from ...errors import LearningError
from ...problem import MotionProblem
from ..learner import demonstrations
from .demo import DemoData, DemoReduction, multipliers_by_term
from .lm import LMStep, lm_step
from .newton import DemoState, demo_reduction, forward_state
from .noise import NoiseEstimate
from .result import RobustDemoFit, RobustResult
from .samples import RecordedSamples
from .start import TrialRejected, fit_one_step, reduce_all
from .state import FitSetup, FitState
from .timing import TimedSamples
from .verdict import Misfit, misfit_verdict, too_low

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
#: Newton steps at most of the first solve after the fixed-point start (it has a fallback)
FIXED_POINT_NEWTON = 12
#: what the verdict adds when the fit started from the forward solver's motions
FROM_FORWARD = (
    "Newton on the KKT conditions found no optimal motion of the family near the recordings "
    "from any start; the fit started from the forward solver's motions: the demonstrations "
    "are far from every optimum of these features, as with a richer cost, a teacher that is "
    "not optimal, or noise far beyond what the motion's nonlinearity allows"
)


def _residual_sigma(setup: FitSetup, state: FitState, floor: float) -> Array:
    """Per joint ``sqrt(Σ (x̃ − x̂)² / dof)`` [rad], ``(n,)``, at least ``floor``;
    ``dof = (Σ N_d − (q − 1))/n`` per joint (``q`` fitted parameters). ``x̃ − x̂`` is taken
    where the noise is independent (:meth:`DemoData.residual`: at the recording's samples
    for a demonstration interpolated from a sparser recording), ``N_d`` its values
    (:func:`independent`: a run of an encoder's repeated count as one)."""
    data = setup.data
    n = data[0].x.shape[1]
    res = [d.residual(lin.x + s.dx) for d, lin, s in zip(data, state.lins, state.sols, strict=True)]
    sq = sum(np.sum(r**2, axis=0) for r in res)
    dof = max((sum(map(independent, data)) - _fitted(setup)) / n, 1.0)
    return np.maximum(np.sqrt(np.asarray(sq) / dof), floor)


def reweight(setup: FitSetup, state: FitState) -> tuple[FitSetup, FitState]:
    """Refit with the residual's per-joint noise level when the difference-based estimate is
    off by more than 25 % (smooth-motion content inflates differences on coarse grids).

    Args:
        setup: the fit's inputs, whitened with the difference-based noise estimate.
        state: the converged fit under that estimate.

    Returns:
        ``(setup, state)`` unchanged when the estimate is within 25 % (or when the refit
        fails: logged as a warning); else the setup with the residual noise model (and data
        whitened with it) and the refitted state, whose iterations and history continue the
        given state's.
    """
    noise = setup.noise
    sig = _residual_sigma(setup, state, setup.opt.sigma_floor)
    if float(np.max(np.abs(np.log(sig / noise.sigma)))) <= np.log(1.25):
        return setup, state
    new = NoiseEstimate(
        sig,
        np.diag(sig**2),
        "residual",
        True,
        noise.samples,
        noise.order,
        noise.recorded,
        noise.steps,
        noise.rounding,
        noise.ar,
        noise.ar_rests,
    )
    whiten = np.diag(1.0 / sig)
    refit_setup = replace(setup, noise=new, data=[replace(d, whiten=whiten) for d in setup.data])
    try:
        refit = iterate(refit_setup, reduce_state(refit_setup, state), one_step=False)
    except LearningError as exc:  # keep the fit under the difference-based noise model
        log.warning("robust: the refit with the residual's noise level failed (%s); kept", exc)
        return setup, state
    return refit_setup, state.continued_by(refit)


def _fitted(setup: FitSetup) -> int:
    """The fitted parameters: θ's on the simplex and every recording's timing."""
    return int(setup.fit.sum()) - 1 + sum(d.timing_parameters for d in setup.data)


def _dof(setup: FitSetup) -> int:
    """Degrees of freedom of the misfit: the values compared (where the noise is independent,
    :func:`independent`) less the fitted parameters (θ on the simplex, the recordings'
    timing; at least 1)."""
    return max(sum(map(independent, setup.data)) - _fitted(setup), 1)


def independent(d: DemoData) -> int:
    """The independent values ``d`` compares: :attr:`DemoData.compared`, an encoder's run of
    a repeated count as one (:attr:`TimedSamples.independent`)."""
    return d.samples.independent if isinstance(d.samples, TimedSamples) else d.compared


def rescale_given(setup: FitSetup, state: FitState) -> FitState:
    """Refit at the residual's noise level when a given σ is far larger than the data's
    noise (``χ²/dof`` below :func:`~.verdict.too_low`).

    θ̂ does not depend on the scale of σ, but the fit's tolerances do (the Newton tolerance
    is ``x_tol·σ``, the stop a χ² decrease of ``chi2_tol``): with σ 1000× the noise, plain
    inverse KKT's start already has ``χ² ≈ 1e-3`` and was returned unchanged. The refit
    whitens with the given covariance scaled by ``χ²/dof``; the caller keeps the given
    setup, so θ's standard deviations stay those of the given σ (the verdict says they are
    too pessimistic).

    Returns:
        ``state`` unchanged (also when the refit fails: logged as a warning), or the refitted
        state, whose iterations and history continue the given state's.
    """
    noise = setup.noise
    dof = _dof(setup)
    ratio = float(sum(r.misfit for r in state.reds)) / dof
    if noise.source not in ("given", "covariance") or not ratio < too_low(dof):
        return state
    s = max(np.sqrt(ratio), setup.opt.sigma_floor / float(np.min(noise.sigma)))
    scaled_noise = replace(noise, sigma=noise.sigma * s, covariance=noise.covariance * s**2)
    scaled = replace(
        setup, noise=scaled_noise, data=[replace(d, whiten=d.whiten / s) for d in setup.data]
    )
    try:
        refit = iterate(scaled, reduce_state(scaled, state), one_step=False)
    except LearningError as exc:
        log.warning("robust: the refit at the residual's noise level failed (%s); kept", exc)
        return state
    return state.continued_by(refit)


def iterate(
    setup: FitSetup,
    state: FitState,
    one_step: bool = True,
    strict_start: bool = True,
    fixed_point: bool = True,
    started: bool = False,
    forward: Sequence[Array] | None = None,
) -> FitState:
    """Levenberg–Marquardt on ``Φ(θ) = Σ_d ‖x*_d(θ) − x̂_d‖²_{Σ⁻¹}`` over the simplex.

    Every trial θ gets ``x*_d(θ)`` by Newton on the KKT conditions from the current point
    (:func:`demo_reduction`, a few banded factorisations, no forward solver), so the
    misfit is the likelihood itself and the Gauss–Newton model uses the exact sensitivities.
    Stops when the model predicts a misfit decrease below ``opt.chi2_tol`` (θ then moves by a
    small fraction of its standard deviation).

    Args:
        setup: the fit's inputs.
        state: the start: θ with the reductions and solutions of one Newton step from ``x̂``
            (its iteration counters are not used).
        one_step: run the one-step start first (when ``opt.one_step_start``).
        strict_start: refuse a start whose Newton solve lands far from the one-step
            prediction (see :func:`_first_solve`).
        fixed_point: the one-step start by fixed-point iterations (else by
            Levenberg–Marquardt with the exact derivative, see :func:`fit_one_step`).
        started: ``state`` is already a one-step start (made with ``fixed_point``): the
            first solve is checked as if ``one_step`` had made it.
        forward: per demonstration the forward solver's optimal motion at ``state``'s θ from
            its recording (:func:`~.newton.forward_motion`): a demonstration whose first
            Newton solve fails starts again there (see :func:`_solve_all`).

    Returns:
        The fitted state: its iterations, convergence and history are this run's.

    Raises:
        LearningError: a bad start (with ``strict_start``) or a singular KKT system.
    """
    opt = setup.opt
    sigma, x_tol = _newton_tolerance(setup)
    samples = sum(d.compared for d in setup.data)
    idx = np.flatnonzero(setup.fit)
    theta, reds, states = _first_solve(
        setup, state, x_tol, one_step, strict_start, fixed_point, started, forward
    )
    f0 = sum(r.misfit for r in reds)
    history: list[dict[str, float]] = []
    mu, nu, converged, it = 1e-4, 2.0, False, 0
    solved_to = x_tol  # the Newton tolerance the current solutions met

    def evaluate(th: Array, decrease: float) -> tuple[float, Any]:
        tol = _trial_tolerance(x_tol, sigma, decrease, f0, samples)
        try:
            trial = _solve_all(setup, th, states, tol, reject_above=f0)
        except LearningError as exc:
            log.debug("robust: trial θ rejected (%s)", exc)
            return np.inf, None
        return sum(r.misfit for r in trial[0]), (*trial, tol)

    for it in progress.track(range(1, opt.max_iterations + 1), "robust fit", unit="it"):
        step = lm_step(reds, idx, theta, f0, mu, nu, opt.chi2_tol, evaluate)
        mu, nu = step.mu, step.nu
        if step.status == "accepted":
            history.append(_history_entry(it, step, f0, theta))
            theta, (reds, states, solved_to), f0 = step.theta, step.trial, step.f
            continue
        if solved_to > x_tol:  # stopped on inexact solutions: solve exactly, test again
            reds, states = _solve_all(setup, theta, states, x_tol)
            f0, solved_to = sum(r.misfit for r in reds), x_tol
            continue
        converged = step.status == "converged" or bool(
            history and history[-1]["gain"] <= opt.chi2_tol
        )
        break
    if solved_to > x_tol:  # iteration limit on inexact solutions
        reds, states = _solve_all(setup, theta, states, x_tol)
    lins = [s.lin for s in states]
    sols = [s.sol for s in states]
    return FitState(theta, lins, list(reds), sols, it, converged, history, False)


def _history_entry(it: int, step: LMStep, f0: float, theta: Array) -> dict[str, float]:
    """One accepted Levenberg–Marquardt step for :attr:`RobustResult.history`."""
    return {
        "iteration": it,
        "misfit": step.f,
        "gain": f0 - step.f,
        "ratio": step.ratio,
        "mu": step.mu_tried,
        "dtheta": float(np.max(np.abs(step.theta - theta))),
    }


def _newton_tolerance(setup: FitSetup) -> tuple[float, float]:
    """The smallest noise level σ [rad] and the Newton tolerance ``opt.x_tol·σ``, at least
    1e-10 rad: the banded solves' own precision (a Newton step cannot shrink below it)."""
    sigma = float(np.min(setup.noise.sigma))
    return sigma, max(setup.opt.x_tol * sigma, 1e-10)


def _trial_tolerance(x_tol: float, sigma: float, decrease: float, f0: float, samples: int) -> float:
    """Newton tolerance [rad] for a trial θ whose predicted misfit decrease is ``decrease``.

    A trial only has to tell whether the misfit falls, so its solutions may be inexact by
    ``δx`` as long as the misfit error, at most ``2·sqrt(f0·samples)·δx/σ`` (Cauchy–Schwarz over
    the whitened residuals), stays below a tenth of the predicted decrease; never tighter than
    ``x_tol``, never looser than a tenth of σ. Far from the optimum (large decreases) one Newton
    step per trial suffices; near it the tolerance is ``x_tol``.
    """
    loose = 0.1 * decrease * sigma / (2.0 * np.sqrt(max(f0, 1.0) * samples))
    return float(min(max(x_tol, loose), 0.1 * sigma))


def _first_solve(
    setup: FitSetup,
    state: FitState,
    x_tol: float,
    one_step: bool,
    strict_start: bool,
    fixed_point: bool = True,
    started: bool = False,
    forward: Sequence[Array] | None = None,
) -> tuple[Array, list[DemoReduction], list[DemoState]]:
    """The one-step start (when enabled), then Newton to ``x*(θ)`` from the recordings.

    Returns:
        θ ``(p,)`` after the one-step start, and per demonstration the reduction and the
        Newton state at ``x*(θ)`` (``x_tol`` [rad] the Newton step tolerance).

    Raises:
        LearningError: with ``strict_start``, Newton went to a distant KKT point (another
            local minimum): the start is bad and the caller tries the next one.
    """
    with_start = setup.opt.one_step_start and one_step
    if with_start:
        state = fit_one_step(setup, state, fixed_point)
    started = started or with_start
    predicted = sum(r.misfit for r in state.reds)
    states = [DemoState(lin, sol) for lin, sol in zip(state.lins, state.sols, strict=True)]
    # a fixed-point start has a fallback: give up sooner (successful solves take <= 9 steps);
    # not the refit of the reweighting, nor any solve without a start after it
    cap = FIXED_POINT_NEWTON if started and fixed_point and strict_start else None
    samples = sum(d.compared for d in setup.data)
    far = (
        max(10.0 * predicted, 100.0 * samples) if strict_start and (one_step or started) else np.inf
    )
    reds, states = _solve_all(setup, state.theta, states, x_tol, True, cap, far, forward=forward)
    return state.theta, reds, states


def _solve_all(
    setup: FitSetup,
    theta: Array,
    states: Sequence[DemoState],
    x_tol: float,
    first: bool = False,
    max_newton: int | None = None,
    far: float = np.inf,
    reject_above: float = np.inf,
    forward: Sequence[Array] | None = None,
) -> tuple[list[DemoReduction], list[DemoState]]:
    """:func:`demo_reduction` for every demonstration (independent given θ: a map).

    ``first``: the solve from the recordings (globalised, more Newton steps allowed: 30, or
    ``max_newton``). ``far``: a misfit bound; once the demonstrations solved so far exceed it
    (the total would), the start is bad (:class:`LearningError`, the remaining ones are not
    solved). ``reject_above``: a trial's bound, the current misfit: once reached the trial is
    rejected (:class:`TrialRejected`; the full sum would reject it too). ``forward``: per
    demonstration the forward solver's optimal motion at ``θ`` from its recording; a
    demonstration whose Newton solve fails starts again there (:func:`~.newton.forward_state`:
    demonstrations far from every KKT point of this feature family, e.g. of a richer cost)."""
    steps = max_newton or (30 if first else 8)
    reds, out, total = [], [], 0.0
    for k, (d, s) in enumerate(zip(setup.data, states, strict=True)):
        try:
            r, st = demo_reduction(
                d.problem, d, theta, s, setup.settings, x_tol, steps, False, first
            )
        except LearningError as err:  # also UndeterminedMotion: Newton found a saddle
            if forward is None:
                raise
            log.info("%s; starting from the forward solver's motion instead", err)
            s = forward_state(d, forward[k], theta, setup.settings)
            r, st = demo_reduction(d.problem, d, theta, s, setup.settings, x_tol, steps)
        reds.append(r)
        out.append(st)
        total += r.misfit
        if total >= reject_above:
            raise TrialRejected(total, len(reds), len(states), reject_above)
        if total > far:
            raise LearningError(
                f"the optimal motions for the starting θ are far from the demonstrations "
                f"(misfit {total:.3g} after {len(reds)} of {len(states)}, bound {far:.3g}: "
                "10× the one-step start's prediction)"
            )
    return reds, out


def reduce_state(setup: FitSetup, state: FitState, fisher: bool = False) -> FitState:
    """``state`` with its reductions and solutions redone at its θ (:func:`reduce_all` with
    its linearisations, warm-started from its solutions); ``fisher``: with the Fisher
    information."""
    reds, sols = reduce_all(
        setup.problem, state.lins, setup.data, state.theta, state.sols, setup.settings, fisher
    )
    return replace(state, reds=reds, sols=sols)


def load_demos(demos: Sequence[Demonstration | str | Path] | Demonstration) -> list[Demonstration]:
    """The demonstrations as objects, as :func:`ikkt.learn` takes them
    (:func:`ikkt.learning.learner.demonstrations`: one or a list, objects or file paths)."""
    return demonstrations(demos)


def demo_data(
    problems: Sequence[MotionProblem],
    demos: Sequence[Demonstration],
    noise: NoiseEstimate,
    recorded: Sequence[RecordedSamples | TimedSamples | None] | None = None,
) -> list[DemoData]:
    """Each demonstration checked against its problem (``problems[i]`` for ``demos[i]``),
    with its recorded samples (``recorded[i]``, default none)."""
    L = sla.cholesky(noise.covariance, lower=True)
    whiten = sla.solve_triangular(L, np.eye(problems[0].n), lower=True)
    out = []
    recs = list(recorded) if recorded is not None else [None] * len(demos)
    for pb, d, r in zip(problems, demos, recs, strict=True):
        x, prefix, env = d.check(pb)
        if isinstance(r, TimedSamples) and r.k != prefix.shape[0]:
            r = replace(r, k=int(prefix.shape[0]))  # the problem's prefix (the file had none)
        out.append(DemoData(d.name, np.asarray(x, dtype=float), prefix, env, whiten, pb, r))
    return out


def mark_unidentifiable(
    sets: Sequence[Sequence[DemoReduction]],
    names: Sequence[str],
    fit: NDArray[np.bool_],
    reasons: dict[str, str],
) -> None:
    """Parameters whose trajectory sensitivity is zero at every demonstration leave the fit.

    ``sets``: the reductions at one or more θ; a parameter leaves only when it is inert at
    every one of them."""
    rel = np.zeros(len(names))
    for one in sets:
        F = sum((r.fisher for r in one), np.zeros((len(names), len(names))))
        d = np.sqrt(np.clip(np.diag(F), 0.0, None))
        top = float(np.max(d[fit], initial=0.0))
        if top > 0.0:
            rel = np.maximum(rel, d / top)
    for j, nm in enumerate(names):
        if fit[j] and not rel[j] > 1e-6:
            fit[j] = False
            reasons[nm] = (
                "changing it does not move any optimal trajectory (the active constraints "
                f"absorb its gradient; sensitivity {rel[j]:.1e} of the largest)"
            )
    if not np.any(fit):
        raise LearningError("no parameter changes the optimal trajectories: nothing to learn")


def tangent_covariance(F: Array, fit: NDArray[np.bool_]) -> Array:
    """``B (BᵀFB)⁻¹ Bᵀ`` over the fitted parameters, ``B`` a basis of ``{Σδθ = 0}``."""
    p = F.shape[0]
    idx = np.flatnonzero(fit)
    cov = np.zeros((p, p))
    if idx.size < 2:
        return cov
    B = sla.null_space(np.ones((1, idx.size)))
    Ft = B.T @ F[np.ix_(idx, idx)] @ B
    inv = np.linalg.pinv(0.5 * (Ft + Ft.T), rcond=1e-13, hermitian=True)
    cov[np.ix_(idx, idx)] = B @ inv @ B.T
    return cov


def finish(
    setup: FitSetup,
    state: FitState,
    *,
    reference: NoiseEstimate,
    theta_start: dict[str, float],
    unidentifiable: dict[str, str],
    t0: float,
    unrecovered: Sequence[str] = (),
) -> RobustResult:
    """The result of a finished fit.

    Args:
        setup: the fit's inputs (its noise model the one the fit was whitened with).
        state: the fitted state, its reductions with the Fisher information.
        reference: the model-free noise estimate (or the given σ) the misfit is judged by.
        theta_start: plain inverse KKT's θ by name (uniform θ when plain was not used).
        unidentifiable: the parameters left out of the fit, with the reason.
        t0: :func:`time.perf_counter` at the start of learning [s].
        unrecovered: names of demonstrations interpolated from sparser recordings whose
            samples could not be recovered (their misfit is on the grid, correlated).
    """
    problem, opt, fit = setup.problem, setup.opt, setup.fit
    theta = snap_zeros(state.theta)
    reds = state.reds
    names = problem.parameters
    p = len(names)
    F = sum((r.fisher for r in reds), np.zeros((p, p)))
    cov = tangent_covariance(F, fit)
    var = np.clip(np.diag(cov), 0.0, None)
    std = np.where(fit, np.sqrt(var), np.nan)
    fits, m = _judge(setup, state, reference, unrecovered)
    verdict, too_large = misfit_verdict(m)
    if state.from_forward and not m.explained:
        verdict += f" ({FROM_FORWARD})"
    return RobustResult(
        parameters=names,
        theta=dict(zip(names, map(float, theta), strict=True)),
        theta_vector=theta.copy(),
        std=dict(zip(names, map(float, std), strict=True)),
        covariance=cov,
        crb_rms=float(np.sqrt(np.mean(var[fit]))) if np.any(fit) else float("nan"),
        fisher=F,
        noise=setup.noise,
        noise_reference=reference,
        sigma_model=m.sigma_model,
        misfit=float(m.misfit),
        dof=int(m.dof),
        explained=bool(m.explained),
        verdict=verdict,
        unsupported=[
            nm
            for j, nm in enumerate(names)
            if fit[j] and (theta[j] <= 0.0 or theta[j] < opt.support_sigmas * std[j])
        ],
        unidentifiable=dict(unidentifiable),
        fitted=tuple(nm for j, nm in enumerate(names) if fit[j]),
        theta_start=theta_start,
        demos=fits,
        iterations=state.iterations,
        converged=state.converged,
        seconds=time.perf_counter() - t0,
        evaluations=float(np.mean([lin.evaluations for lin in state.lins])),
        exact=state.exact,
        history=state.history,
        sigma_too_large=too_large,
        from_forward=state.from_forward,
        residual_correlation=m.correlation,
        correlated=m.correlated and not state.exact,
    )


def _judge(
    setup: FitSetup, state: FitState, reference: NoiseEstimate, unrecovered: Sequence[str]
) -> tuple[list[RobustDemoFit], Misfit]:
    """The per-demonstration fits and what the verdict is made of (χ²/dof against the
    reference, where the noise is independent)."""
    fits, chi2 = _demo_fits(setup, state, reference)
    dof = _dof(setup)
    misfit = chi2 / dof
    # exact demonstrations satisfy the KKT conditions of θ: explained whatever the (tiny,
    # floor-limited) difference-based σ̂ makes of their optimisation error
    explained = state.exact or misfit <= setup.opt.misfit_threshold
    # Σ_d ρ_d·χ²_d / Σ_d χ²_d: the pooled lag-1 products over the pooled squares
    rho = sum(f.residual_correlation * f.chi2 for f in fits) / max(chi2, 1e-300)
    return fits, Misfit(
        misfit,
        dof,
        explained,
        state.exact,
        reference,
        _residual_sigma(setup, state, 0.0),
        tuple(unrecovered),
        sum(f.recorded for f in fits),
        float(rho),
        sum(f.samples for f in fits) * setup.problem.n,
    )


#: θ entries below this share of the largest are the simplex solver's rounding, reported as 0
ZERO_SHARE = 1e-12


def snap_zeros(theta: Array) -> Array:
    """``theta`` with entries below :data:`ZERO_SHARE` of its largest set to 0 (renormalised
    to ``Σθ = 1``): the simplex solves leave rounding of ≈ 1e-14 on parameters at the bound,
    and a weight of 1e-14 beside weights of order 1 makes the forward problem numerically
    singular without being zero (the PR2 drawer with robust's θ: 2000 iterations, KKT 1.0,
    against 11 iterations with the exact zeros)."""
    out = np.where(theta > ZERO_SHARE * float(np.max(theta, initial=0.0)), theta, 0.0)
    total = float(out.sum())
    return out / total if total > 0 else theta.copy()


def _dropped(d: DemoData) -> list[dict[str, Any]]:
    """The samples of ``d`` left out as glitches, JSON-ready (:attr:`RobustDemoFit.dropped`)."""
    if not isinstance(d.samples, TimedSamples):
        return []
    names = d.problem.robot.joint_names
    return [{"time_s": t, "joint": names[j], "sigmas": z} for t, j, z in d.samples.dropped]


def lag_correlation(w: Array) -> float:
    """Lag-1 autocorrelation of the whitened residual ``w`` ``(N, n)`` along its samples,
    pooled over the joints: ``Σ w_t·w_{t+1} / Σ w_t²`` (0 with fewer than 3 samples or a
    zero residual). White noise gives ≈ 0 (within ±2/√(N·n)); filtered readings, an
    encoder's repeated counts, an offset or a motion the features lack give much more."""
    if w.shape[0] < 3:
        return 0.0
    den = float(np.sum(w * w))
    return float(np.sum(w[1:] * w[:-1]) / den) if den > 0 else 0.0


def _demo_fits(
    setup: FitSetup, state: FitState, reference: NoiseEstimate
) -> tuple[list[RobustDemoFit], float]:
    """Per-demonstration fit against the reference noise level, and the total χ² (both where
    the noise is independent, :meth:`DemoData.residual`)."""
    L = sla.cholesky(reference.covariance, lower=True)
    whiten = sla.solve_triangular(L, np.eye(setup.problem.n), lower=True)
    sig_rms = float(np.sqrt(np.mean(reference.sigma**2)))
    fits, chi2 = [], 0.0
    for d, lin, s in zip(setup.data, state.lins, state.sols, strict=True):
        x = lin.x + s.dx
        e = d.residual(x)
        w = e @ whiten.T
        c2 = float(np.sum(w**2))
        chi2 += c2
        rms = float(np.sqrt(np.mean(e * e)))
        ineq = lin.inequality & s.active
        fits.append(
            RobustDemoFit(
                name=d.name,
                x=x,
                rms=rms,
                rms_over_sigma=rms / sig_rms,
                chi2=c2,
                multipliers=multipliers_by_term(d.problem, lin, s.lam),
                n_active=int(s.active.sum()),
                max_violation=lin.violation,
                min_inequality_multiplier=float(np.min(s.lam[ineq], initial=np.inf)),
                samples=int(e.shape[0]),
                recorded=d.samples is not None,
                onset_s=d.samples.onset if isinstance(d.samples, TimedSamples) else None,
                duration_s=d.samples.duration if isinstance(d.samples, TimedSamples) else None,
                dropped=_dropped(d),
                residual_correlation=lag_correlation(w),
            )
        )
    return fits, chi2
