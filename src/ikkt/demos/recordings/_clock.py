"""The recorder's clock: sample times from time stamps, and the samples it lost.

An evenly sampling recorder numbers its samples by ticks of its step; a lost sample (a dropped
message, a missed control cycle) leaves its tick empty, and its stamps carry jitter (the
driver's or the transport's latency). :func:`time_model` chooses the times the import uses
(docs/recordings.md, step 2).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Timing = Literal["auto", "uniform", "stamps"]
#: ``timing="auto"`` calls a stream uniform when every stamp is this fraction of a step or less
#: from the fitted line
UNIFORM_JITTER = 0.25
#: the most times the ticks are rounded again on their fitted line (they settle in 1–2)
TICK_PASSES = 5
#: intervals longer than this many steps are gaps whose ticks wait for the clock's step
LONG_GAP = 2.5


def time_model(t: Array, timing: Timing = "auto") -> tuple[Array, dict[str, Any]]:
    """Sample times to use, and facts: timing, jitter (largest distance to the line), step,
    and the samples lost between the kept ones (``lost_samples``, ``gaps``).

    An evenly sampling recorder numbers its samples by ticks of its step; a sample it lost
    (a dropped message, a missed control cycle) leaves its tick empty. The ticks are found
    by :func:`sample_ticks` (the indices when stamps fall closer than half a step); the line
    is ``t = a + b·n`` fitted over them. Without lost samples the ticks are the indices."""
    K = t.size
    median = float(np.median(np.diff(t))) if K > 1 else 0.0
    if K < 3:
        return t, {"timing": "stamps", "jitter_s": 0.0, "step_s": median}
    n = sample_ticks(t, median)
    if n is None:  # stamps closer than half a step: no ticks; the line over the indices
        n = np.arange(K, dtype=np.float64)
    b, a = np.polyfit(n, t, 1)
    jitter = float(np.max(np.abs(t - (a + b * n))))
    if timing == "uniform" or (timing == "auto" and jitter <= UNIFORM_JITTER * b):
        facts: dict[str, Any] = {"timing": "uniform", "jitter_s": jitter, "step_s": float(b)}
        lost = int(n[-1]) - (K - 1)
        if lost:
            jumps = np.diff(n) - 1
            facts.update(lost_samples=lost, gaps=int(np.count_nonzero(jumps)))
            facts["longest_gap_s"] = float(b * np.max(jumps))
        return a + b * n, facts
    return t, {"timing": "stamps", "jitter_s": jitter, "step_s": median}


def sample_ticks(t: Array, step: float) -> Array | None:
    """``(K,)`` the tick of each stamp ``t`` on a clock of about ``step`` (0 at the first), or
    ``None`` when an interval is under half a step (no even clock).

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
