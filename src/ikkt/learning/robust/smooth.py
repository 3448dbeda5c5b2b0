"""Demonstrations smoothed in time: the easier problem the robust fit restarts from.

Under large noise the recordings lie outside the basin where Newton on the KKT conditions
finds ``x*(θ)`` from the usual starts, and the misfit stops in a local minimum. Smoothed
demonstrations lie closer to an optimal motion; the θ fitted to them is a start from which the
recordings themselves are fitted again (:attr:`RobustOptions.smoothed_start`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ...demos import Demonstration
from ...problem import MotionProblem

#: Savitzky–Golay window (samples) and polynomial order
WINDOW, ORDER = 7, 3
#: the filter's white-noise gain at interior samples: √Σc² of its coefficients
#: (−2, 3, 6, 7, 6, 3, −2)/21, i.e. √(147/441)
NOISE_GAIN = float(np.sqrt(147.0 / 441.0))


def smoothed(
    demos: Sequence[Demonstration], problems: Sequence[MotionProblem]
) -> list[Demonstration] | None:
    """Copies of ``demos`` with each joint's trajectory smoothed in time over ``[prefix; x]``
    (the prefix, the motion's start: the demonstration's, else its problem's, kept as it is),
    or ``None`` when a demonstration is shorter than the filter's window."""
    from scipy.signal import savgol_filter  # only when a fit is not explained

    out = []
    for d, pb in zip(demos, problems, strict=True):
        pre = np.asarray(pb.prefix if d.prefix is None else d.prefix, dtype=float)
        full: NDArray[np.float64] = np.vstack([pre, d.x])
        if full.shape[0] < WINDOW:
            return None
        smooth = savgol_filter(full, WINDOW, ORDER, axis=0, mode="interp")
        out.append(d.copy(x=smooth[pre.shape[0] :]))
    return out
