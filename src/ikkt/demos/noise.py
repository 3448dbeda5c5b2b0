"""Synthetic sensor noise on demonstrations (:func:`add_noise`)."""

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
