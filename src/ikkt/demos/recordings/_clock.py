"""The recorder's clock: sample times from time stamps, and the samples it lost.

An evenly sampling recorder numbers its samples by ticks of its step; a lost sample (a dropped
message, a missed control cycle) leaves its tick empty, and its stamps carry jitter (the
driver's or the transport's latency). :func:`time_model` chooses the times the import uses
(docs/recordings.md, step 2): on that clock or at the stamps, by which of the two the readings
are smoother at (:func:`smoother_at`), and by the stamps' distance to the clock when the
readings cannot tell (a recording at rest).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..noise import prediction_errors

Array = NDArray[np.float64]
Timing = Literal["auto", "uniform", "stamps"]
#: ``timing="auto"`` calls a stream uniform when every stamp is this fraction of a step or less
#: from the fitted line
UNIFORM_JITTER = 0.25
#: the most times the ticks are rounded again on their fitted line (they settle in 1–2)
TICK_PASSES = 5
#: intervals longer than this many steps are gaps whose ticks wait for the clock's step
LONG_GAP = 2.5
#: a clock locked on jittered stamps (:func:`_locked_ticks`) searches its step first on this
#: many samples, within ±:data:`LOCK_WIDTH` of the intervals' median
LOCK_SPAN = 1024
LOCK_WIDTH = 0.1
#: … trying its highest peaks in turn, this many at most
LOCK_PEAKS = 8
#: :func:`smoother_at` decides when the readings' roughness at one of the two timings is this
#: factor of the other's or more (noise alone moves the ratio by a few per cent)
SMOOTHER_RATIO = 1.1


def time_model(
    t: Array, timing: Timing = "auto", q: Array | None = None
) -> tuple[Array, dict[str, Any]]:
    """Sample times to use, and facts: timing, jitter (largest distance to the line), step,
    and the samples lost between the kept ones (``lost_samples``, ``gaps``).

    An evenly sampling recorder numbers its samples by ticks of its step; a sample it lost
    (a dropped message, a missed control cycle) leaves its tick empty. The ticks are found
    by :func:`sample_ticks` (the indices when the stamps are on no clock); the line is
    ``t = a + b·n`` fitted over them. Without lost samples the ticks are the indices.

    ``timing="auto"`` with the readings ``q`` (``(K, n)``) takes the times at which they are
    smoother (:func:`smoother_at`: ``timing_test`` in the facts); when they cannot tell (at
    rest), or without ``q``, the clock when every stamp is within :data:`UNIFORM_JITTER` of a
    step from it. Without ticks the indices' line is compared only when every stamp is within
    half a step of it (else samples were lost: the stamps)."""
    K = t.size
    median = float(np.median(np.diff(t))) if K > 1 else 0.0
    if K < 3:
        return t, {"timing": "stamps", "jitter_s": 0.0, "step_s": median}
    n = sample_ticks(t, median)
    ticked = n is not None
    if n is None:  # no even clock found: the line over the indices
        n = np.arange(K, dtype=np.float64)
    b, a = np.polyfit(n, t, 1)
    line = a + b * n
    jitter = float(np.max(np.abs(t - line)))
    uniform, test = timing == "uniform", None
    # the indices' line is no clock when stamps stray half a step off it (samples lost)
    if timing == "auto" and q is not None and (ticked or jitter < 0.5 * b):
        test = smoother_at(t, line, n, q)
    if timing == "auto":
        uniform = jitter <= UNIFORM_JITTER * b if test is None or test[0] is None else test[0]
    extra = {} if test is None else {"timing_test": test[1]}
    if uniform:
        facts: dict[str, Any] = {"timing": "uniform", "jitter_s": jitter, "step_s": float(b)}
        facts.update(extra)
        lost = int(n[-1]) - (K - 1)
        if lost:
            jumps = np.diff(n) - 1
            facts.update(lost_samples=lost, gaps=int(np.count_nonzero(jumps)))
            facts["longest_gap_s"] = float(b * np.max(jumps))
        return line, facts
    return t, {"timing": "stamps", "jitter_s": jitter, "step_s": median, **extra}


def smoother_at(
    stamps: Array, line: Array, n: Array, q: Array
) -> tuple[bool | None, dict[str, Any]]:
    """Whether the readings ``q`` (``(K, n)``) are smoother on the clock's ``line`` (``True``)
    than at the ``stamps`` (``False``), or ``None`` when they cannot tell; and the facts.

    Read at the wrong times a moving joint is off by its velocity times the timing error. Each
    reading is predicted by the cubic through its two neighbours on each side (at the times
    tested; only where the five samples are on consecutive ticks ``n``), and its error
    divided by the prediction's noise gain ``√(1 + Σw²)``: at the right times it is the
    sensor's noise alone (and the motion's fourth derivative, about equal at both), at the
    wrong ones the velocity times the timing errors on top. The sums of the squared errors
    over samples and joints decide when one is :data:`SMOOTHER_RATIO` times the other or more
    (``roughness_ratio`` = stamps' / clock's in the facts); a recording at rest, or stamps
    within the noise of the clock, leave it undecided."""
    K = stamps.size
    i = np.arange(2, K - 2)
    if q.ndim != 2 or q.shape[0] != K or i.size == 0:
        return None, {"roughness_ratio": 1.0, "samples": 0}
    i = i[(n[i + 2] - n[i - 2]) == 4]  # five consecutive ticks
    on_line, at_stamps = (
        float(np.sum(_roughness(line, q, i))),
        float(np.sum(_roughness(stamps, q, i))),
    )
    if not (on_line > 0.0 and at_stamps > 0.0 and np.isfinite(on_line + at_stamps)):
        return None, {"roughness_ratio": 1.0, "samples": int(i.size)}
    ratio = at_stamps / on_line
    facts = {"roughness_ratio": ratio, "samples": int(i.size)}
    if 1.0 / SMOOTHER_RATIO < ratio < SMOOTHER_RATIO:
        return None, facts
    return ratio > 1.0, facts


def timing_note(tinfo: dict[str, Any]) -> str | None:
    """What the import says when the readings chose the timing against the stamps' distance
    to the clock (:func:`time_model`), else ``None``."""
    test, step = tinfo.get("timing_test"), float(tinfo["step_s"])
    if not test or not step > 0.0:
        return None
    ratio, share = float(test["roughness_ratio"]), float(tinfo["jitter_s"]) / step
    if tinfo["timing"] == "uniform" and share > UNIFORM_JITTER:
        return (
            f"its stamps stray up to {1e3 * tinfo['jitter_s']:.3g} ms ({share:.2g} of a "
            f"sample) from the recorder's even clock, but the readings are smoother on the "
            f"clock ({ratio:.3g}× rougher at the stamps): read on the clock, the stamps' "
            "jitter taken as latency (timing='stamps' to use them)"
        )
    if tinfo["timing"] == "stamps" and share <= UNIFORM_JITTER:
        return (
            f"the readings are smoother at their stamps than on an even clock "
            f"({1.0 / ratio:.3g}× rougher on the clock): the recorder sampled unevenly "
            "(a polling loop?) and its stamps are the sample times — read at the stamps "
            "(timing='uniform' to take the samples as even)"
        )
    return None


def _roughness(times: Array, q: Array, i: NDArray[np.int_]) -> Array:
    """``(m,)`` the squared cubic-prediction errors of the readings ``i`` at ``times``
    (:func:`~ikkt.demos.noise.prediction_errors`), summed over joints."""
    r = prediction_errors(times, q, i)
    out: Array = np.sum(r * r, axis=1)
    return out


def sample_ticks(t: Array, step: float) -> Array | None:
    """``(K,)`` the tick of each stamp ``t`` on a clock of about ``step`` (0 at the first), or
    ``None`` when the stamps are on no even clock: by rounding the intervals
    (:func:`_rounded_ticks`), else — stamps that jitter more than a quarter step, whose
    intervals round a tick off — by a clock locked on the stamps (:func:`_locked_ticks`)."""
    n = _rounded_ticks(t, step)
    return _locked_ticks(t, step) if n is None and step > 0.0 and t.size > 2 else n


def _rounded_ticks(t: Array, step: float) -> Array | None:
    """``(K,)`` the ticks of the stamps ``t`` from their intervals, or ``None`` when an
    interval is under half a step.

    Short intervals (up to :data:`LONG_GAP` steps) are rounded in steps; they give the clock's
    step as the slope of the stamps over their ticks, pooled over the runs between longer gaps
    (``step`` — the intervals' median — is raised by lost samples, and 2 % off it a 40 ms gap at
    500 Hz was one tick short); the long gaps are rounded in that step; then every stamp is
    rounded on the line through the ticks until they settle."""
    if not step > 0.0 or t.size < 2:
        return None
    d = np.diff(t)
    long = d > LONG_GAP * step
    short = np.round(d / step)
    run = np.concatenate([[0], np.cumsum(long)])  # the run of consecutive-ish samples of each
    n = np.concatenate([[0.0], np.cumsum(np.where(long, 0.0, short))])  # ticks within runs
    b = _pooled_slope(n, t, run)
    if b is None or not b > 0.5 * step:
        return None
    n = np.concatenate([[0.0], np.cumsum(np.where(long, np.round(d / b), short))])
    for _ in range(TICK_PASSES):
        if n[-1] < 2 or not np.all(np.diff(n) >= 1):
            break
        b, a = np.polyfit(n, t, 1)
        new = np.round((t - a) / b)
        new -= new[0]
        if np.array_equal(new, n):
            break
        n = new
    return n if np.all(np.diff(n) >= 1) else None


def _locked_ticks(t: Array, step: float) -> Array | None:
    """``(K,)`` the ticks of stamps ``t`` that jitter up to nearly half a ``step``, or ``None``.

    Stamps ``t = a + b·n + δ`` with ``|δ| < b/2`` cluster in phase on a clock of the right step
    ``b``: ``|mean exp(2πi t/b)|`` peaks there (for jitter uniform in ±0.4 steps at 0.23,
    against ``1/√K`` elsewhere). ``b`` is searched around ``step`` on the first
    :data:`LOCK_SPAN` samples (of few samples a noise peak can be higher: the
    :data:`LOCK_PEAKS` highest peaks are tried in turn), then on four times as many within
    the last search's resolution, up to all; ``a`` is the phase of the peak. The ticks are the
    stamps rounded on that line (the peak's ``b`` can be a tenth of a step off over the
    recording, a few stamps a tick), then on the least-squares line through them until they
    settle. A stamp half a step or more off the final line rejects the peak; none left:
    ``None`` (no even clock)."""
    t0 = t - t[0]
    m = min(t.size, LOCK_SPAN)
    span = max(float(t0[m - 1]) / step, 1.0)  # ticks the samples searched span
    grid = step * (
        1.0 + LOCK_WIDTH * np.linspace(-1, 1, 2 * int(np.ceil(8 * LOCK_WIDTH * span)) + 1)
    )
    power = _phase_power(t0[:m], grid)
    peak = (power[1:-1] >= power[:-2]) & (power[1:-1] >= power[2:])
    tops = 1 + np.flatnonzero(peak)
    for i in tops[np.argsort(-power[tops])][:LOCK_PEAKS]:
        n = _ticks_at(t0, float(grid[i]), m, span)
        if n is not None:
            return n
    return None


def _phase_power(t: Array, steps: Array) -> Array:
    """``|mean exp(2πi t/b)|`` for each step ``b`` in ``steps``."""
    out: Array = np.abs(np.exp(2j * np.pi * t[None, :] / steps[:, None]).mean(axis=1))
    return out


def _ticks_at(t0: Array, b: float, m: int, span: float) -> Array | None:
    """:func:`_locked_ticks` from the peak ``b`` found on ``m`` samples spanning ``span``
    ticks: refined on four times as many in turn, rounded, settled, checked."""
    while m < t0.size:
        width, m = 2.0 / (8.0 * span), min(t0.size, 4 * m)
        span = max(float(t0[m - 1]) / b, 1.0)
        grid = b * (1.0 + width * np.linspace(-1, 1, 2 * int(np.ceil(8 * width * span)) + 1))
        b = float(grid[int(np.argmax(_phase_power(t0[:m], grid)))])
    a = b * float(np.angle(np.exp(2j * np.pi * t0 / b).mean())) / (2.0 * np.pi)
    n = np.round((t0 - a) / b)
    for _ in range(TICK_PASSES):  # the line through the ticks, the stamps rounded on it
        b, a = np.polyfit(n, t0, 1)
        new = np.round((t0 - a) / b)
        if np.array_equal(new, n):
            break
        n = new
    n -= n[0]
    b, a = np.polyfit(n, t0, 1)
    if not (b > 0.0 and np.all(np.diff(n) >= 1) and np.max(np.abs(t0 - a - b * n)) < 0.5 * b):
        return None
    return n


def _pooled_slope(n: Array, t: Array, run: NDArray[np.int_]) -> float | None:
    """The slope of ``t`` over ``n`` with an intercept per ``run`` (least squares), or
    ``None`` when no run has two samples."""
    counts = np.bincount(run).astype(np.float64)
    mean_n = np.bincount(run, n) / counts
    mean_t = np.bincount(run, t) / counts
    dn, dt = n - mean_n[run], t - mean_t[run]
    den = float(dn @ dn)
    return float(dn @ dt) / den if den > 0 else None


def clock_ticks(t: Array, step: float | None = None) -> Array:
    """``(K,)`` the tick of each sample at times ``t`` (increasing, on an even clock: the
    import's or its own) on a clock of ``step`` (default: the median interval), 0 at the
    first: each interval rounded in steps, at least one."""
    if t.size < 2:
        return np.zeros(t.size)
    dt = np.diff(t)
    step = float(np.median(dt)) if step is None else step
    out: Array = np.concatenate([[0.0], np.cumsum(np.maximum(np.round(dt / step), 1.0))])
    return out


def lost_ticks(t: Array, tinfo: dict[str, Any]) -> Array | None:
    """The samples' ticks on the recorder's even clock when it lost some (else ``None``)."""
    return clock_ticks(t, float(tinfo["step_s"])) if tinfo.get("lost_samples") else None
