"""Robust inverse KKT: θ from noisy, non-optimal demonstrations (errors in variables).

Plain inverse KKT (:func:`ikkt.learn`) minimises the KKT residual at the recorded
``x̂``; with noise that residual is dominated by ``Hε`` (``H`` the Lagrangian Hessian, ``∝ 1/τ⁴``
for an acceleration cost), θ is biased and irrelevant features absorb weight.
:func:`learn_robust` finds the maximum-likelihood θ under Gaussian noise on the joint values::

    min_{θ ∈ Δ}  Φ(θ) = Σ_d ‖x*_d(θ) − x̂_d‖²_{Σ⁻¹},   x*_d(θ): a KKT point of the problem
                                                      (λ_ineq ≥ 0, g ≤ 0) near x̂_d

without a forward solver: ``x*_d(θ)`` is reached by Newton's method on the KKT conditions
(:mod:`ikkt.learning.robust.newton`; each step one evaluation and one banded factorisation of the
time-interleaved KKT matrix, :mod:`ikkt.learning.robust.kkt`, with the exact Lagrangian Hessian from
row Hessians by coloured finite differences and an inner active set for the inequalities),
started from the recording and warm-started across θ. Per demonstration the work is a pure
function (problem, demonstration, θ, state) → ``p``-sized reductions
(:func:`ikkt.learning.robust.newton.demo_reduction`); θ then takes a Levenberg–Marquardt step
over the simplex from their sum (exact active set, :func:`ikkt.learning.qp.simplex_qp`),
with the exact sensitivities ``∂x*/∂θ`` of the KKT system. The iterations start from the
best of plain inverse KKT's θ, uniform θ and their mean, improved by the one-step generalised
least squares ``min Σ_d ‖Newton correction of x̂_d‖²`` (:func:`ikkt.learning.robust.fit.iterate`;
the starts in turn, :mod:`.multistart`).

On exact demonstrations the answer is plain inverse KKT's. The noise level is estimated from
the data (:func:`estimate_noise`) unless given; the residual against that model-free level is
the misfit statistic (:mod:`.verdict`; a demonstration interpolated from a sparser recording
is fitted and judged at the recorded samples, :mod:`.samples`; an imported recording at its
samples with the motion's onset and duration fitted and glitches left out, :mod:`.timing`,
:mod:`.retime`); the inverse Fisher
information on the simplex's tangent space is θ's covariance, and :func:`cramer_rao` gives the
bound at a known θ. See docs/robust-learning.md.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ... import progress
from ...demos import Demonstration
from ...errors import InvalidInputError, LearningError, UnknownParameterError
from ...problem import MotionProblem
from ..kkt import violations_collected
from ..learner import warn_repeats
from .demo import DemoData, StepSettings, linearise, reduce_at
from .fit import demo_data, load_demos, reduce_state, rescale_given, reweight, robot_ordered
from .judge import finish, tangent_covariance
from .multistart import fit_from_starts, mark_unidentifiable_at_starts
from .noise import NoiseEstimate, estimate_noise, noise_model, with_rest_correlation
from .options import RobustOptions
from .problems import Problems, first_problem, per_demo_problems
from .result import EXCLUDED, CramerRao, RobustDemoFit, RobustResult
from .retime import drop_glitches, retime, timed, verdict_notes
from .samples import recorded_samples, sparser_than_grid
from .smooth import NOISE_GAIN, smoothed
from .start import reduce_start, starting_points
from .state import FitSetup
from .timing import TimedSamples

log = logging.getLogger(__name__)
Array = NDArray[np.float64]

__all__ = [
    "CramerRao",
    "NoiseEstimate",
    "RobustDemoFit",
    "RobustOptions",
    "RobustResult",
    "cramer_rao",
    "estimate_noise",
    "learn_robust",
    "robust_learner",
]


# ---------------------------------------------------------------------------------- learning
def learn_robust(
    problem: MotionProblem | Sequence[MotionProblem],
    demos: Sequence[Demonstration | str | Path],
    options: RobustOptions | None = None,
) -> RobustResult:
    """Learn θ from noisy demonstrations by maximum likelihood (errors in variables).

    Args:
        problem: the motion problem whose cost parameters are learned, or one problem per
            demonstration (``problem[i]`` for ``demos[i]``, e.g. built for its key time or
            duration; all with the same parameters and joints).
        demos: demonstrations (or paths of demonstration files) fitting the problem(s).
        options: settings (:class:`RobustOptions`); the noise level is estimated by default.

    Returns:
        A :class:`RobustResult`: θ̂ with its standard deviations, corrected trajectories,
        per-demonstration fit, noise estimate, misfit verdict and unsupported parameters.

    Raises:
        InvalidInputError: bad options (σ ≤ 0 or NaN, a covariance of the wrong shape, ...),
            or per-demonstration problems of another count, parameters or robot.
        LearningError: no demonstrations or cost parameters, fewer samples than parameters,
            or a singular KKT system.
        DemonstrationError: a demonstration that does not fit the problem.
    """
    t0 = time.perf_counter()
    if options is not None and not isinstance(options, RobustOptions):
        raise InvalidInputError(
            f"learn_robust options must be RobustOptions, got {type(options).__name__} "
            "(LearnOptions are ikkt.learn's, RefineOptions ikkt.refine_theta's)"
        )
    opt = options or RobustOptions()
    opt.validate(first_problem(problem))
    demo_list = load_demos(demos)
    demo_list = robot_ordered(per_demo_problems(problem, len(demo_list)), demo_list)
    warn_repeats(demo_list)  # once (a restart fits them again)
    result = _learn(problem, demo_list, opt, t0)
    if opt.smoothed_start and not result.explained and result.misfit < opt.restart_misfit_max:
        again = _from_smoothed(problem, demo_list, opt, result, t0)
        if again is not None and again.explained:
            return again
        if again is not None:  # its time is the learning's (hidden: 1.2 s printed, 30 s run)
            times = ("seconds", "restart_seconds", "restart_misfit")
            result = replace(result, **{k: getattr(again, k) for k in times})
    return verdict_notes(result, demo_list, problem)


def _learn(
    problems: Problems,
    demo_list: list[Demonstration],
    opt: RobustOptions,
    t0: float,
    start: Array | None = None,
) -> RobustResult:
    """One robust fit of ``demo_list`` (:func:`learn_robust` without the smoothed restart),
    from the usual starting points, or from ``start`` (a θ over the fitted parameters)."""
    problem = first_problem(problems)
    names = problem.parameters
    demo_list, noise, data = _inputs(problems, demo_list, opt)
    settings = StepSettings(
        curvature=opt.curvature,
        fd_step=opt.fd_step,
        active_sigmas=opt.active_sigmas,
        feasibility_tol=opt.feasibility_tol,
        curvature_refresh=int(opt.curvature_refresh),
    )
    fit = np.array([nm not in opt.exclude for nm in names])
    unident: dict[str, str] = {nm: EXCLUDED for nm in opt.exclude}
    pbs = [d.problem for d in data]
    if start is None:
        starts, theta_start, exact = starting_points(pbs, demo_list, opt, noise, fit)
    else:
        given = np.where(fit, start, 0.0)
        starts, exact = [given / given.sum()], False
        theta_start = dict(zip(names, map(float, starts[0]), strict=True))
    lins = [linearise(d.problem, d, d.x, None, settings) for d in data]
    ranking = reduce_start(problem, lins, data, starts, settings)
    mark_unidentifiable_at_starts(ranking, names, fit, unident)
    setup = FitSetup(problem, data, noise, opt, settings, fit)
    state = fit_from_starts(setup, lins, ranking, exact, preferred=starts[0])
    if timed(setup) and not exact:
        setup, state = drop_glitches(*retime(setup, state))
    if not exact and noise.source == "differences" and opt.reweight:
        setup, state = reweight(setup, state)
    elif not exact:  # a given σ far above the data's noise: its tolerances are too coarse
        state = rescale_given(setup, state)
    if timed(setup) and not exact:  # the timing at the final noise model
        setup, state = retime(setup, state)
    state = reduce_state(setup, state, fisher=True)
    unrecovered = [
        d.name
        for d, dd in zip(demo_list, data, strict=True)
        if dd.samples is None and sparser_than_grid(d)
    ]
    return finish(
        setup,
        state,
        reference=noise,
        theta_start=theta_start,
        unidentifiable=unident,
        t0=t0,
        unrecovered=unrecovered,
    )


def _from_smoothed(
    problems: Problems,
    demo_list: list[Demonstration],
    opt: RobustOptions,
    first: RobustResult,
    t0: float,
) -> RobustResult | None:
    """The fit of the recordings from the θ of their smoothed copies
    (:attr:`RobustOptions.smoothed_start`), ``first`` with ``restart_misfit`` NaN when it
    failed, or ``None`` when it cannot be made; either way with the restart's time. The
    smoothed copies are fitted with the first fit's noise level times the filter's noise
    gain."""
    t1 = time.perf_counter()
    pbs = per_demo_problems(problems, len(demo_list))
    smooth = smoothed(demo_list, pbs)
    if smooth is None:
        return None
    once = replace(opt, smoothed_start=False)
    sigma = first.noise_reference.sigma * NOISE_GAIN
    log.info("robust: χ²/dof %.3g not explained; fitting smoothed copies first", first.misfit)
    try:
        # the smoothed copies are the learner's, not the user's: their warnings (a constraint
        # violated by the smoothing, under the recordings' names) are not said
        with progress.stage("robust learning from smoothed demonstrations"), violations_collected():
            guide = _learn(problems, smooth, replace(once, sigma=sigma, covariance=None), t0)
            again = _learn(problems, demo_list, once, t0, start=guide.theta_vector)
    except LearningError as exc:
        log.info("robust: the restart from smoothed demonstrations failed (%s)", exc)
        now = time.perf_counter()
        return replace(first, seconds=now - t0, restart_seconds=now - t1, restart_misfit=np.nan)
    log.info("robust: from the smoothed θ χ²/dof %.3g (first fit %.3g)", again.misfit, first.misfit)
    note = (
        f" (fitted from the θ of the demonstrations smoothed in time: from the usual starts "
        f"the fit stopped at χ²/dof {first.misfit:.3g})"
    )
    return replace(
        again,
        smoothed_start=True,
        verdict=again.verdict + note,
        seconds=time.perf_counter() - t0,
        restart_seconds=time.perf_counter() - t1,
        restart_misfit=again.misfit,
    )


def robust_learner(
    options: RobustOptions | None = None,
) -> Callable[[Problems, Sequence[Demonstration]], RobustResult]:
    """:func:`learn_robust` with ``options`` as a learner ``(problem, train) → result`` for
    :func:`ikkt.evaluate_generalisation` (its ``misfit`` is passed through to the tables), or
    ``(problems, demos) → result`` with one problem per demonstration (the ``learner`` of
    :func:`~ikkt.learning.keytimes.scan_key_times` and :func:`~ikkt.learning.learn_timed`)."""

    def run(problem: Problems, train: Sequence[Demonstration]) -> RobustResult:
        return learn_robust(problem, list(train), options)

    return run


def _inputs(
    problems: Problems, demos: Sequence[Demonstration | str | Path], opt: RobustOptions
) -> tuple[list[Demonstration], NoiseEstimate, list[DemoData]]:
    """The loaded demonstrations, the noise model and the whitened per-demonstration data
    (each with its problem)."""
    problem = first_problem(problems)
    p = len(problem.parameters)
    if p == 0:
        raise LearningError("the problem has no cost parameters: add cost terms to learn")
    demo_list = load_demos(demos)
    recorded = [recorded_samples(d, opt.timing) for d in demo_list]
    noise = with_rest_correlation(noise_model(problem, demo_list, opt, recorded), demo_list)
    if noise.rounding is not None:  # an encoder's repeated count: one reading, not L
        rounding = noise.rounding
        recorded = [
            r.with_run_weights(rounding) if isinstance(r, TimedSamples) else r for r in recorded
        ]
    if noise.ar is not None:  # noise correlated from sample to sample at rest: prewhitened
        ar, floor = noise.ar, noise.floor
        recorded = [r.with_ar(ar, floor) if isinstance(r, TimedSamples) else r for r in recorded]
    data = demo_data(per_demo_problems(problems, len(demo_list)), demo_list, noise, recorded)
    samples = sum(d.compared for d in data)
    if samples <= p:
        raise LearningError(
            f"{samples} recorded values for {p} parameters: robust learning needs more samples "
            "than parameters (more or longer demonstrations)"
        )
    return demo_list, noise, data


def cramer_rao(
    problem: MotionProblem | Sequence[MotionProblem],
    demos: Sequence[Demonstration],
    theta: ArrayLike | dict[str, float],
    sigma: float | ArrayLike = 1.0,
    parameters: Sequence[str] | None = None,
) -> CramerRao:
    """``√CRB`` of θ from demonstrations that are optimal for ``theta``.

    ``F = Σ_d S_dᵀΣ⁻¹S_d`` with ``S_d = ∂x*_d/∂θ`` from the KKT conditions at each
    demonstration (one banded factorisation each), restricted to the tangent space of the
    simplex over ``parameters``; the bound is ``diag(B(BᵀFB)⁻¹Bᵀ)``. It is proportional to
    σ (the noise level does not choose the inequality rows: the demonstrations are exact).
    A parameter in a direction the demonstrations carry no information on has an infinite
    bound (``inf`` in ``std``, ``covariance`` and ``rms``): two parameters weighting one
    feature (only their sum is determined), or a parameter whose feature the constraints fix
    (box sliding's ``pos C``) left in ``parameters``, which leaves every normalised θ
    undetermined; leave such parameters out of ``parameters``
    (:attr:`ikkt.LearnResult.unidentifiable` names them).

    Args:
        problem: the problem, or one per demonstration (as in :func:`learn_robust`).
        demos: optimal demonstrations (noise-free), e.g. forward solutions for ``theta``.
        theta: the true θ (mapping or ``(p,)``); parameters outside ``parameters`` are 0.
        sigma: noise standard deviation [rad], scalar or ``(n,)``.
        parameters: the estimated parameters (default: all).

    Raises:
        InvalidInputError: bad σ or unknown parameter names.
    """
    problems, problem = problem, first_problem(problem)
    names = problem.parameters
    sel = tuple(names if parameters is None else parameters)
    unknown = [s for s in sel if s not in names]
    if unknown:
        raise UnknownParameterError(f"cramer_rao: unknown parameter(s) {unknown}")
    fit = np.array([nm in sel for nm in names])
    sel = tuple(nm for nm in names if nm in sel)
    th = np.where(fit, problem.theta_vector(theta), 0.0)
    th = th / th.sum()
    demo_list = load_demos(demos)
    pbs = per_demo_problems(problems, len(demo_list))
    demo_list = robot_ordered(pbs, demo_list)
    noise = noise_model(problem, demo_list, RobustOptions(sigma=sigma))
    recorded = [recorded_samples(d) for d in demo_list]  # the information is at the samples
    data = demo_data(pbs, demo_list, noise, recorded)
    # exact demonstrations: the noise level must not choose the inequality rows (10σ of
    # candidates at σ = 1 rad made table-press's bound 1.9 % larger than at 1e-4)
    settings = StepSettings(candidate_sigmas=0.0)
    F = np.zeros((len(names), len(names)))
    for d in data:
        lin = linearise(d.problem, d, d.x, None, settings)
        red, _ = reduce_at(lin, d, th, problem.n, None, settings, fisher=True)
        F += red.fisher
    cov = tangent_covariance(F, fit)
    idx = np.flatnonzero(fit)
    var = np.clip(np.diag(cov)[idx], 0.0, None)
    return CramerRao(
        parameters=sel,
        std={nm: float(np.sqrt(v)) for nm, v in zip(sel, var, strict=True)},
        rms=float(np.sqrt(np.mean(var))),
        fisher=F[np.ix_(idx, idx)],
        covariance=cov[np.ix_(idx, idx)],
    )
