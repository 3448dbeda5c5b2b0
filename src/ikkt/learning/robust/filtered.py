"""Noise through a recorder's declared reading filter (:class:`~ikkt.demos.filters.ReadingFilter`).

A driver's filter after its encoder filters the noise with the motion: the noise is then
correlated as the filter's impulse response says, and its whitening is known up to the
share of white noise added after the filter (:attr:`~.noise.NoiseEstimate.floor`). The
leading rests tell which it is (their lag-1 nearer the filter's own or 0), and how much is
white (their 4th differences against the filter's gain on them); without rests the readings'
own differences tell (:func:`unrested`). σ is the rests' spread corrected for the part of it
the rest's mean takes along (:func:`filter_sigma_of`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...demos import Demonstration
from ...demos.recordings._clock import clock_ticks
from .noise import AR_SIGMAS, NoiseEstimate, _binom

Array = NDArray[np.float64]


def filter_floor(
    demos: Sequence[Demonstration], phi: Array, samples: float, noise: NoiseEstimate
) -> Array | None:
    """:attr:`NoiseEstimate.floor`, or ``None`` unless every recording with a rest declares
    its reading filter. A joint's noise went through the filter when the rests' pooled lag-1
    ``phi`` ``(n,)`` over ``samples`` is nearer the filter's own ``ρ_F`` (white noise through
    it) than 0 (white noise after it). When ``ρ_F`` is within :data:`AR_SIGMAS` of the
    white-noise spread ``1/√samples`` of 0 the rests cannot tell; then every joint's noise is
    taken to have gone through it, as a sensor's noise goes through its driver's filter (a
    first-order 20 Hz low-pass at 100 Hz, ρ_F = 0.29, with rests of 0.25 s: the residual's
    lag-1 0.26–0.30 taken as white, 0.03 so). The white share of such noise is what the
    rests' 4th differences (they see white noise whole and the filter's barely) leave of the
    rests' variance (:func:`white_share`)."""
    rests = _declared_rests(demos)
    if not rests:
        return None
    expected = [f.noise_correlation(1, interval)[1] for _, f, interval in rests]
    weights = [float(r["samples"]) for r, _, _ in rests]
    r1 = float(np.average(expected, weights=weights))
    through = phi > 0.5 * r1
    if not r1 > AR_SIGMAS / np.sqrt(samples):  # the rests cannot tell: noise, then the filter
        through = np.ones_like(phi, dtype=bool)
    if not np.any(through):
        return None
    return np.where(through, white_share(rests, noise), np.nan)


def white_share(rests: list[tuple[dict, Any, float | None]], noise: NoiseEstimate) -> Array:
    """``(n,)`` the share of the noise variance that is white when the rest is noise through
    the filter plus white noise: the rests' variance ``V`` (:func:`filter_sigma`) is
    ``σ_F² + σ_w²``, their 4th differences' white-scaled variance ``D`` (``rest_noise``'s
    ``differences``; else the fit's difference estimate, ``noise``) is ``g·σ_F² + σ_w²``
    with ``g`` the filter's gain on the differences (≪ 1 below the rate). White noise after
    the filter is taken as seen only where ``D`` exceeds ``g·V`` by :data:`SHARE_SIGMAS` of
    its standard error: the whitening of noise that near deterministic turns on shares of
    1e-4 (a 2nd-order Butterworth at 20 Hz read at 500 Hz: the residual's lag-1 0.01 with
    none, 0.17 with a share of 1.5e-4 that the motion's own differences made)."""
    stats = [r.get("differences") for r, _, _ in rests]
    order = noise.order
    if all(isinstance(d, dict) and d.get("count") for d in stats):
        M = np.array([float(d["count"]) for d in stats])  # type: ignore[index]
        sd = np.array([d["sigma"] for d in stats], dtype=np.float64)  # type: ignore[index]
        D, count = (M[:, None] * sd**2).sum(axis=0) / M.sum(), float(M.sum())
        order = int(stats[0]["order"])  # type: ignore[index]
    else:
        D, count = np.asarray(noise.sigma, dtype=np.float64) ** 2, float(max(noise.samples, 1))
    g = _difference_gain([(f, interval) for _, f, interval in rests], order)
    V = filter_sigma_of(rests, np.zeros_like(D)) ** 2
    seen = D > g * V * (1.0 + SHARE_SIGMAS * MAD_VARIANCE_SE / np.sqrt(count))

    def share_at(V: Array) -> Array:
        sf = np.clip((V - D) / max(1.0 - g, 1e-12), 0.0, V)
        return np.where(seen, np.clip(1.0 - sf / np.maximum(V, 1e-300), 0.0, 0.99), 0.0)

    # V depends on the share a little (the rests' mean correlation): once more at it
    return share_at(filter_sigma_of(rests, share_at(V)) ** 2)


