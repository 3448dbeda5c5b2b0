"""The estimator's iterations: Levenberg–Marquardt on the likelihood with Newton on the KKT
conditions per demonstration (from the one-step start of :mod:`.start`), reweighting,
uncertainty and the result."""

from __future__ import annotations

import logging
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
from .demo import DemoData, DemoReduction
from .lm import LMStep, lm_step
from .newton import DemoState, demo_reduction, forward_state
from .noise import NoiseEstimate
from .resolution import SOLVE_PRECISION
from .samples import RecordedSamples
from .start import TrialRejected, fit_one_step, reduce_all
from .state import FitSetup, FitState
from .timing import TimedSamples
from .verdict import too_low

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
#: Newton steps at most of the first solve after the fixed-point start (it has a fallback)
FIXED_POINT_NEWTON = 12


def residual_sigma(setup: FitSetup, state: FitState, floor: float) -> Array:
    """Per joint ``sqrt(Σ (x̃ − x̂)² / dof)`` [rad], ``(n,)``, at least ``floor``;
    ``dof = (Σ N_d − (q − 1))/n`` per joint (``q`` fitted parameters). ``x̃ − x̂`` is taken
    where the noise is independent (:meth:`DemoData.residual`: at the recording's samples
    for a demonstration interpolated from a sparser recording), ``N_d`` its values
    (:func:`independent`: a run of an encoder's repeated count as one)."""
    data = setup.data
    n = data[0].x.shape[1]
    res = [d.residual(lin.x + s.dx) for d, lin, s in zip(data, state.lins, state.sols, strict=True)]
    sq = sum(np.sum(r**2, axis=0) for r in res)
    dof = max((sum(map(independent, data)) - fitted_count(setup)) / n, 1.0)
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
    sig = residual_sigma(setup, state, setup.opt.sigma_floor)
    if float(np.max(np.abs(np.log(sig / noise.sigma)))) <= np.log(1.25):
        return setup, state
    # the residual's level; what the estimate found of the sensor (counts, AR(1)) stays
    new = replace(noise, sigma=sig, covariance=np.diag(sig**2), source="residual", per_joint=True)
    whiten = np.diag(1.0 / sig)
    refit_setup = replace(setup, noise=new, data=[replace(d, whiten=whiten) for d in setup.data])
    try:
        refit = iterate(refit_setup, reduce_state(refit_setup, state), one_step=False)
    except LearningError as exc:  # keep the fit under the difference-based noise model
        log.warning("robust: the refit with the residual's noise level failed (%s); kept", exc)
        return setup, state
    return refit_setup, state.continued_by(refit)


def fitted_count(setup: FitSetup) -> int:
    """The fitted parameters: θ's on the simplex and every recording's timing."""
    return int(setup.fit.sum()) - 1 + sum(d.timing_parameters for d in setup.data)


def misfit_dof(setup: FitSetup) -> int:
    """Degrees of freedom of the misfit: the values compared (where the noise is independent,
    :func:`independent`) less the fitted parameters (θ on the simplex, the recordings'
    timing; at least 1)."""
    return max(sum(map(independent, setup.data)) - fitted_count(setup), 1)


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
    dof = misfit_dof(setup)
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
    sigma, x_tol = newton_tolerance(setup)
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


def newton_tolerance(setup: FitSetup) -> tuple[float, float]:
    """The smallest noise level σ [rad] and the Newton tolerance ``opt.x_tol·σ``, at least
    1e-10 rad: the banded solves' own precision (a Newton step cannot shrink below it)."""
    sigma = float(np.min(setup.noise.sigma))
    return sigma, max(setup.opt.x_tol * sigma, SOLVE_PRECISION)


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


def robot_ordered(
    problems: Sequence[MotionProblem], demos: Sequence[Demonstration]
) -> list[Demonstration]:
    """Each demonstration checked against its problem (:meth:`Demonstration.check`: T, n,
    joint names, prefix, environment) and with its columns in the robot's joint order: the
    noise is estimated per column of ``x`` (:func:`~.noise.estimate_noise`), and a
    demonstration whose ``joint_names`` order its columns otherwise would give each joint
    another joint's σ̂. (The import writes the robot's order, also in the recording's
    metadata.)

    Raises:
        DemonstrationError: a demonstration that does not fit its problem."""
    out = []
    for pb, d in zip(problems, demos, strict=True):
        x, prefix, _ = d.check(pb)
        joints = tuple(pb.robot.joint_names)
        if d.joint_names is not None and d.joint_names != joints:
            d = d.copy(x=x, prefix=None if d.prefix is None else prefix, joint_names=joints)
        out.append(d)
    return out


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
