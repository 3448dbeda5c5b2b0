"""The robust fit's starting points: plain inverse KKT's θ, uniform θ and their mean, ranked
by one Newton step from the recordings, and the one-step generalised least squares start."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...demos import Demonstration
from ...errors import LearningError
from ...problem import MotionProblem
from ..learner import learn_quietly
from ..multi import learn_multi_quietly
from ..options import LearnOptions
from . import _adapter as ad
from .demo import (
    DemoData,
    DemoReduction,
    DemoSolution,
    Linearisation,
    StepSettings,
    qp_step,
    reduction,
    step_misfit,
)
from .lm import lm_step, stacked_r
from .noise import NoiseEstimate
from .options import RobustOptions
from .state import FitSetup, FitState

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


def reduce_all(
    problem: MotionProblem,
    lins: Sequence[Linearisation],
    data: Sequence[DemoData],
    theta: Array,
    warm: Sequence[DemoSolution] | None,
    settings: StepSettings,
    fisher: bool = False,
    frozen: bool = False,
    reject_above: float = np.inf,
) -> tuple[list[DemoReduction], list[DemoSolution]]:
    """:func:`reduce_at` for every demonstration (independent given θ: a map).

    ``reject_above``: a trial's misfit bound (the current misfit); once the demonstrations
    stepped so far exceed it the trial is rejected whatever the others give
    (:class:`TrialRejected`, the remaining ones are not stepped). The steps come first and
    are reduced only when the trial stands (a rejected one needs no sensitivities)."""
    guesses: Sequence[DemoSolution | None] = [None] * len(lins) if warm is None else warm
    steps, total = [], 0.0
    for lin, d, g in zip(lins, data, guesses, strict=True):
        st = qp_step(lin, d, theta, problem.n, g, settings)
        steps.append(st)
        total += step_misfit(lin, d, st)
        if total >= reject_above:
            raise TrialRejected(total, len(steps), len(lins), reject_above)
    pairs = [
        reduction(lin, d, theta, st, fisher, frozen)
        for lin, d, st in zip(lins, data, steps, strict=True)
    ]
    return [r for r, _ in pairs], [s for _, s in pairs]


class TrialRejected(LearningError):
    """A trial θ whose misfit over the first ``done`` of ``count`` demonstrations already
    reaches ``bound`` (the current misfit): rejected without solving the rest, the decision
    the full sum would give (misfits are non-negative)."""

    def __init__(self, misfit: float, done: int, count: int, bound: float) -> None:
        super().__init__(
            f"trial misfit {misfit:.4g} after {done} of {count} demonstrations reaches the "
            f"current misfit {bound:.4g}"
        )


Start = tuple[list[DemoReduction], list[DemoSolution], Array]


class Ranking:
    """The starts of :func:`reduce_start` ranked by the misfit of one Newton step from ``x̂``
    (its reductions, with the Fisher information, and solutions per demonstration, and θ).

    Only what decides the best start is computed at once: the starts in the given order, each
    rejected as soon as the running misfit of its demonstrations reaches the lowest complete
    one so far (it cannot be the best: misfits are non-negative). A rejected start is pending:
    it is evaluated in full only when the order of the others is asked for (:meth:`ranked`),
    which the fit needs only when its first attempts fail, and then the ranking is the one
    that evaluating every start at once gives. Measured: box-slide no longer solves the
    midpoint, table-press neither uniform θ nor the midpoint (on the candidates task uniform θ
    fails and the midpoint is often the best: nothing changes there).
    """

    def __init__(
        self,
        problem: MotionProblem,
        lins: Sequence[Linearisation],
        data: Sequence[DemoData],
        starts: Sequence[Array],
        settings: StepSettings,
    ) -> None:
        self._args = (problem, lins, data, settings)
        self._done: list[tuple[float, int, Start]] = []  # (misfit, position, start)
        self._pending: list[tuple[int, Array]] = []
        for k, th in enumerate(starts):
            self._add(k, th, min((f for f, _, _ in self._done), default=np.inf))
        if not self._done:
            raise LearningError(
                "the KKT system of a demonstration is singular at every starting θ: the "
                "problem's Hessian is singular on the constraints' null space (add a "
                "transition cost)"
            )

    def _add(self, k: int, th: Array, bound: float = np.inf) -> None:
        """Evaluate start ``k``: done, dropped (its step fails) or, once its running misfit
        reaches ``bound``, pending."""
        problem, lins, data, settings = self._args
        try:
            reds, sols = reduce_all(
                problem, lins, data, th, None, settings, fisher=True, reject_above=bound
            )
        except TrialRejected as exc:
            log.debug("start %s pending: %s", np.round(th, 3), exc)
            self._pending.append((k, th))
            return
        except LearningError as exc:
            log.debug("start %s rejected: %s", np.round(th, 3), exc)
            return
        f = sum(r.misfit for r in reds)
        log.debug("start %s: misfit %.4g", np.round(th, 3), f)
        self._done.append((f, k, (reds, sols, th)))

    @property
    def best(self) -> Start:
        """The start of lowest misfit."""
        return self.evaluated()[0]

    @property
    def pending(self) -> list[Array]:
        """The θ of the starts not evaluated in full yet."""
        return [th for _, th in self._pending]

    def evaluated(self) -> list[Start]:
        """The starts evaluated so far (best first), without evaluating the pending ones."""
        return [d[2] for d in sorted(self._done, key=lambda d: d[:2])]

    def ranked(self) -> list[Start]:
        """Every start whose step succeeded, best first (the pending ones evaluated now)."""
        pending, self._pending = self._pending, []
        for k, th in pending:
            self._add(k, th)
        return self.evaluated()


def reduce_start(
    problem: MotionProblem,
    lins: Sequence[Linearisation],
    data: Sequence[DemoData],
    starts: Sequence[Array],
    settings: StepSettings,
) -> Ranking:
    """One Newton step from ``x̂`` at the starts, ranked by that step's misfit (evaluated as
    far as the best start needs, see :class:`Ranking`).

    Raises:
        LearningError: the step fails at every start.
    """
    return Ranking(problem, lins, data, starts, settings)


def starting_points(
    problems: Sequence[MotionProblem],
    demos: Sequence[Demonstration],
    opt: RobustOptions,
    noise: NoiseEstimate,
    fit: NDArray[np.bool_],
) -> tuple[list[Array], dict[str, float], bool]:
    """Starting points over ``fit``: plain inverse KKT's θ (unless ``init="uniform"`` or it
    fails), uniform θ and their midpoint; the driver keeps the one with the lowest misfit.
    Returns them, plain's θ by name (uniform when plain was not used) and whether the
    demonstrations are exact (plain's unexplained gradient fraction ≤ ``opt.exact_tol``: then
    plain's θ is the answer and is the only start). ``problems[i]`` is ``demos[i]``'s problem
    (plain inverse KKT over per-demonstration problems when they are not all one)."""
    names = problems[0].parameters
    uniform = fit / fit.sum()
    starts = [uniform]
    plain = uniform
    if opt.init == "plain":
        lo = LearnOptions(
            zero_features="report",
            active_tol=max(1e-6, 3.0 * float(np.max(noise.sigma))),
            exclude=tuple(opt.exclude),
            constraint_violations="report",  # noisy recordings violate them by ≈ σ
        )
        exact = False
        try:
            if all(pb is problems[0] for pb in problems):
                res = learn_quietly(problems[0], demos, lo)
            else:
                res = learn_multi_quietly(problems, demos, lo)
            th = np.where(fit, res.theta_vector, 0.0)
            if th.sum() > 0:
                plain = th / th.sum()
                exact = bool(res.objective_relative <= opt.exact_tol)
                starts = [plain] if exact else [plain, uniform, 0.5 * (plain + uniform)]
        except LearningError as exc:
            log.info("plain inverse KKT failed (%s); starting from uniform θ", exc)
        return starts, dict(zip(names, map(float, plain), strict=True)), exact
    return starts, dict(zip(names, map(float, plain), strict=True)), False


def fit_one_step(setup: FitSetup, state: FitState, fixed_point: bool = True) -> FitState:
    """The one-step generalised least squares start: ``Σ_d ‖dx_d(θ)‖²_{Σ⁻¹}`` over the simplex,
    ``dx_d`` the Newton correction of ``x̂`` (first-order ``x*(θ) − x̂``); one banded
    factorisation per demonstration and trial, no evaluation. Its θ makes ``x*(θ)`` close to
    ``x̂``, so the Newton solves of the main loop start near their solution. It stops once the
    misfit is within ``1.5×`` the number of samples (the noise level) or changes by less than
    ``opt.start_tol`` (the fixed point also after :data:`PATIENCE` iterations without a new
    lowest misfit).

    ``fixed_point`` (the first attempt): each iteration holds the KKT matrices at the current
    θ, so that ``dx_d`` is affine in θ and the frozen problem is a convex least-squares
    problem on the simplex, solved exactly (:func:`reduce_at` with ``frozen``). It needs no
    damping and no rejected trials: from uniform θ, plain inverse KKT's θ or their mean it
    reaches the same point in 3–6 iterations on box-slide, also with 7 irrelevant candidate
    features, where Levenberg–Marquardt from two of the three starts stalls far away. Else
    (the fallback when its θ fails): Levenberg–Marquardt with the exact derivative (which
    includes ``∂K/∂θ``), which reaches other points from other starts.

    Returns:
        ``state`` with the new θ and its reductions and solutions (same linearisations).
    """
    if fixed_point:
        return _one_step_fixed_point(setup, state)
    return _one_step_lm(setup, state)


def _one_step_fixed_point(
    setup: FitSetup, state: FitState, enough: float | None = None
) -> FitState:
    """:func:`fit_one_step` by fixed-point iterations (the θ of lowest misfit seen);
    ``enough``: stop at this misfit (default ``1.5×`` the number of samples)."""
    opt = setup.opt
    idx = np.flatnonzero(setup.fit)
    theta, reds, sols = state.theta, state.reds, state.sols
    f0 = sum(r.misfit for r in reds)
    if enough is None:
        enough = 1.5 * sum(d.compared for d in setup.data)
    best, since_best = (f0, theta, reds, sols), 0
    frozen_reds = None
    for _ in range(opt.max_inner):
        if f0 <= enough:
            break
        if frozen_reds is None:  # the current point's frozen model (one more reduction)
            frozen_reds, sols = reduce_all(
                setup.problem, state.lins, setup.data, theta, sols, setup.settings, frozen=True
            )
        th = np.zeros_like(theta)
        th[idx] = ad.simplex_least_squares(stacked_r(frozen_reds, idx))
        if _jumps_to_vertex(state.theta, th):
            log.debug("robust: one-step iterate %s jumps to a vertex; stopped", np.round(th, 3))
            break
        try:
            frozen_reds, sols = reduce_all(
                setup.problem, state.lins, setup.data, th, sols, setup.settings, frozen=True
            )
        except LearningError as exc:
            log.debug("robust: one-step iterate rejected (%s)", exc)
            break
        f, theta = sum(r.misfit for r in frozen_reds), th
        if f < best[0]:
            best, since_best = (f, theta, frozen_reds, sols), 0
        else:
            since_best += 1
        if abs(f - f0) <= opt.start_tol * f0 or since_best >= PATIENCE:
            break
        f0 = f
    _, theta, reds, sols = best
    return replace(state, theta=theta, reds=reds, sols=sols)


#: the fixed point stops after this many iterations without a new lowest misfit: far from
#: the optimum its iterates can jump between distant points (box-slide with the candidates at
#: σ = 1e-3: 31 iterations between 6e3 and 3e10, the lowest at the fifth), and the start it
#: returns is the lowest one seen
PATIENCE = 3

#: a fixed-point iterate with more than this share on one parameter ...
VERTEX_SHARE = 0.9
#: ... from a start whose largest share is below this is not taken (:func:`_jumps_to_vertex`)
INTERIOR_SHARE = 0.5


def _jumps_to_vertex(start: Array, theta: Array) -> bool:
    """Whether the one-step fixed point jumped from an interior start to (near) a vertex of
    the simplex. The frozen model is exact only near its θ; at σ ≈ 1e-3 rad its minimiser can
    be a degenerate θ (box-slide: ``pos F`` ≈ 0.98) whose one-step misfit is genuinely low but
    whose Newton solve from ``x̂`` fails, so the fallback redoes the start. Stopping there keeps
    the last interior iterate (−18 % linearisations, −20 % reductions on box-slide at
    σ = 1e-3, same errors)."""
    return bool(theta.max() > VERTEX_SHARE and start.max() < INTERIOR_SHARE)


def _one_step_lm(setup: FitSetup, state: FitState) -> FitState:
    """:func:`fit_one_step` by Levenberg–Marquardt with the exact derivative."""
    opt = setup.opt
    idx = np.flatnonzero(setup.fit)
    theta, reds, sols = state.theta, state.reds, state.sols
    f0 = sum(r.misfit for r in reds)
    enough = 1.5 * sum(d.compared for d in setup.data)
    mu, nu = 1e-4, 2.0

    def evaluate(th: Array, decrease: float) -> tuple[float, Any]:
        try:
            trial = reduce_all(
                setup.problem, state.lins, setup.data, th, sols, setup.settings, reject_above=f0
            )
        except LearningError:
            return np.inf, None
        return sum(r.misfit for r in trial[0]), trial

    for _ in range(opt.max_inner):
        if f0 <= enough:
            break
        tol = max(opt.chi2_tol, opt.start_tol * f0)
        step = lm_step(reds, idx, theta, f0, mu, nu, tol, evaluate)
        mu, nu = step.mu, step.nu
        if step.status != "accepted":
            break
        theta, (reds, sols), f0 = step.theta, step.trial, step.f
    return replace(state, theta=theta, reds=reds, sols=sols)
