"""One recording, several demonstrations: the motions between rests.

A teaching session is often one file: the demonstrator moves, the robot rests, moves again (a
return to the start is a motion too). :func:`find_motions` finds each motion as the samples
that no rest of at least ``min_rest_s`` seconds covers — a rest being a window over which every
joint stays within ``±max(rest_tol, 8 σ̂)`` of its middle (``σ̂`` the recording's noise per
joint, :func:`~._rest.noise_sigma`; the import's trimming has the same band around the
rest). :func:`split_motions` cuts the recording in the middle of each rest between two motions,
so that every piece keeps rest before and after its motion, for
:func:`~._convert.to_demonstration` to trim and learning to time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, median_filter, minimum_filter1d

from ._base import Array, Recording, RecordingError
from ._rest import ONSET_SIGMAS, noise_sigma

#: a rest between two motions lasts at least this long [s] (``split_motions(min_rest_s=)``)
MIN_REST_S = 0.5
#: motions of fewer samples are a nudge or a glitch within the rest, not a motion
MIN_MOTION_SAMPLES = 5
#: the running median's width that the rests are found on (isolated glitches removed)
GLITCH_WIDTH = 5


@dataclass(frozen=True)
class Motion:
    """A motion of a recording between rests: samples ``first..last`` (indices), and the
    piece ``start..stop`` (a slice) that :func:`split_motions` cuts for it."""

    first: int
    last: int
    start: int
    stop: int


def find_motions(
    rec: Recording, min_rest_s: float = MIN_REST_S, rest_tol: float = 1e-3
) -> list[Motion]:
    """The motions of ``rec`` between rests of at least ``min_rest_s`` seconds (module
    docstring), in time order; one motion when it holds no such rest inside (or none, when the
    robot never moves).

    Raises:
        RecordingError: a ``min_rest_s`` or ``rest_tol`` that is not a number > 0 / ≥ 0.
    """
    if not (isinstance(min_rest_s, int | float) and math.isfinite(min_rest_s) and min_rest_s > 0):
        raise RecordingError(f"{rec.source}: min_rest_s must be > 0 s, got {min_rest_s!r}")
    if not (isinstance(rest_tol, int | float) and math.isfinite(rest_tol) and rest_tol >= 0):
        raise RecordingError(f"{rec.source}: rest_tol must be ≥ 0, got {rest_tol!r}")
    K = rec.K
    if K < 2:
        return []
    width = max(3, int(math.ceil(min_rest_s / float(np.median(np.diff(rec.t))))))
    if width > K:
        return [Motion(0, K - 1, 0, K)]
    half = np.maximum(rest_tol, ONSET_SIGMAS * noise_sigma(rec.q))
    # a glitch (an isolated reading or two far off) is no motion: a running median of 5 first
    smooth = median_filter(rec.q, size=(GLITCH_WIDTH, 1), mode="nearest")
    runs = _runs(~_still(smooth, width, 2.0 * half))
    runs = [_moving(smooth, a, b, half) for a, b in runs if b - a + 1 >= MIN_MOTION_SAMPLES]
    cuts = [0, *((b + a2) // 2 + 1 for (_, b), (a2, _) in zip(runs, runs[1:], strict=False)), K]
    return [Motion(a, b, int(cuts[i]), int(cuts[i + 1])) for i, (a, b) in enumerate(runs)]


def _moving(smooth: Array, a: int, b: int, half: Array) -> tuple[int, int]:
    """The run ``a..b`` of samples no rest covers narrowed to its motion: from the first
    sample beyond ``half`` of the run's first value on some joint to the last beyond it of
    the run's last value (a recording's leading rest shorter than the rests sought is in the
    run, not in the motion)."""
    seg = smooth[a : b + 1]
    out_start = np.flatnonzero(np.any(np.abs(seg - seg[0]) > half, axis=1))
    out_end = np.flatnonzero(np.any(np.abs(seg - seg[-1]) > half, axis=1))
    first = int(a + out_start[0]) if out_start.size else int(a)
    last = int(a + out_end[-1]) if out_end.size else int(b)
    return first, max(first, last)


def _still(q: Array, width: int, band: Array) -> np.ndarray:
    """``(K,)`` whether each sample lies in a window of ``width`` samples over which every
    joint's range is within its ``band``."""
    # windows [i, i + width): maximum/minimum filters centred at i + width // 2
    c = width // 2
    top = maximum_filter1d(q, size=width, axis=0, mode="nearest")
    low = minimum_filter1d(q, size=width, axis=0, mode="nearest")
    ok = np.all(top - low <= band, axis=1)  # the window centred at each sample
    ok[:c] = ok[c] if ok.size > c else False  # windows that would reach before the start
    ok[ok.size - (width - 1 - c) :] = ok[ok.size - (width - c)]  # ... or past the end
    # a sample is still when a still window covers it
    covered = maximum_filter1d(ok.astype(np.int8), size=width, mode="constant", cval=0)
    return covered.astype(bool)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The runs of ``True`` in ``mask``: ``(first, last)`` indices."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def split_motions(
    rec: Recording, min_rest_s: float = MIN_REST_S, rest_tol: float = 1e-3
) -> list[Recording]:
    """``rec`` cut into one recording per motion (:func:`find_motions`), each from the middle
    of the rest before it to the middle of the rest after it (the first from the recording's
    start, the last to its end): named ``SOURCE#k`` (``k`` from 1), with
    ``metadata["motion"]`` = ``{"index": k, "of": N, "source": ..., "from_s": ..., "to_s":
    ...}`` (the motion's first and last moving sample on the recording's clock).

    Raises:
        RecordingError: bad ``min_rest_s`` / ``rest_tol``, or a recording in which nothing
            moves (the message gives the band used).
    """
    motions = find_motions(rec, min_rest_s, rest_tol)
    if not motions:
        raise RecordingError(
            f"{rec.source}: no motion: every joint stays within ±max(rest_tol = {rest_tol:g}, "
            f"{ONSET_SIGMAS:g} σ̂) over the whole recording",
            path=rec.source,
        )
    out = []
    for k, m in enumerate(motions, 1):
        sl = slice(m.start, m.stop)
        facts = {
            "index": k,
            "of": len(motions),
            "source": rec.source,
            "from_s": float(rec.t[m.first]),
            "to_s": float(rec.t[m.last]),
            "min_rest_s": float(min_rest_s),
        }
        out.append(
            Recording(
                rec.t[sl],
                rec.q[sl],
                rec.joint_names,
                source=f"{rec.source}#{k}",
                t_start=rec.t_start,
                ignored_columns=rec.ignored_columns,
                warnings=list(rec.warnings),
                warning_kinds=rec.warning_kinds,
                metadata={**rec.metadata, "motion": facts},
            )
        )
    return out
