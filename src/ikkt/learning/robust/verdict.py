"""The misfit verdict of robust learning: what ``χ²/dof`` against the reference σ says.

* about 1 (below ``misfit_threshold``): noise explains the residual;
* far above: no θ of the feature family explains the demonstrations — unless some were
  interpolated from recordings sparser than the grid whose samples could not be recovered:
  their noise on the grid is correlated and smoothed, the χ² test does not apply to them;
* far below 1 with a *given* σ (below :func:`too_low`): σ is larger than the data's noise, and
  θ's standard deviations and the "not supported" judgements made with it are too pessimistic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .noise import NoiseEstimate

Array = NDArray[np.float64]

#: with a given σ, ``χ²/dof`` below this means σ is larger than the data's noise: the
#: residual-implied σ is below half of it (a correct σ gives ≈ 1; interpolated recordings'
#: grid values, e.g. linear between samples, lower it to ≈ 2/3)
SIGMA_TOO_LARGE = 0.25
#: ... and below the χ² quantile of this probability at the fit's dof (few dof spread widely)
SIGMA_TOO_LARGE_P = 1e-3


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


def too_low(dof: int) -> float:
    """The ``χ²/dof`` below which a given σ is too large: :data:`SIGMA_TOO_LARGE`, or the
    :data:`SIGMA_TOO_LARGE_P` quantile of ``χ²_dof / dof`` when lower (few dof)."""
    from scipy.special import gammaincinv  # χ² quantile: 2·P⁻¹(dof/2, p)

    quantile = 2.0 * float(gammaincinv(0.5 * dof, SIGMA_TOO_LARGE_P)) / dof
    return min(SIGMA_TOO_LARGE, quantile)


def misfit_verdict(m: Misfit) -> tuple[str, bool]:
    """The sentence of :attr:`RobustResult.verdict`, and whether it says that the given σ is
    too large."""
    given = m.reference.source in ("given", "covariance")
    how = "given" if given else "difference-estimated"
    ratio = float(np.sqrt(m.misfit))
    if m.exact:
        text = (
            "the demonstrations satisfy the KKT conditions to numerical precision (exact "
            "demonstrations): θ is inverse KKT's"
        )
        return text, False
    if given and m.misfit < too_low(m.dof):
        return _sigma_too_large(m, ratio), True
    where = " at the recordings' samples" if m.recorded else ""
    if m.explained:
        return f"noise explains the residual (RMS {ratio:.2f}× the {how} σ{where})", False
    if m.unrecovered:
        return _not_applicable(m, ratio, how), False
    text = (
        "no θ in this feature family explains these demonstrations: the residual is "
        f"{ratio:.1f}× the {how} noise level{where}; add the missing features or check the "
        "recordings"
    )
    return text, False


def _sigma_too_large(m: Misfit, ratio: float) -> str:
    implied = float(np.sqrt(np.mean(m.sigma_model**2)))
    return (
        f"the given σ is larger than the data's noise: the residual is {ratio:.2g}× it "
        f"(residual-implied σ {implied:.2e} rad, RMS over joints; a correct σ gives χ²/dof "
        f"below {too_low(m.dof):.2g} at {m.dof} dof with probability < "
        f"{SIGMA_TOO_LARGE_P:.1%}); θ was fitted at the residual's level, but its standard "
        "deviations and the 'not supported by the data' judgements made with the given σ are "
        f"too pessimistic (≈ {1 / max(ratio, 1e-300):.3g}× too large); leave σ to be "
        "estimated (no --sigma, RobustOptions(sigma=None))"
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