def _declared(d: Demonstration) -> tuple[Any, float | None] | None:
    """``d``'s declared :class:`~ikkt.demos.filters.ReadingFilter` and the interval of its
    kept samples [s], or ``None`` when it declares none."""
    from ...demos.filters import ReadingFilter

    meta = d.metadata.get("recording")
    if not isinstance(meta, dict) or not meta.get("reading_filter"):
        return None
    t = np.asarray((meta.get("timed") or {}).get("t_s") or [], dtype=np.float64)
    interval = float(np.median(np.diff(t))) if t.size > 1 else None
    return ReadingFilter.from_dict(meta["reading_filter"]), interval


def _declared_rests(demos: Sequence[Demonstration]) -> list[tuple[dict, Any, float | None]] | None:
    """Per recording with a leading rest: its ``rest_noise``, its declared filter and its
    sample interval [s] (:func:`_declared`); ``None`` when one of them declares none."""
    out = []
    for d in demos:
        meta = d.metadata.get("recording")
        rest = meta.get("rest_noise") if isinstance(meta, dict) else None
        if not isinstance(rest, dict):
            continue
        found = _declared(d)
        if found is None:
            return None
        out.append((rest, *found))
    return out


#: white noise after a declared filter is seen when the differences exceed the filter's own
#: by this many standard errors (:func:`white_share`)
SHARE_SIGMAS = 3.0
#: the relative standard error of a variance from the median absolute value of ``M`` normal
#: values, times ``√M``: ``1.4826·median|x|`` has variance ``1.36·σ²/M``, its square a
#: relative standard error ``2·√1.36/√M``
MAD_VARIANCE_SE = 2.3


#: without rests, the readings' differences tell noise through a declared filter from white
#: noise after it when their predicted lag-1 correlations lie this far apart (a 2nd-order
#: Butterworth at 20 Hz read at 500 Hz: 0.00 against −0.80; a first-order low-pass: −0.75,
#: too close to tell, and its noise is compared as white)
DIFFERENCE_SEPARATION = 0.3


def _difference_covariance(rho: Array, q: int, lag: int) -> float:
    """The lag-``lag`` covariance of the ``q``-th differences of noise of unit variance and
    autocorrelation ``rho`` ``(≥ q + lag + 1,)``: ``Σ_jl c_j c_l ρ_|j−l−lag|`` with ``c`` the
    ``q``-th difference's weights."""
    c = np.array([(-1.0) ** k * _binom(q, k) for k in range(q + 1)])
    shift = np.subtract.outer(np.arange(q + 1), np.arange(q + 1)) - lag
    return float(c @ rho[np.abs(shift)] @ c)


def _difference_lag(rho: Array, q: int) -> float:
    """The lag-1 correlation of the ``q``-th differences of noise of autocorrelation ``rho``
    ``(≥ q + 2,)``."""
    return _difference_covariance(rho, q, 1) / _difference_covariance(rho, q, 0)


