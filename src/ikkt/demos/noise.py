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
#: the readings' step tells — encoder counts, or a noise-free file's last digit, not the last
#: printed digit of noisy readings — when its rounding (step/√12) is this share of σ̂ or more
TELLING_ROUNDING = 0.5
#: a lattice's differences may deviate this much (in steps) from whole multiples of its step
LATTICE_TOL = 0.05
#: fewer distinct values than this: no lattice is inferred in readings that never repeat (a
#: chance one is then likely)
MIN_DIFFERENCES = 20
#: … and in readings that repeat (encoder counts at rest), fewer than this
MIN_LEVELS = 6
#: the fraction of samples that repeat the previous reading exactly in encoder counts
MIN_REPEATS = 0.05
#: the step is searched as the smallest difference found divided by 1 … this
MAX_DIVISOR = 64


def telling_rounding(steps: ArrayLike, sigma: ArrayLike) -> NDArray[np.bool_]:
    """Per joint: whether the readings' step (:func:`quantization_step`, 0 where none) is
    rounding that shows beside the noise σ̂ (:data:`TELLING_ROUNDING`): an encoder's counts or
    a noise-free file's digits, not 1e-7 rad digits of readings with 1e-4 rad of noise."""
    s, g = np.asarray(steps, dtype=np.float64), np.asarray(sigma, dtype=np.float64)
    out: NDArray[np.bool_] = (s > 0) & (QUANTIZATION_SIGMA * s >= TELLING_ROUNDING * g)
    return out


def lattice_step(x: ArrayLike, min_values: int = MIN_DIFFERENCES + 1, ramps: bool = False) -> float:
    """The step ``s`` of a lattice ``c + k·s`` (``k`` integers) that every value of ``x`` lies
    on, within :data:`LATTICE_TOL` of a step; 0 when none is found above float64's own
    resolution of the values (continuous values, or fewer than ``min_values`` distinct ones).

    The step is the smallest gap between the sorted distinct values divided by the smallest
    ``m ≤`` :data:`MAX_DIVISOR` for which every gap is a whole multiple of it — the coarsest
    lattice: encoder counts printed to 6 decimals are on the encoder's, not the digits' — else
    the smallest of the gaps' differences (their distinct values' gaps, a few levels deep,
    are smaller multiples of the step: stamps 10 ms apart rounded to 256 ns are 39 000 steps
    apart) divided so; refined as the gaps' sum over the steps they span (on the small ones
    first: a gap of 1e8 steps needs the step to 1e-10 of itself). Without ``ramps``, values
    whose changes from one to the next (in the order given) are all one multiple of the step
    are no rounding: a ramp on an even grid is a lattice of its own increments. Readings
    printed in degrees to 1e-6 give 1.745e-8 rad; nanosecond stamps since the epoch
    written from float64, 256 ns."""
    a = np.asarray(x, dtype=np.float64).ravel()
    a = a[np.isfinite(a)]
    u = np.unique(a)
    if u.size < max(min_values, 2):
        return 0.0
    noise = 64.0 * float(np.finfo(np.float64).eps) * float(np.max(np.abs(u)))
    d = np.diff(u)
    d = np.sort(d[d > noise])
    if d.size < min_values - 1 or d.size == 0:
        return 0.0
    level = d
    for _ in range(4):  # the gaps, then the differences of their sorted distinct values
        if level.size == 0:
            break
        first = float(level.min())
        for m in range(1, MAX_DIVISOR + 1):
            s = _refined(d, first / m)
            if s > 0.0:
                return s if ramps or _varied(a, s) else 0.0
        level = np.diff(np.unique(level))
        level = level[level > 1e3 * noise]
    return 0.0


def _refined(d: NDArray[np.float64], s: float) -> float:
    """``s`` refined on the sorted gaps ``d`` when every one is a whole multiple of it (the
    small ones first), else 0."""
    for span in (10.0, 1e3, 1e6, np.inf):
        part = d[: int(np.searchsorted(d, span * s, side="right"))]
        if part.size == 0:
            continue
        k = np.round(part / s)
        if np.any(k < 1) or float(np.max(np.abs(part / s - k))) > LATTICE_TOL:
            return 0.0
        s = float(part.sum() / k.sum())
    return s


def _varied(a: NDArray[np.float64], s: float) -> bool:
    """Whether the changes of ``a`` from one value to the next span two multiples of ``s`` or
    more (a repeated value counts as none)."""
    k = np.unique(np.round(np.abs(np.diff(a)) / s))
    return int(np.count_nonzero(k)) >= 2


def quantization_step(q: ArrayLike) -> NDArray[np.float64]:
    """``(n,)`` the resolution of each joint's readings ``q`` ``(K, n)``, 0 where none is seen:
    their :func:`lattice_step`.

    Encoders report whole counts, and files print a finite number of digits: every recorded
    value of a joint is then ``c + k·s`` for one step ``s`` and integers ``k``, off the truth
    by up to ``s/2`` (uniformly: a standard deviation of ``s/√12`` once the joint moves). A
    joint at rest reads exactly the same count sample after sample, and the high-order
    differences that estimate the noise are exactly zero over the rest: their median says "no
    noise". Readings that repeat the previous one in at least :data:`MIN_REPEATS` of the
    samples (encoder counts at rest; noisy continuous values never repeat) are tested with
    :data:`MIN_LEVELS` distinct values or more, others — a moving joint printed to 1e-6
    degrees, whose readings rarely repeat — with more than :data:`MIN_DIFFERENCES`, and not
    as a ramp of one increment. Continuous values fail the test at once. A joint with too few
    distinct values to be tested (one that never moved by a count) gets the median step of
    the joints where one is found: its reading is as far from the truth as theirs.
    """
    a = np.asarray(q, dtype=np.float64)
    a = a.reshape(a.shape[0], -1) if a.ndim != 2 else a
    out, untested = np.zeros(a.shape[1]), np.zeros(a.shape[1], dtype=bool)
    for j in range(a.shape[1]):
        col = a[:, j][np.isfinite(a[:, j])]
        counts = col.size > 1 and float(np.mean(col[1:] == col[:-1])) >= MIN_REPEATS
        need = MIN_LEVELS if counts else MIN_DIFFERENCES + 1
        untested[j] = np.unique(col).size < need
        out[j] = lattice_step(col, need, ramps=counts)
    found = out[out > 0]
    if found.size:  # a joint that never left its count reads on the same kind of encoder
        out[untested & (out == 0)] = float(np.median(found))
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
