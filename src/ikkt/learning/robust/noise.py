"""The noise model: given σ or covariance, or σ estimated from high-order differences."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...demos import Demonstration
from ...demos.noise import QUANTIZATION_SIGMA, prediction_errors, quantization_step
from ...errors import InvalidInputError, LearningError
from ...problem import MotionProblem
from ..learner import demonstrations
from .options import RobustOptions
from .samples import RecordedSamples, recorded_samples
from .timing import TimedSamples

Array = NDArray[np.float64]


# ---------------------------------------------------------------------------------- noise
@dataclass
class NoiseEstimate:
    """The noise model: per-joint standard deviations and where they come from.

    Attributes:
        sigma: ``(n,)`` standard deviation per joint [rad].
        covariance: ``(n, n)`` covariance of one configuration.
        source: ``"given"`` (sigma), ``"covariance"``, ``"differences"`` (estimated from
            high-order differences) or ``"residual"`` (re-estimated from the fit's residual).
        per_joint: the estimate is per joint (``False``: pooled over joints, too few samples).
        samples: number of differences per joint used (0 when given).
        order: difference order used.
        recorded: demonstrations whose differences were taken at their recording's own
            samples (imported from recordings sparser than the grid,
            :func:`~ikkt.learning.robust.samples.recorded_samples`).
        steps: ``(n,)`` an encoder's step per joint where the values are whole counts
            (:func:`~ikkt.demos.noise.quantization_step`; 0 elsewhere), ``None`` when not
            looked for (σ given).
        rounding: ``(n,)`` the joints whose noise is the encoder's rounding (the
            differences' estimate at most :data:`ROUNDING_SHARE` × ``step/√12``): their
            repeated counts repeat the error (:func:`~.timing.run_weights`); ``None`` when
            not looked for.
        ar: ``(n,)`` the noise's lag-1 autocorrelation per joint, measured in the leading
            rest of recordings (:func:`rest_correlation`), when it is beyond white noise: the
            recorded samples are compared prewhitened (:attr:`~.timing.TimedSamples.ar`) and
            ``sigma`` is at least the rest's spread; ``None``: white.
        ar_rests: the rests it was measured in.
        floor: ``(n,)`` when the recordings declare their reading filter
            (:class:`~ikkt.demos.filters.ReadingFilter`) and their rests — or, without rests,
            their differences — show noise through it: on those joints the share of the noise
            variance that is white (added after the filter), NaN elsewhere; their samples are
            whitened with the filter's noise model (:attr:`~.timing.TimedSamples.floor`) and
            ``sigma`` is the rests' spread corrected for the filter's correlation
            (:mod:`.filtered`).
    """

    sigma: Array
    covariance: Array
    source: str
    per_joint: bool
    samples: int
    order: int
    recorded: int = 0
    steps: Array | None = None
    rounding: NDArray[np.bool_] | None = None
    ar: Array | None = None
    ar_rests: int = 0
    floor: Array | None = None


#: a joint's noise is its encoder's rounding when the differences' σ̂ is at most this times
#: ``step/√12`` (dithering noise of its own, as 1e-4 rad on 16-bit counts, is well above)
ROUNDING_SHARE = 1.5


def estimate_noise(
    demos: Sequence[Demonstration | str | Path] | Demonstration,
    order: int = 4,
    min_samples: int = 30,
    floor: float = 1e-9,
    recorded: Sequence[RecordedSamples | TimedSamples | None] | None = None,
) -> NoiseEstimate:
    """σ per joint from high-order differences of the recordings (no model needed).

    For white noise ``ε``, ``Δ^q ε`` has variance ``C(2q, q)·σ²`` (70σ² for ``q = 4``), while
    ``Δ^q x`` of a smooth motion is ``O(τ^q)``: the robust scale (1.4826 × median absolute
    value) of ``Δ^q x̂`` divided by ``√C(2q, q)`` estimates σ, and the median ignores the few
    kinks (contacts, via points) of an optimal motion. Per joint when every joint has at least
    ``min_samples`` differences, else pooled over joints. A demonstration imported from a
    recording sparser than its grid is differenced at the recording's own samples: the
    interpolated grid values hide the noise (a cubic spline has no 4th differences inside a
    recording interval). Samples read at uneven stamps (a recorder that sampled unevenly,
    :func:`~ikkt.demos.recordings.time_model`) give σ̂ also from their cubic-prediction
    errors at the stamps, and the smaller per joint is taken: each estimate is inflated by the
    motion only when its timing is wrong. Readings quantised by an encoder (a joint's values
    on a lattice of one step ``s``, repeated at rest:
    :func:`~ikkt.demos.noise.quantization_step`) are off by up to ``s/2`` even where their
    differences vanish: σ is at least ``s/√12`` there (the largest step found over the
    demonstrations, per joint).

    Args:
        demos: demonstrations (same number of joints), or their files (as :func:`ikkt.learn`).
        order: difference order ``q``.
        min_samples: per-joint sample count needed for per-joint estimates.
        floor: smallest returned σ [rad].
        recorded: per demonstration its recorded samples or ``None`` (default: found from
            the metadata, :func:`~ikkt.learning.robust.samples.recorded_samples`).

    Raises:
        LearningError: no demonstrations, or fewer than ``order + 1`` time steps in every
            demonstration.
        InvalidInputError: demonstrations with different numbers of joints or their joints
            in different orders (``joint_names``), or an ``order`` that is not an integer ≥ 1.
    """
    demos = demonstrations(demos)
    if isinstance(order, bool) or not isinstance(order, int) or order < 1:
        raise InvalidInputError(f"estimate_noise: order must be an integer ≥ 1, got {order!r}")
    _check_same_columns(demos)
    found = [recorded_samples(d) for d in demos] if recorded is None else list(recorded)
    values = [d.x if r is None else r.values for d, r in zip(demos, found, strict=True)]
    pairs = [(v, r) for v, r in zip(values, found, strict=True) if v.shape[0] > order]
    if not pairs:
        raise LearningError(
            f"cannot estimate the noise: every demonstration has ≤ {order} time steps; give "
            "RobustOptions(sigma=...)"
        )
    diffs = [np.diff(v, n=order, axis=0) for v, _ in pairs]
    stack = np.vstack(diffs)
    c = float(np.sqrt(sum(_binom(order, i) ** 2 for i in range(order + 1))))
    per_joint = stack.shape[0] >= min_samples
    sig = _robust_scale(stack, per_joint) / c
    at_times = [_uneven_differences(v, r, order) for v, r in pairs]
    if any(u is not None for u in at_times):  # the smaller: each estimate's timing right
        timed = np.vstack([d if u is None else u for d, u in zip(diffs, at_times, strict=True)])
        sig = np.minimum(sig, _robust_scale(timed, per_joint) / c)
    steps = np.max([quantization_step(v) for v in values], axis=0)
    rounding = (steps > 0) & (sig <= ROUNDING_SHARE * QUANTIZATION_SIGMA * steps)
    sig = np.maximum(np.maximum(sig, QUANTIZATION_SIGMA * steps), floor)
    n_rec, cov = sum(r is not None for r in found), np.diag(sig**2)
    return NoiseEstimate(
        sig, cov, "differences", per_joint, stack.shape[0], order, n_rec, steps, rounding
    )  # fmt: skip


def _check_same_columns(demos: Sequence[Demonstration]) -> None:
    """The demonstrations have the same joints in the same column order: σ̂ is per column
    (with another order the columns of other joints would be pooled)."""
    widths = {d.x.shape[1]: d for d in demos}
    if len(widths) > 1:
        shown = ", ".join(f"{d.label} has {n} joints" for n, d in widths.items())
        raise InvalidInputError(
            f"estimate_noise needs demonstrations with the same joints: {shown}; estimate "
            "each robot's noise separately"
        )
    orders = {d.joint_names: d for d in demos if d.joint_names is not None}
    if len(orders) > 1:
        shown = "; ".join(f"{d.label}: {', '.join(names)}" for names, d in orders.items())
        raise InvalidInputError(
            f"estimate_noise needs the demonstrations' columns in one joint order: {shown}; "
            "put them in the robot's order (Demonstration.check(problem)[0]) or use "
            "learn_robust, which does"
        )


def _robust_scale(stack: Array, per_joint: bool) -> Array:
    """``(n,)`` 1.4826 × the median absolute value per column of ``stack`` (or of all)."""
    if per_joint:
        out: Array = 1.4826 * np.median(np.abs(stack), axis=0)
        return out
    return np.full(stack.shape[1], 1.4826 * float(np.median(np.abs(stack))))


def _uneven_differences(
    v: Array, r: RecordedSamples | TimedSamples | None, order: int
) -> Array | None:
    """Of samples ``v`` at uneven times (stamps of a recorder that sampled unevenly), the
    readings' cubic-prediction errors at their times times ``√70``
    (:func:`~ikkt.demos.noise.prediction_errors`: the 4th difference at even times), which the
    motion does not inflate (its 4th differences at times up to a fifth of a step uneven
    doubled σ̂ at 100 Hz); ``None`` for samples on an even clock or another ``order``."""
    times = getattr(r, "times", None)
    if order != 4 or times is None or _on_a_clock(times):
        return None
    out: Array = prediction_errors(times, v) * np.sqrt(70.0)
    return out


def _on_a_clock(times: Array) -> bool:
    """Whether every interval of ``times`` is a whole number of the shortest (samples on an
    even clock, some perhaps lost), to 1e-6 of it."""
    d = np.diff(times)
    if d.size == 0 or not d.min() > 0.0:
        return True
    k = d / d.min()
    return bool(np.all(np.abs(k - np.round(k)) <= 1e-6))


def _binom(n: int, k: int) -> float:
    from math import comb

    return float(comb(n, k))


def noise_model(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
    opt: RobustOptions,
    recorded: Sequence[RecordedSamples | TimedSamples | None] | None = None,
) -> NoiseEstimate:
    n = problem.n
    if opt.covariance is not None:  # finite, symmetric, positive definite: RobustOptions
        cov = np.asarray(opt.covariance, dtype=float)
        if cov.shape != (n, n):
            raise InvalidInputError(
                f"RobustOptions.covariance must be ({n}, {n}) (one configuration of "
                f"{problem.robot.name!r}), got shape {cov.shape}"
            )
        return NoiseEstimate(np.sqrt(np.diag(cov)), cov, "covariance", True, 0, 0)
    if opt.sigma is not None:  # finite, > 0 and in range: RobustOptions
        sig = np.asarray(opt.sigma, dtype=float)
        if sig.ndim == 0:
            sig = np.full(n, float(sig))
        if sig.shape != (n,):
            raise InvalidInputError(
                f"RobustOptions.sigma must be a scalar or ({n},) per joint, got shape {sig.shape}"
            )
        return NoiseEstimate(sig, np.diag(sig**2), "given", True, 0, 0)
    return estimate_noise(demos, opt.difference_order, floor=opt.sigma_floor, recorded=recorded)


#: the leading rests' pooled lag-1 autocorrelation of a joint above this (and above
#: :data:`AR_SIGMAS` of its white-noise spread) makes its noise AR(1) (:func:`rest_correlation`)
AR_MIN = 0.3
AR_SIGMAS = 4.0
#: the AR(1) coefficient is kept below this (a random walk has no stationary variance)
AR_MAX = 0.95


def pooled_rests(demos: Sequence[Demonstration]) -> tuple[Array, Array, int, float] | None:
    """The recordings' leading rests (``metadata["recording"]["rest_noise"]``, measured at
    import without a model) pooled: per joint the lag-1 autocorrelation (bias-corrected) and
    the standard deviation, the number of rests and of their samples; ``None``: no rest."""
    rests = []
    for d in demos:
        meta = d.metadata.get("recording")
        r = meta.get("rest_noise") if isinstance(meta, dict) else None
        if isinstance(r, dict) and len(r.get("lag1", ())) == d.n:
            rests.append(r)
    if not rests:
        return None
    N = np.array([float(r["samples"]) for r in rests])
    lag = np.array([r["lag1"] for r in rests], dtype=np.float64)
    lag = lag + (1 + 4 * lag) / N[:, None]  # the lag-1 estimate about a mean is low by that
    sig = np.array([r["sigma"] for r in rests], dtype=np.float64)
    phi = (N[:, None] * lag).sum(axis=0) / N.sum()
    pooled = np.sqrt(((N - 1)[:, None] * sig**2).sum(axis=0) / max(float((N - 1).sum()), 1.0))
    return phi, pooled, len(rests), float(N.sum())


def _beyond(phi: Array, samples: float) -> NDArray[np.bool_]:
    return np.asarray((phi > AR_MIN) & (phi > AR_SIGMAS / np.sqrt(samples)))


def rest_correlation(demos: Sequence[Demonstration]) -> tuple[Array, Array, int] | None:
    """The noise's correlation from sample to sample as the recordings' leading rests show it
    (:func:`pooled_rests`): per joint the pooled lag-1 autocorrelation φ (0 where it is within
    white noise) and the pooled standard deviation, and the number of rests; ``None`` when no
    rest shows correlated noise. The residual's own correlation cannot tell filtered noise
    from a motion the features lack (both are smooth); the rest, where the robot does not
    move, can."""
    found = pooled_rests(demos)
    if found is None or not np.any(beyond := _beyond(found[0], found[3])):
        return None
    return np.where(beyond, found[0], 0.0), found[1], found[2]


def with_rest_correlation(noise: NoiseEstimate, demos: Sequence[Demonstration]) -> NoiseEstimate:
    """``noise`` with the AR(1) correlation of :func:`rest_correlation`, or on joints whose
    noise went through the recordings' declared filter that filter's (:mod:`.filtered`), and
    σ at least the rests' spread on those joints (the differences see only the noise's high
    frequencies); unchanged when the rests show none or σ was given."""
    from .filtered import filter_floor, filter_sigma, unrested

    if noise.source in ("given", "covariance"):
        return noise
    found = pooled_rests(demos)
    if found is None:
        return unrested(noise, demos)
    phi, spread, count, samples = found
    beyond = _beyond(phi, samples)
    floor = filter_floor(demos, phi, samples, noise)
    through = np.zeros_like(beyond) if floor is None else np.isfinite(floor)
    if not np.any(beyond | through):
        return noise
    sig = np.where(beyond | through, np.maximum(noise.sigma, spread), noise.sigma)
    if floor is not None:  # the rests' spread, corrected for the filter's correlation
        sig = np.where(through, filter_sigma(demos, floor), sig)
    ar = np.where(beyond & ~through, np.minimum(phi, AR_MAX), 0.0)
    return replace(noise, sigma=sig, covariance=np.diag(sig**2), ar=ar, ar_rests=count, floor=floor)
