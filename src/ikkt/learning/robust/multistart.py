"""The robust fit from its ranked starts: which is tried when, and what is left if all fail.

:func:`fit_from_starts` runs Levenberg–Marquardt (:func:`~.fit.iterate`) from the starts that
:func:`~.start.reduce_start` ranked: the fixed point's one-step start from the best one first,
then the Levenberg–Marquardt one-step starts of the others (:func:`_attempts`; a poor one
waits, :data:`POOR_START`), each made only when reached (:class:`_Fallbacks`); when every
start fails, the starts again from the forward solver's motions
(:func:`_from_forward_solutions`). :func:`mark_unidentifiable_at_starts` drops the parameters
no optimal motion is sensitive to at those starts. Used by :func:`ikkt.learn_robust`
(docs/robust-learning.md).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterator, Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ... import progress
from ...errors import LearningError
from .demo import Linearisation
from .fit import iterate, mark_unidentifiable, reduce_state
from .newton import forward_motion
from .start import Ranking, Start, fit_one_step
from .state import FitSetup, FitState

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


#: a one-step start whose misfit exceeds this many samples did not reach the noise level: it
#: is attempted only after every start below it (:func:`_attempts`)
POOR_START = 10.0


def fit_from_starts(
    setup: FitSetup,
    lins: list[Linearisation],
    ranking: Ranking,
    exact: bool,
    preferred: Array | None = None,
) -> FitState:
    """Levenberg–Marquardt from the ranked starts; a start that lands far away gives way.

    The attempts and their order are :func:`_attempts`': the one-step θ of fixed-point
    iterations from the best start first, then the Levenberg–Marquardt one-step start from
    ``preferred`` (plain inverse KKT's θ) and the other ranked starts, each made only when
    reached; a one-step start above :data:`POOR_START` times the number of samples waits until
    every start below it has been tried. The ranking's pending starts are evaluated only
    when an attempt needs them (:class:`~.start.Ranking`).

    Args:
        setup: the fit's inputs.
        lins: per demonstration the linearisation at its recording ``x̂``.
        ranking: the starts (:func:`reduce_start`): per demonstration the reductions and
            solutions of one Newton step from ``x̂``, and θ ``(p,)``.
        exact: exact demonstrations: the first start (plain inverse KKT's θ) is the answer.
        preferred: the start whose Levenberg–Marquardt one-step is made first among the
            fallbacks (one of the starts' θ; default: ranked order).

    Returns:
        The fitted state (for exact demonstrations the first start, no iterations).

    Raises:
        LearningError: every start failed.
    """
    best = _start_state(setup, lins, ranking.best, exact)
    if exact:
        return reduce_state(setup, best)
    states = _Fallbacks(setup, lins, ranking, preferred if setup.opt.one_step_start else None)
    tried: list[tuple[FitState, bool]] = []
    failures: list[LearningError] = []  # the attempts', and the one-step starts' that failed
    for i, (state, fixed_point, last) in enumerate(_attempts(setup, best, states, failures)):
        try:
            return _attempt(setup, state, fixed_point, strict=not last)
        except LearningError as exc:
            tried.append((state, fixed_point))
            failures.append(exc)
            if last:
                break
            log.info("robust: start %d failed (%s); trying the next", i, exc)
    raw = [(states[k], False) for k in range(len(states))]
    return _from_forward_solutions(setup, tried + raw, failures[-1])


def _attempt(
    setup: FitSetup,
    state: FitState,
    fixed_point: bool,
    strict: bool,
    forward: Sequence[Array] | None = None,
) -> FitState:
    """One attempt of :func:`fit_from_starts` (``strict``: a start that lands far away
    fails; ``forward``: the forward solver's motions at its θ to fall back on,
    :func:`~.fit.iterate`)."""
    return iterate(
        setup,
        state,
        one_step=not setup.opt.one_step_start,
        strict_start=strict,
        fixed_point=fixed_point,
        started=setup.opt.one_step_start,
        forward=forward,
    )


def _from_forward_solutions(
    setup: FitSetup, tried: list[tuple[FitState, bool]], failed: LearningError
) -> FitState:
    """Every start failed because Newton on the KKT conditions found no KKT point near some
    recording: demonstrations far from every optimal motion of the family (a richer cost, a
    teacher that is not optimal, large noise). The starts are tried again (the attempts'
    one-step starts and the ranked starts themselves: a one-step start can have moved θ to a
    weight of 0 that leaves a motion undetermined), the one whose forward solutions from the
    recordings fit them best first, each demonstration whose Newton solve fails starting from
    its forward solution; the fit then measures how far the family is from the
    demonstrations. (The one-step misfits that rank the starts near the recordings mean
    nothing this far from them.)"""
    log.info("robust: every start failed (%s); starting from forward solutions", failed)
    errors = []
    with progress.stage("robust learning from the forward solver's motions"):
        fits = [
            _forward_fit(setup, s.theta)
            for s, _ in progress.track(tried, "scoring starts", unit="start")
        ]
        scored = sorted((score, i) for i, (score, _) in enumerate(fits))
        for score, i in scored:
            if not np.isfinite(score):
                break
            try:
                state = _attempt(setup, *tried[i], strict=False, forward=fits[i][1])
            except LearningError as exc:
                errors.append(str(exc))
                continue
            return replace(state, from_forward=True)
    why = errors[-1] if errors else "no forward solve converged at any start"
    lead = _far_violations(setup) or "either "
    raise LearningError(
        f"robust learning found no optimal motion of this problem near the demonstrations "
        f"from any start ({failed}; from the forward solver's motions: {why}); {lead}no θ "
        "in this feature family explains them (add the missing features) or the noise "
        "exceeds what the motion's nonlinearity allows (give RobustOptions(sigma=...) and "
        "check the recordings)"
    ) from failed


#: a demonstration inside a constraint by more than this [the feature's unit: m, rad] and
#: 10 σ̂ is far from every motion of its problem (recordings violate constraints by ≈ σ)
FAR_VIOLATION = 1e-2


def _far_violations(setup: FitSetup) -> str:
    """``"demonstration 'a' violates constraint 'c' (ineq) by 0.18 at t=25 ...; else "`` for the
    demonstrations inside a constraint far beyond their noise (:data:`FAR_VIOLATION`): no
    motion of their problem comes near them, whatever θ, so their scene's values (a target
    or clearance of another scene) or the constraint are the likely cause, named before the
    others; ``""`` when there are none."""
    tol = max(FAR_VIOLATION, 10.0 * float(np.max(setup.noise.sigma)))
    said = []
    for d in setup.data:
        ev = d.problem.evaluate(d.x, d.env, env_checked=True, prefix=d.prefix)
        said += [
            f"demonstration {d.name!r} violates constraint {v.term!r} ({v.kind}) by "
            f"{v.max_violation:.3g} at t={v.time}"
            for v in ev.constraint_report()
            if v.max_violation > tol
        ]
    if not said:
        return ""
    return (
        f"{', '.join(said)}, far beyond the noise (more than {tol:.3g}): no motion of the "
        "problem comes near, whatever θ: check the scene's values y and the constraint; else "
    )


def _forward_fit(setup: FitSetup, theta: Array) -> tuple[float, list[Array]]:
    """``Σ_d ‖x_d(θ) − x̂_d‖²_{Σ⁻¹}`` and the motions ``x_d(θ)``, the forward solver's from
    ``x̂_d`` (``inf`` and the motions so far when a solve fails)."""
    total, motions = 0.0, []
    for d in setup.data:
        try:
            motions.append(forward_motion(d, theta))
        except LearningError:
            return float("inf"), motions
        r = d.whitened(motions[-1])
        total += float(np.sum(r * r))
    return total, motions


class _Fallbacks(Sequence[FitState]):
    """The ranked starts as fit states, ``preferred`` first (when it is one of them, else in
    ranked order); the ranking's pending starts are evaluated only when an item beyond the
    evaluated ones, or the length, is asked for."""

    def __init__(
        self, setup: FitSetup, lins: list[Linearisation], ranking: Ranking, preferred: Array | None
    ) -> None:
        self._make = functools.partial(_start_state, setup, lins, exact=False)
        self._ranking, self._preferred = ranking, preferred
        known = self._order(ranking.evaluated())
        self._complete = not ranking.pending
        if not self._complete:  # the order after the first needs the pending starts
            first_known = preferred is None or all(th is not preferred for th in ranking.pending)
            known = known[: 1 if first_known else 0]
        self._states = [self._make(r) for r in known]

    def _order(self, ranked: list[Start]) -> list[Start]:
        first = [r for r in ranked if self._preferred is not None and r[2] is self._preferred]
        return first + [r for r in ranked if not first or r is not first[0]]

    def _resolve(self) -> None:
        if not self._complete:
            rest = self._order(self._ranking.ranked())[len(self._states) :]
            self._states += [self._make(r) for r in rest]
            self._complete = True

    def __getitem__(self, k: int) -> FitState:  # type: ignore[override]
        if k >= len(self._states):
            self._resolve()
        return self._states[k]

    def __len__(self) -> int:
        self._resolve()
        return len(self._states)


def mark_unidentifiable_at_starts(
    ranking: Ranking, names: Sequence[str], fit: NDArray[np.bool_], unident: dict[str, str]
) -> None:
    """Drop the parameters no optimal trajectory is sensitive to: judged at the best start,
    and when that would drop one, confirmed at every start. Near the simplex's boundary a
    parameter can look inert that is not: at plain inverse KKT's θ ≈ (transition 9e-6,
    reach 1) of noisy reach recordings reach's sensitivity was 9e-7 of the largest, it was
    dropped and the fit ended at transition = 1 with χ²/dof 5e5 (at uniform θ: 0.5 each,
    χ²/dof 0.9)."""
    trial_fit, trial = fit.copy(), dict(unident)
    mark_unidentifiable([ranking.best[0]], names, trial_fit, trial)
    if np.array_equal(trial_fit, fit):
        return
    mark_unidentifiable([start[0] for start in ranking.ranked()], names, fit, unident)


def _start_state(
    setup: FitSetup,
    lins: list[Linearisation],
    start: Start,
    exact: bool,
) -> FitState:
    reds, sols, theta = start
    if not np.all(setup.fit[theta > 0]):
        theta = np.where(setup.fit, theta, 0.0)
        total = theta.sum()
        # a start weighting only parameters that are not fitted (its one weighted parameter
        # unidentifiable): uniform over the fitted ones (0/0 gave θ = NaN, "x contains NaN")
        theta = theta / total if total > 0 else setup.fit / np.sum(setup.fit)
    return FitState(theta, lins, reds, sols, exact=exact)


def _has(states: Sequence[FitState], k: int) -> bool:
    """Whether ``states[k]`` exists (asking a lazy sequence for it only)."""
    try:
        states[k]
    except IndexError:
        return False
    return True


def _attempts(
    setup: FitSetup, best: FitState, states: Sequence[FitState], failures: list[LearningError]
) -> Iterator[tuple[FitState, bool, bool]]:
    """The attempts of :func:`fit_from_starts` in order, as ``(start, fixed point, last)``.

    Without the one-step start: ``states`` themselves. Else the fixed point's one-step start
    from ``best`` (the best ranked start; they reach the same point from any start), then the
    Levenberg–Marquardt one-step start of each of ``states`` in turn, each computed only when
    the previous attempts failed; a start whose one-step misfit exceeds :data:`POOR_START` times
    the number of samples is deferred and the deferred ones go last, lowest misfit first. On
    box-slide with 7 irrelevant candidates at σ = 1e-3 the fixed point's frozen model (it
    drops ``∂K/∂θ``) ends at 6e5–2.5e8 where the one-step from plain's θ reaches 3.6e3–7.8e3,
    and the one-steps from uniform θ and the midpoint reach 1.7e6–3e7 and then fail. Each item
    of ``states`` is asked for only when its attempt, or whether an attempt is the last one,
    depends on it. A one-step start that cannot be made (its Newton step meets a saddle: the
    Lagrangian Hessian indefinite on the constraints' null space at that θ) is skipped, its
    error added to ``failures`` (σ = 1e-2 on box-slide raised it out of learn_robust)."""
    if not setup.opt.one_step_start:
        k = 0
        while _has(states, k):
            yield states[k], False, not _has(states, k + 1)
            k += 1
        return
    bound = POOR_START * sum(d.compared for d in setup.data)
    deferred: list[tuple[FitState, bool]] = []
    k = 0  # 0: the fixed point from best; k ≥ 1: the one-step of states[k − 1]
    while k == 0 or _has(states, k - 1):
        try:
            start = (
                fit_one_step(setup, best) if k == 0 else fit_one_step(setup, states[k - 1], False)
            )
        except LearningError as exc:  # no one-step start from here (a saddle at its θ)
            log.info("robust: one-step start %d failed (%s)", k, exc)
            failures.append(exc)
            k += 1
            continue
        if _misfit(start) > bound:
            log.debug("robust: one-step start %d misfit %.3g; deferred", k, _misfit(start))
            deferred.append((start, k == 0))
        else:
            yield start, k == 0, not deferred and not _has(states, k)
        k += 1
    deferred.sort(key=lambda c: _misfit(c[0]))
    for k, (start, fixed_point) in enumerate(deferred):
        yield start, fixed_point, k == len(deferred) - 1


def _misfit(state: FitState) -> float:
    return float(sum(r.misfit for r in state.reds))
