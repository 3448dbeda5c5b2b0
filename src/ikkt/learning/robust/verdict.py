"""The misfit verdict of robust learning: what ``χ²/dof`` against the reference σ says.

* about 1 (below ``misfit_threshold``): noise explains the residual;
* far above: no θ of the feature family explains the demonstrations — unless some were
  interpolated from recordings sparser than the grid whose samples could not be recovered:
  their noise on the grid is correlated and smoothed, the χ² test does not apply to them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .noise import NoiseEstimate

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Misfit:
    """What the verdict is made of.

    Attributes:
        misfit: ``χ²/dof`` against ``reference``.
        dof: its degrees of freedom.
        explained: ``misfit`` is at most the threshold (or the demonstrations are exact).
        exact: the demonstrations are exact.
        reference: the noise level the misfit is measured against (given or estimated).
        sigma_model: ``(n,)`` the residual-implied σ per joint [rad].
        unrecovered: demonstrations interpolated from sparser recordings whose samples could
            not be recovered.
        recorded: demonstrations compared at their recording's samples.
    """

    misfit: float
    dof: int
    explained: bool
    exact: bool
    reference: NoiseEstimate
    sigma_model: Array
    unrecovered: tuple[str, ...] = ()
    recorded: int = 0


def misfit_verdict(m: Misfit) -> str:
    """The sentence of :attr:`RobustResult.verdict`."""
    given = m.reference.source in ("given", "covariance")
    how = "given" if given else "difference-estimated"
    ratio = float(np.sqrt(m.misfit))
    if m.exact:
        return (
            "the demonstrations satisfy the KKT conditions to numerical precision (exact "
            "demonstrations): θ is inverse KKT's"
        )
    where = " at the recordings' samples" if m.recorded else ""
    if m.explained:
        return f"noise explains the residual (RMS {ratio:.2f}× the {how} σ{where})"
    if m.unrecovered:
        return _not_applicable(m, ratio, how)
    return (
        "no θ in this feature family explains these demonstrations: the residual is "
        f"{ratio:.1f}× the {how} noise level{where}; add the missing features or check the "
        "recordings"
    )


def _not_applicable(m: Misfit, ratio: float, how: str) -> str:
    names = ", ".join(m.unrecovered)
    return (
        f"the χ² test does not apply: {len(m.unrecovered)} demonstration(s) ({names}) were "
        "interpolated from recordings sparser than the grid whose samples cannot be "
        "recovered (stamped timing of an older import, or values changed after it), so their "
        "noise on the grid is correlated and smoothed — 4th differences miss most of it and "
        "an i.i.d. χ² counts every recorded value several times; the residual "
        f"({ratio:.1f}× the {how} noise level) is no evidence of missing features: re-import "
        "the recordings (the import now records where the samples lie) or give σ"
    )
