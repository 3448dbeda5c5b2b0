"""The result of a robust fit: θ's uncertainty, the misfit against the reference noise level
and its verdict, and the per-demonstration fits (at the samples where the noise is
independent)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ...evaluation import by_constraint_term
from ...problem import MotionProblem
from .demo import DemoData, Linearisation
from .fit import fitted_count, misfit_dof, newton_tolerance, residual_sigma
from .noise import NoiseEstimate
from .resolution import AtResolution, at_resolution
from .result import RobustDemoFit, RobustResult
from .state import FitSetup, FitState
from .timing import TimedSamples
from .verdict import Misfit, misfit_verdict

Array = NDArray[np.float64]
#: what the verdict adds when the fit started from the forward solver's motions
FROM_FORWARD = (
    "Newton on the KKT conditions found no optimal motion of the family near the recordings "
    "from any start; the fit started from the forward solver's motions: the demonstrations "
    "are far from every optimum of these features, as with a richer cost, a teacher that is "
    "not optimal, or noise far beyond what the motion's nonlinearity allows"
)


#: an eigenvalue of the tangent Fisher matrix at most this share of its largest is a direction
#: of θ the demonstrations carry no information on (:func:`tangent_covariance`)
NO_INFORMATION = 1e-13
#: a parameter whose component in such a direction is at least this share of the direction's
#: largest is not determined by the data: its variance is unbounded
NO_INFORMATION_COMPONENT = 1e-6


def tangent_covariance(F: Array, fit: NDArray[np.bool_]) -> Array:
    """``B (BᵀFB)⁻¹ Bᵀ`` over the fitted parameters, ``B`` a basis of ``{Σδθ = 0}``.

    A direction of the tangent space without information (an eigenvalue of ``BᵀFB`` at most
    :data:`NO_INFORMATION` of the largest: two parameters weighting one feature, or a
    parameter whose feature the constraints fix, kept in the normalisation) has no finite
    bound: the rows and columns of every parameter with a component in it are ``inf`` (a
    pseudo-inverse gave them finite variances, as if only the other directions existed: a
    bound of 1e-7 for two parameters of which only the sum is determined). The other entries
    are the inverse on the informative directions."""
    p = F.shape[0]
    idx = np.flatnonzero(fit)
    cov = np.zeros((p, p))
    if idx.size < 2:
        return cov
    B = sla.null_space(np.ones((1, idx.size)))
    Ft = B.T @ F[np.ix_(idx, idx)] @ B
    w, V = np.linalg.eigh(0.5 * (Ft + Ft.T))
    keep = w > NO_INFORMATION * max(float(w[-1]), 0.0)
    block = B @ ((V[:, keep] / w[keep]) @ V[:, keep].T) @ B.T
    null = np.abs(B @ V[:, ~keep])  # (q, k): the uninformative directions in θ
    if null.size:
        undetermined = np.any(null >= NO_INFORMATION_COMPONENT * null.max(axis=0), axis=1)
        block[undetermined, :] = np.inf
        block[:, undetermined] = np.inf
    cov[np.ix_(idx, idx)] = block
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
        resolution_misfit=None if m.resolution is None else m.resolution.misfit,
        residual_correlation=m.correlation,
        correlated=m.correlated and not state.exact,
        options=opt,
        source_problem=problem,
    )


def _judge(
    setup: FitSetup, state: FitState, reference: NoiseEstimate, unrecovered: Sequence[str]
) -> tuple[list[RobustDemoFit], Misfit]:
    """The per-demonstration fits and what the verdict is made of (χ²/dof against the
    reference, where the noise is independent)."""
    fits, chi2 = _demo_fits(setup, state, reference)
    dof = misfit_dof(setup)
    misfit = chi2 / dof
    # exact demonstrations satisfy the KKT conditions of θ: explained whatever the (tiny,
    # floor-limited) difference-based σ̂ makes of their optimisation error
    explained = state.exact or misfit <= setup.opt.misfit_threshold
    floor = None if explained else _at_resolution(setup, state, reference)
    if floor is not None and floor.misfit <= setup.opt.misfit_threshold:
        explained = True  # exact to the recordings' resolution (:mod:`.resolution`)
    # Σ_d ρ_d·χ²_d / Σ_d χ²_d: the pooled lag-1 products over the pooled squares
    rho = sum(f.residual_correlation * f.chi2 for f in fits) / max(chi2, 1e-300)
    return fits, Misfit(
        misfit,
        dof,
        explained,
        state.exact,
        reference,
        residual_sigma(setup, state, 0.0),
        tuple(unrecovered),
        sum(f.recorded for f in fits),
        float(rho),
        sum(f.samples for f in fits) * setup.problem.n,
        sum(f.reading_filter is not None for f in fits),
        floor,
    )


def _at_resolution(setup: FitSetup, state: FitState, reference: NoiseEstimate) -> AtResolution:
    """The residual against the recordings' resolution (:func:`~.resolution.at_resolution`),
    over the values compared less the fitted parameters."""
    xs = [lin.x + s.dx for lin, s in zip(state.lins, state.sols, strict=True)]
    precision = newton_tolerance(setup)[1]
    return at_resolution(setup.data, xs, precision, fitted_count(setup), reference.steps)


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
                timing_at_bound=isinstance(d.samples, TimedSamples) and d.samples.at_bound,
                reading_filter=_declared(d),
            )
        )
    return fits, chi2


def _declared(d: DemoData) -> str | None:
    """The text of the declared reading filter ``d``'s motion is read through, or ``None``."""
    f = d.samples.filter if isinstance(d.samples, TimedSamples) else None
    return None if f is None else f.spec


def multipliers_by_term(problem: MotionProblem, lin: Linearisation, lam: Array) -> dict[str, Array]:
    """Per constraint term ``(nt, dim)`` multipliers of the candidate rows (0 elsewhere)."""
    term, step, row = lin.rows
    return by_constraint_term(problem, term, step, row, lam)
