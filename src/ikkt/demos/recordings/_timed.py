"""The samples the import keeps for robust learning's timing fit, and the readings' filter.

:func:`timed_record` is ``metadata["recording"]["timed"]`` (the samples at their times:
:mod:`ikkt.learning.robust.timing`); :func:`declare_filter` adds the filter the recorder
applied to them (:class:`~ikkt.demos.filters.ReadingFilter`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from ..filters import ReadingFilter, reading_filter
from ..sampling import grid_digest
from ._base import Array, IkktError, InvalidInputError, Recording

#: the samples kept for robust learning's timing fit beyond the motion's ends: this fraction
#: of the motion's samples (at least :data:`TAIL_MIN`) after its end, and as many before its
#: start when ``x₀`` is known (the task's): a slow start stays within the noise band of the
#: rest for long (a 10 s reach at 1 kHz: the import's onset 0.28 s late)
TAIL_SHARE = 0.1
TAIL_MIN = 2


def timed_record(
    t: Array, q: Array, s: int, e: int, t_a: float, D: float, x: Array, x0_known: bool
) -> dict:
    """``metadata["recording"]["timed"]``: the samples from ``x₀``'s (index ``s``; with
    ``x0_known`` from a lead of rest before it) to ``x_T``'s (``e``) and a tail of the rest
    after it, their times from ``t_a`` (where ``x₀`` was put), the imported duration ``D``,
    whether ``x₀`` is the sample at ``t_a`` itself (``x0_is_sample``: then it is not
    compared) and the grid's digest (robust learning fits the motion's onset and duration at
    these samples while the grid values are the import's: :mod:`ikkt.learning.robust.timing`)."""
    extra = max(TAIL_MIN, math.ceil(TAIL_SHARE * (e - s)))
    first = max(0, s - extra) if x0_known else s
    end = min(q.shape[0], e + 1 + extra)
    return {
        "t_s": [float(v) for v in t[first:end] - t_a],
        "q": q[first:end].tolist(),
        "duration_s": D,
        "x0_is_sample": not x0_known,
        "grid_digest": grid_digest(x),
    }


def declare_filter(meta: dict[str, Any], declared: ReadingFilter | str | None) -> None:
    """The declared filter (:func:`~ikkt.demos.filters.reading_filter`; ``None``: none) into
    ``meta`` and its ``timed`` samples, at the rate of the kept samples when it has none."""
    f = reading_filter(declared)
    if f is None:
        return
    t = np.asarray(meta["timed"]["t_s"], dtype=np.float64)
    rate = 1.0 / float(np.median(np.diff(t))) if t.size > 1 else float(meta["rate_hz"])
    try:
        d = f.at_rate(rate).to_dict()
    except IkktError as exc:
        raise InvalidInputError(f"{meta['source']}: {exc}") from None
    meta["reading_filter"] = d
    meta["timed"]["filter"] = d


def without_edges(rec: Recording, declared: ReadingFilter | str | None) -> Recording:
    """``rec`` without the first and last :meth:`~ReadingFilter.span` of its samples when
    its readings were smoothed forwards and backwards (a declared zero-phase filter): there
    they are the smoothing's padding transient, not the filtered motion — ``filtfilt`` starts
    the smoothed readings on the first noisy reading, and the import had taken that for the
    motion's onset (1 of 10 draws, 3e-4 rad of noise at 500 Hz). Kept whole when shorter than
    six spans, or the filter is not zero-phase."""
    try:
        f = reading_filter(declared)
        if f is None or not f.zero_phase or rec.K < 3:
            return rec
        edge = math.ceil(f.at_rate(rec.rate).span() * rec.rate)
    except IkktError:
        return rec  # declare_filter names what is wrong with it
    if edge < 1 or rec.K <= 6 * edge:
        return rec
    keep = slice(edge, rec.K - edge)
    t = rec.t[keep]
    note = (
        f"{rec.source}: left out the first and last {edge} samples ({edge / rec.rate:.3g} s): "
        f"the {f.describe()}'s transient at the recording's ends"
    )
    return replace(
        rec,
        t=t - t[0],
        q=rec.q[keep],
        t_start=rec.t_start + float(t[0]),
        warnings=[*rec.warnings, note],
        metadata={**rec.metadata, "edges_left_out": edge},
    )