def _differences_filtered(
    demos: Sequence[Demonstration], filters: list[tuple[Any, float | None]], order: int
) -> bool:
    """Whether the recordings' own ``order``-th differences (at their kept samples, pooled
    over joints) are nearer in their lag-1 correlation to noise through the declared filters
    than to white noise — and the two are :data:`DIFFERENCE_SEPARATION` apart."""
    q = max(int(order), 1)
    white = _difference_lag(np.r_[1.0, np.zeros(q + 1)], q)
    through = float(
        np.mean([_difference_lag(f.noise_correlation(q + 1, i), q) for f, i in filters])
    )
    if abs(through - white) < DIFFERENCE_SEPARATION:
        return False
    num = den = 0.0
    for d in demos:
        timed = d.metadata["recording"].get("timed") or {}
        e = np.diff(np.asarray(timed.get("q") or np.zeros((0, d.n)), dtype=np.float64), q, axis=0)
        whole = _consecutive(np.asarray(timed.get("t_s") or [], dtype=np.float64), q + 1)
        if whole is not None and whole.size == e.shape[0]:  # samples lost: theirs left out
            num += float(np.sum((e[1:] * e[:-1])[whole[1:] & whole[:-1]]))
            den += float(np.sum(e[whole] ** 2))
            continue
        num += float(np.sum(e[1:] * e[:-1]))
        den += float(np.sum(e * e))
    measured = num / max(den, 1e-300)
    return abs(measured - through) < abs(measured - white)


def _consecutive(t: Array, width: int) -> NDArray[np.bool_] | None:
    """``(K − width + 1,)`` whether each run of ``width`` samples at times ``t`` ``(K,)`` lies
    on consecutive ticks of the recorder (its median interval), or ``None`` when all do."""
    if t.size <= width:
        return None
    ticks = clock_ticks(t)
    whole = ticks[width - 1 :] - ticks[: t.size - width + 1] == width - 1
    return None if np.all(whole) else whole


def _difference_gain(filters: list[tuple[Any, float | None]], order: int) -> float:
    """The variance of the ``order``-th differences of white noise through the filters (each
    read every ``interval``), averaged, relative to white noise's (``C(2q, q)·σ²``)."""
    q = max(int(order), 1)
    g = [_difference_covariance(f.noise_correlation(q, i), q, 0) for f, i in filters]
    return float(np.mean(g)) / _binom(2 * q, q)


def unrested(noise: NoiseEstimate, demos: Sequence[Demonstration]) -> NoiseEstimate:
    """``noise`` for recordings without a leading rest: unchanged, unless every one declares
    its reading filter and their own differences show noise through it
    (:func:`_differences_filtered`); then it is whitened by the filter's model, with σ the
    differences' estimate over their gain on the filter's noise (:func:`_difference_gain`:
    the differences see it barely)."""
    found = [_declared(d) for d in demos]
    filters = [f for f in found if f is not None]
    if len(filters) < len(found):
        return noise
    if not _differences_filtered(demos, filters, noise.order):
        return noise
    g = _difference_gain(filters, noise.order)
    sig = np.asarray(noise.sigma, dtype=np.float64) / np.sqrt(max(g, 1e-12))
    zero = np.zeros_like(sig)
    return replace(noise, sigma=sig, covariance=np.diag(sig**2), ar=zero, ar_rests=0, floor=zero)


def filter_sigma(demos: Sequence[Demonstration], floor: Array) -> Array:
    """``(n,)`` the standard deviation of noise through the recordings' declared filter (white
    share ``floor``) from their rests (:func:`filter_sigma_of`)."""
    return filter_sigma_of(_declared_rests(demos) or [], floor)


def filter_sigma_of(rests: list[tuple[dict, Any, float | None]], floor: Array) -> Array:
    """``(n,)`` the standard deviation of noise through the rests' declared filter (white share
    ``floor``) from their spread about the rest's mean, which misses the part of it the mean
    takes along: ``E s² = σ²·N(1 − ρ̄)/(N − 1)`` with ``ρ̄`` the mean correlation of the ``N``
    samples (the filter's; at 10 Hz zero-phase read at 500 Hz over 0.25 s of rest the spread
    is 0.89 of σ; corrected, 1.00)."""
    f = np.nan_to_num(np.asarray(floor, dtype=np.float64), nan=0.0)
    num, den = 0.0, 0.0
    for rest, filt, interval in rests:
        N = int(rest["samples"])
        rho = filt.noise_correlation(N - 1, interval)
        k = np.arange(1, N)
        rbar = (1.0 + 2.0 * (1.0 - f) * np.sum((1.0 - k / N) * rho[1:])) / N
        var = np.asarray(rest["sigma"], dtype=np.float64) ** 2 * (N - 1) / (N * (1.0 - rbar))
        num, den = num + (N - 1) * var, den + (N - 1)
    return np.asarray(np.sqrt(num / max(den, 1.0)), dtype=np.float64)
