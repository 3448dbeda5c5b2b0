"""A demonstration's key-time profile, whether it determines the key time, and what the scan
says when it does not (:func:`ikkt.learning.keytimes.scan_key_times`).

Two criteria rank the candidates. ``"kkt"``: the plain inverse KKT loss ``θᵀQ_d(t)θ`` (paper
eq. 12), whose noise part ``Hε`` is amplified by the Lagrangian Hessian (``∝ 1/τ⁴``) and is
not weighted by the noise's covariance: when the key time moves only a cost, noise of 1e-4 rad
makes its neighbours' losses tie. It has no noise scale, so "determined" means a runner-up at
least ``1/(1 − min_confidence)`` times worse. ``"likelihood"``: ``χ²_d(t) = ‖x*_d(θ; t) −
x̂_d‖²_{Σ⁻¹}`` (:mod:`ikkt.learning.keylikelihood`), the robust learner's criterion; its
confidence is one minus the likelihood ratio of the runner-up, ``1 − exp(−Δχ²/(2s))`` (``s =
max(1, χ²/N)`` the residual's excess over the noise), and candidates within ``Δχ²/s ≤ 3.84``
(the χ²₁ 95 % quantile) of the found one cannot be told from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
Criterion = Literal["kkt", "likelihood"]

#: χ²₁ 95 % quantile: a likelihood-ratio statistic below it does not tell two key times apart
LR_95 = 3.84


@dataclass(frozen=True)
class KeyTimeProfile:
    """One demonstration's scores over the candidate key times.

    Attributes:
        demo: the demonstration's name.
        candidates: ``(c,)`` the candidate key times.
        loss: ``(c,)`` the inverse KKT loss ``θᵀQ_d(t)θ`` at the final θ (NaN where not
            computed: infeasible candidates with ``profile="feasible"``).
        feasible: ``(c,)`` the demonstration satisfies candidate ``t``'s constraints within
            ``KeyTimeOptions.violation_tol``.
        found: the feasible key time the criterion ranks best.
        second: the feasible candidate it ranks next (``None``: only one is feasible, or
            none other was scored).
        confidence: in [0, 1], 0 = a tie. Criterion ``"kkt"``: ``1 − loss(found)/
            loss(second)``; ``"likelihood"``: ``1 − exp(−(χ²(second) − χ²(found))/(2s))``,
            one minus the runner-up's likelihood ratio.
        loss_rank: how many candidates (feasible or not) have a lower inverse KKT loss than
            ``found``: 0 means the stationarity loss alone picks it; under noise it is often
            > 0 (infeasible candidates' extra constraint rows absorb residual; with the
            likelihood criterion the loss ties and ranks neighbours first).
        criterion: what chose ``found``: ``"kkt"`` (the inverse KKT loss) or
            ``"likelihood"`` (``misfit``).
        misfit: ``(c,)`` with the likelihood criterion ``χ²_d(t)`` at the final θ (NaN where
            not computed), else ``None``.
        plausible: the candidates the criterion cannot tell from ``found`` (with it): loss
            within ``1/(1 − min_confidence)`` of its, or ``Δχ²/s ≤ 3.84``.
        determined: the demonstration determines its key time (no other candidate is
            plausible).
    """

    demo: str
    candidates: IntArray
    loss: Array
    feasible: NDArray[np.bool_]
    found: int
    second: int | None
    confidence: float
    loss_rank: int
    criterion: Criterion = "kkt"
    misfit: Array | None = None
    plausible: tuple[int, ...] = ()
    determined: bool = True


def kkt_profile(
    name: str,
    cands: IntArray,
    R: list[Array],
    feasible: NDArray[np.bool_],
    theta: Array,
    min_confidence: float,
) -> KeyTimeProfile:
    """The profile by the inverse KKT loss at ``θ`` (``R`` per candidate, ``Q = RᵀR``)."""
    loss = np.array([float(np.sum((r @ theta) ** 2)) for r in R])
    best = int(np.argmin(np.where(feasible, loss, np.inf)))
    second = _runner_up(loss, feasible, best)
    conf = 1.0
    if second is not None:
        conf = (
            float(np.clip(1.0 - loss[best] / loss[second], 0.0, 1.0)) if loss[second] > 0 else 0.0
        )
    bound = loss[best] / max(1.0 - min_confidence, 1e-300)
    near = feasible & (loss <= bound)
    near[best] = True
    return KeyTimeProfile(
        name,
        cands,
        loss,
        feasible.copy(),
        int(cands[best]),
        None if second is None else int(cands[second]),
        conf,
        int(np.sum(loss < loss[best])),
        "kkt",
        None,
        tuple(int(t) for t in cands[near]),
        bool(conf >= min_confidence),
    )


def likelihood_profile(kkt: KeyTimeProfile, chi2: Array, best: int, values: int) -> KeyTimeProfile:
    """``kkt`` (the inverse KKT loss at the final θ) with ``found`` chosen by ``χ²`` (``chi2``,
    NaN where not computed; ``best`` its index, ``values`` the compared values ``N``)."""
    scored = np.isfinite(chi2) & kkt.feasible
    scored[best] = True
    second = _runner_up(np.where(scored, chi2, np.nan), scored, best)
    s = max(1.0, float(chi2[best]) / max(values, 1))
    gap = np.where(scored, (chi2 - chi2[best]) / s, np.inf)
    conf = 1.0 if second is None else float(-np.expm1(-0.5 * max(float(gap[second]), 0.0)))
    near = scored & (gap <= LR_95)
    loss = kkt.loss
    rank = int(np.sum(loss < loss[best])) if np.isfinite(loss[best]) else 0
    return replace(
        kkt,
        found=int(kkt.candidates[best]),
        second=None if second is None else int(kkt.candidates[second]),
        confidence=conf,
        loss_rank=rank,
        criterion="likelihood",
        misfit=chi2.copy(),
        plausible=tuple(int(t) for t in kkt.candidates[near]),
        determined=bool(not np.any(near & (np.arange(chi2.size) != best))),
    )


def scan_profiles(
    names: Sequence[str],
    cands: IntArray,
    R: Sequence[list[Array]],
    feasible: Sequence[NDArray[np.bool_]],
    theta: Array,
    min_confidence: float,
    likelihood: tuple[Sequence[Array], IntArray, Sequence[int]] | None = None,
) -> list[KeyTimeProfile]:
    """Every demonstration's profile: by the inverse KKT loss at ``θ``, or — with
    ``likelihood = (χ² per demonstration, found indices, compared values)`` — by ``χ²``."""
    out = [
        kkt_profile(nm, cands, R[i], feasible[i], theta, min_confidence)
        for i, nm in enumerate(names)
    ]
    if likelihood is None:
        return out
    chi2, idx, values = likelihood
    return [likelihood_profile(p, chi2[i], int(idx[i]), values[i]) for i, p in enumerate(out)]


def _runner_up(score: Array, feasible: NDArray[np.bool_], best: int) -> int | None:
    others = np.flatnonzero(feasible & np.isfinite(score))
    others = others[others != best]
    return int(others[np.argmin(score[others])]) if others.size else None


def spans(times: Sequence[int]) -> str:
    """``14, 16..19, 40`` for the sorted steps ``times``."""
    out: list[str] = []
    ts = sorted(int(t) for t in times)
    start = prev = ts[0] if ts else 0
    for t in [*ts[1:], None]:
        if t is not None and t == prev + 1:
            prev = t
            continue
        out.append(str(start) if start == prev else f"{start}..{prev}")
        if t is not None:
            start = prev = t
    return ", ".join(out) if ts else ""


def undetermined_warning(key: str, profiles: Sequence[KeyTimeProfile]) -> str | None:
    """The sentence naming the key time and the demonstrations that do not determine it (the
    candidates that fit as well), or ``None`` when every one does."""
    bad = [p for p in profiles if not p.determined]
    if not bad:
        return None
    crit = bad[0].criterion
    each = "; ".join(
        f"{p.demo}: found {p.found}, {spans(p.plausible)} fit as well "
        f"(confidence {p.confidence:.2g})"
        for p in bad
    )
    why = (
        "by the inverse KKT loss, which under noise cannot tell key times that move only a "
        "cost (its noise part Hε ties the neighbours; scan with learner=robust_learner() and "
        "KeyTimeOptions(refine='auto'), which compare the candidates by the demonstrations' "
        "likelihood)"
        if crit == "kkt"
        else "by the demonstrations' likelihood at the learned θ"
    )
    return (
        f"key time {key} is not determined for {len(bad)} of {len(profiles)} "
        f"demonstration(s) {why} — {each}; θ learned at these key times may be wrong"
    )


def with_key_time_note(learned: object, warning: str) -> object:
    """A robust learner's result whose verdict starts with ``warning`` (the key times, not
    the recordings or the features, are then the first suspect); other results unchanged."""
    verdict = getattr(learned, "verdict", None)
    if not isinstance(verdict, str):
        return learned
    try:
        return replace(learned, verdict=f"{warning}; at these key times: {verdict}")  # type: ignore[type-var]
    except TypeError:
        return learned
