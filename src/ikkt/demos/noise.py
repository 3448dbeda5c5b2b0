"""Synthetic sensor noise on demonstrations (:func:`add_noise`), encoder counts
(:func:`quantize`, :func:`quantization_step`) and the noise of readings at uneven times
(:func:`prediction_errors`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import DemonstrationError
from .demonstration import Demonstration


def add_noise(
    demos: Sequence[Demonstration] | Demonstration,
    sigma: float | ArrayLike,
    rng: np.random.Generator | int,
) -> list[Demonstration]:
    """Copies of ``demos`` with i.i.d. Gaussian noise of ``sigma`` [rad or m] on every joint value.

    Args:
        demos: the demonstrations (or one).
        sigma: the noise standard deviation, a scalar or ``(n,)`` per joint.
        rng: a :class:`numpy.random.Generator`, or an integer seed of a new one.

    ``sigma = 0`` returns the demonstrations unchanged; the copies record ``noise_sigma`` in
    their metadata (a float, or a list per joint).

    Raises:
        DemonstrationError: ``sigma`` negative, not finite, not numeric, or with another length
            than a demonstration's joints; ``rng`` neither a Generator nor a seed ≥ 0; an item
            that is not a Demonstration.
    """
    try:
        items = [demos] if isinstance(demos, Demonstration) else list(demos)
    except TypeError:
        raise DemonstrationError(
            f"add_noise: demos must be Demonstration objects, got {type(demos).__name__}"
        ) from None
    for i, d in enumerate(items):
        if not isinstance(d, Demonstration):
            raise DemonstrationError(
                f"add_noise: demos[{i}] is a {type(d).__name__}, not a Demonstration"
            )
    s = _noise_sigma(sigma)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
        rng = np.random.default_rng(int(rng))
    if not isinstance(rng, np.random.Generator):
        raise DemonstrationError(
            f"add_noise: rng must be a numpy Generator or an integer seed ≥ 0, got {rng!r}; "
            "e.g. add_noise(demos, sigma, np.random.default_rng(0))"
        )
    for d in items:
        if s.ndim == 1 and s.shape != (d.n,):
            raise DemonstrationError(
                f"add_noise: sigma has {s.size} entries (one per joint) but {d.label} has "
                f"n={d.n} joints"
            )
    if not np.any(s):
        return items
    noted = float(s) if s.ndim == 0 else s.tolist()
    return [
        d.copy(
            x=d.x + s * rng.standard_normal(d.x.shape),
            metadata={**d.metadata, "noise_sigma": noted},
        )
        for d in items
    ]


def _noise_sigma(sigma: object) -> NDArray[np.float64]:
    """σ of :func:`add_noise`: finite numbers ≥ 0, a scalar or one per joint."""
    try:
        s = np.asarray(sigma, dtype=float)
    except (TypeError, ValueError):
        s = np.array(np.nan)
    if s.ndim > 1 or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise DemonstrationError(
            f"noise sigma must be finite and ≥ 0 (a scalar or one per joint), got {sigma!r}"
        )
    return s


def quantize(q: ArrayLike, step: float | ArrayLike, zero: ArrayLike = 0.0) -> NDArray[np.float64]:
    """Readings of an encoder of resolution ``step`` [rad or m] (scalar or ``(n,)``) whose
    count 0 lies at ``zero`` (``(n,)`` or scalar): ``q`` rounded to the nearest
    ``zero + k·step``. ``step = 0`` leaves ``q`` as it is.

    Raises:
        DemonstrationError: ``step`` negative or not finite.
    """
    a = np.asarray(q, dtype=np.float64)
    s = np.asarray(step, dtype=np.float64)
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise DemonstrationError(f"quantize: step must be finite and ≥ 0, got {step!r}")
    if not np.any(s):
        return a.copy()
    z = np.asarray(zero, dtype=np.float64)
    safe = np.where(s > 0, s, 1.0)
    out: NDArray[np.float64] = np.where(s > 0, np.round((a - z) / safe) * safe + z, a)
    return out


#: a quantised signal's error is uniform within a step: standard deviation step/√12
QUANTIZATION_SIGMA = 1.0 / np.sqrt(12.0)
#: the value gaps may deviate this much (in steps) from whole multiples of the step
_LATTICE_TOL = 0.05
#: fewer distinct values than this: no step is inferred (a chance lattice is then likely)
_MIN_LEVELS = 6
#: the fraction of samples that must repeat the previous reading exactly
_MIN_REPEATS = 0.05
#: the step is searched as the smallest gap between distinct values divided by 1 … this
_MAX_DIVISOR = 64


def quantization_step(q: ArrayLike) -> NDArray[np.float64]:
    """``(n,)`` the resolution of each joint's readings ``q`` ``(K, n)``, 0 where none is seen.

    Encoders report whole counts: every recorded value of a joint is ``c + k·s`` for one step
    ``s`` and integers ``k``, and a joint at rest reads exactly the same value sample after
    sample. The high-order differences that estimate the noise are then exactly zero over
    the rest, and their median says "no noise" although each reading is off by up to
    ``s/2`` (uniformly: a standard deviation of ``s/√12`` once the joint moves). A joint is
    taken as quantised when it has at least :data:`_MIN_LEVELS` distinct values, repeats
    its reading exactly from one sample to the next in at least :data:`_MIN_REPEATS` of the
    samples (which is what deflates the differences; noisy continuous values never repeat)
    and all gaps between its distinct values are whole multiples of one step (within 5 % of
    it), the smallest gap divided by at most :data:`_MAX_DIVISOR` (a moving joint's readings
    rarely include neighbouring counts); ``s`` is the largest such step, refined as the
    gaps' sum over the steps they span. Continuous values fail the test at once. A joint
    that reads one value throughout (it never moved by a count) gets the median step of the
    joints where one is found: its reading is as far from the truth as theirs.
    """
    a = np.asarray(q, dtype=np.float64)
    a = a.reshape(a.shape[0], -1) if a.ndim != 2 else a
    out = np.zeros(a.shape[1])
    for j in range(a.shape[1]):
        col = a[:, j][np.isfinite(a[:, j])]
        u = np.unique(col)
        if u.size < _MIN_LEVELS or np.mean(col[1:] == col[:-1]) < _MIN_REPEATS:
            continue
        gaps = np.diff(u)
        smallest = float(gaps.min())
        for m in range(1, _MAX_DIVISOR + 1):  # the step divides the smallest gap
            k = np.round(gaps * (m / smallest))
            if float(np.max(np.abs(gaps * (m / smallest) - k))) <= _LATTICE_TOL:
                out[j] = float(gaps.sum() / k.sum())
                break
    found = out[out > 0]
    if found.size:  # a joint that never left its count reads on the same kind of encoder
        still = np.array(
            [np.unique(a[:, j][np.isfinite(a[:, j])]).size == 1 for j in range(a.shape[1])]
        )
        out[still] = float(np.median(found))
    return out


#: the neighbours that predict a reading in :func:`prediction_errors` (two on each side)
NEIGHBOURS = np.array([-2, -1, 1, 2])


def prediction_errors(
    times: NDArray[np.float64], q: NDArray[np.float64], i: NDArray[np.int_] | None = None
) -> NDArray[np.float64]:
    """``(m, n)`` each reading ``q[i]`` (``q`` ``(K, n)`` at ``times`` ``(K,)``) minus the cubic
    through its two neighbours on each side, over the prediction's noise gain ``√(1 + Σw²)``
    (``w`` the cubic's weights): for white noise of σ on a smooth motion its standard
    deviation is σ at any spacing of the times. At even times it is the 4th difference over
    ``√70``. ``i`` (default all with two neighbours each side) must lie in ``2..K−3``."""
    idx = np.arange(2, q.shape[0] - 2) if i is None else i
    nb = idx[:, None] + NEIGHBOURS[None, :]
    nodes, x = times[nb], times[idx]
    w = np.ones(nodes.shape)
    for a in range(4):
        for c in range(4):
            if a != c:
                w[:, a] *= (x - nodes[:, c]) / (nodes[:, a] - nodes[:, c])
    r = q[idx] - np.einsum("ma,man->mn", w, q[nb])
    out: NDArray[np.float64] = r / np.sqrt(1.0 + np.sum(w * w, axis=1))[:, None]
    return out
