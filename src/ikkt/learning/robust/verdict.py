"""The misfit verdict of robust learning: what ``χ²/dof`` against the reference σ says.

* about 1 (below ``misfit_threshold``): noise explains the residual;
* far above: no θ of the feature family explains the demonstrations — unless some were
  interpolated from recordings sparser than the grid whose samples could not be recovered:
  their noise on the grid is correlated and smoothed, the χ² test does not apply to them;
* above the threshold but at the recordings' resolution (:mod:`.resolution`: the readings'
  and stamps' steps, the KKT solves' tolerance): exact to that resolution — the noise is
  below what the recordings resolve, the fit is explained;
* far below 1 with a *given* σ (below :func:`too_low`): σ is larger than the data's noise, and
  θ's standard deviations and the "not supported" judgements made with it are too pessimistic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...demos.noise import telling_rounding
from .noise import NoiseEstimate
from .resolution import AtResolution
from .timing import V_MIN

Array = NDArray[np.float64]

#: with a given σ, ``χ²/dof`` below this means σ is larger than the data's noise: the
#: residual-implied σ is below half of it (a correct σ gives ≈ 1; interpolated recordings'
#: grid values, e.g. linear between samples, lower it to ≈ 2/3)
SIGMA_TOO_LARGE = 0.25
#: ... and below the χ² quantile of this probability at the fit's dof (few dof spread widely)
SIGMA_TOO_LARGE_P = 1e-3


#: a residual whose lag-1 autocorrelation exceeds this is not white (white noise: |ρ| ≲
#: 2/√values; measured, docs/sensor-models.json: white noise, dropouts, time-stamp jitter and
#: dithered encoder counts ≤ 0.03; an encoder's bare counts 0.3–0.4, noise through a 20 Hz
#: low-pass at 500 Hz 0.8–0.9)
CORRELATED = 0.1
#: ... and exceeds this many of its white-noise spread 1/√values
CORRELATED_SIGMAS = 4.0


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
        correlation: lag-1 autocorrelation of the whitened residual along the samples,
            pooled over joints and demonstrations.
        values: the number of residual values it is over.
        filtered: demonstrations whose motion was read through their recorder's declared
            filter (:class:`~ikkt.demos.filters.ReadingFilter`).
        resolution: the residual against the recordings' resolution, when noise did not
            explain it (:func:`~.resolution.at_resolution`), else ``None``.
    """

    misfit: float
    dof: int
    explained: bool
    exact: bool
    reference: NoiseEstimate
    sigma_model: Array
    unrecovered: tuple[str, ...] = ()
    recorded: int = 0
    correlation: float = 0.0
    values: int = 0
    filtered: int = 0
    resolution: AtResolution | None = None

    @property
    def correlated(self) -> bool:
        """The residual is correlated from sample to sample beyond what white noise gives
        (:func:`correlated`)."""
        return correlated(self.correlation, self.values)


def correlated(rho: float, values: int) -> bool:
    """Whether a lag-1 autocorrelation ``rho`` of ``values`` whitened residual values is
    beyond white noise: above :data:`CORRELATED` and above :data:`CORRELATED_SIGMAS` of its
    sampling spread ``1/√values`` under white noise."""
    return rho > max(CORRELATED, CORRELATED_SIGMAS / np.sqrt(max(values, 1)))


def too_low(dof: int) -> float:
    """The ``χ²/dof`` below which a given σ is too large: :data:`SIGMA_TOO_LARGE`, or the
    :data:`SIGMA_TOO_LARGE_P` quantile of ``χ²_dof / dof`` when lower (few dof)."""
    from scipy.special import gammaincinv  # χ² quantile: 2·P⁻¹(dof/2, p)

    quantile = 2.0 * float(gammaincinv(0.5 * dof, SIGMA_TOO_LARGE_P)) / dof
    return min(SIGMA_TOO_LARGE, quantile)


def misfit_verdict(m: Misfit) -> tuple[str, bool]:
    """The sentence of :attr:`RobustResult.verdict`, and whether it says that the given σ is
    too large; a residual correlated from sample to sample adds what that means."""
    text, too_large = _verdict(m)
    if m.correlated and not m.exact:
        text += "; " + (_rounding_repeats(m) if _by_resolution(m) else _correlated(m))
    if m.reference.ar is not None and not m.exact:
        text += "; " + _filtered(m)
    return text, too_large


def _filtered(m: Misfit) -> str:
    ref = m.reference
    rests = f"the leading rest of {ref.ar_rests} recording(s)"
    if ref.floor is not None:
        text = (
            "the noise was compared as noise through the recorders' declared filter ("
            f"{rests} does not show it white)"
        )
    else:
        lag = float(np.max(ref.ar)) if ref.ar is not None else 0.0
        text = (
            f"the noise at rest is correlated from sample to sample (lag-1 up to {lag:.2f} in "
            f"{rests}) and was compared as AR(1) noise"
        )
    if m.filtered and m.filtered >= m.recorded:
        return text + "; the motion was read through the recorders' declared filters"
    return text + (
        "; if the recorder filters its readings — the motion with the "
        "noise —, no noise model undoes that: θ is then biased (a 20 Hz low-pass at 500 Hz: "
        "28 % off while χ²/dof says explained, 3.6 % with the filter declared: "
        "docs/sensor-models.json); learn θ from unfiltered positions or declare the filter "
        "(ikkt import --filter, to_demonstration(reading_filter=...))"
    )


def _by_resolution(m: Misfit) -> bool:
    """The fit is explained by the recordings' resolution, not by noise."""
    return m.explained and m.resolution is not None


def _rounding_repeats(m: Misfit) -> str:
    """The residual's correlation when it is the recordings' rounding: a reading rounded
    the same way sample after sample where the motion rests or is slow."""
    rho = m.correlation
    factor = float(np.sqrt((1 + rho) / max(1 - rho, 1e-12)))
    return (
        f"the residual is correlated from sample to sample (lag-1 correlation {rho:.2f}): "
        "where the motion rests or is slow a reading repeats its rounding, so θ's standard "
        f"deviations, which count every sample as independent, are optimistic (≈ {factor:.2g}×)"
    )


def _correlated(m: Misfit) -> str:
    rho = m.correlation
    steps = m.reference.steps
    looked = steps is not None and steps.size > 0
    telling = np.zeros(0)
    if steps is not None and looked:
        telling = steps[telling_rounding(steps, m.reference.sigma)]
    step = float(np.max(telling)) if telling.size else 0.0
    systematic = "an offset of the readings or a motion the features lack"
    counts = "" if looked else "an encoder's repeated counts, "  # digits below the noise: none
    cause = (
        f"the readings are an encoder's whole counts (step {step:.2g} rad), whose repeated "
        f"counts repeat their rounding error, or {systematic}"
        if step > 0
        else "filtered readings (a driver's or a motion-capture pipeline's low-pass), "
        f"{counts}{systematic}"
    )
    if m.reference.floor is not None:
        cause += (
            "; noise through a declared filter is whitened only partly when it is very smooth "
            f"(the predictor stops before its error falls below {V_MIN:g} of the variance)"
        )
    factor = float(np.sqrt((1 + rho) / max(1 - rho, 1e-12)))
    return (
        f"but the residual is correlated from sample to sample (lag-1 correlation {rho:.2f}, "
        f"white noise ≈ 0 ± {1 / np.sqrt(max(m.values, 1)):.2g}): it is not white noise — "
        f"{cause} — so χ²/dof and θ's standard deviations, which count every sample as "
        f"independent, are optimistic (for noise of this correlation the standard deviations "
        f"by ≈ {factor:.2g}×)"
    )


def _verdict(m: Misfit) -> tuple[str, bool]:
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
    if _by_resolution(m):
        return _at_resolution(m, ratio, how, where), False
    if m.explained:
        return f"noise explains the residual (RMS {ratio:.2f}× the {how} σ{where})", False
    if m.unrecovered:
        return _not_applicable(m, ratio, how), False
    text = (
        "no θ in this feature family explains these demonstrations: the residual is "
        f"{ratio:.1f}× the {how} noise level{where}; "
    )
    if ratio >= FAR_RATIO:
        return text + _far(), False
    return text + "add the missing features or check the recordings", False


#: a residual this many times the noise level (RMS) is first of all a question of the import
#: (two wrist joints swapped in the joint map: 1395×, χ²/dof 1.95e6)
FAR_RATIO = 100.0


def _far() -> str:
    return (
        "at hundreds of noise levels and more, first check that the recordings are this "
        "task's motion as imported — the joint order and the units (ikkt import --joint-map, "
        "--degrees; ikkt inspect RECORDING lists its columns) —, then the missing features; "
        "the notes that follow, on the sensor, apply only once the import is right"
    )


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


def _at_resolution(m: Misfit, ratio: float, how: str, where: str) -> str:
    res = m.resolution
    assert res is not None
    parts = []
    if res.step > 0:
        parts.append(f"readings in steps of {res.step:.3g} rad")
    if res.stamp > 0:
        parts.append(
            f"time stamps in steps of {res.stamp:.3g} s (a stamp's rounding times the motion's "
            "speed)"
        )
    parts.append(f"the KKT solves' tolerance {res.precision:.1g} rad")
    return (
        "exact to the recordings' resolution: the residual, "
        f"{ratio:.2f}× the {how} σ{where}, is what the recordings' resolution leaves "
        f"(χ²/dof {res.misfit:.2f} against it: {', '.join(parts)}; docs/robust-learning.md, "
        "'Recordings without noise'), so no noise is left to explain and θ is as exact as "
        "the recordings allow"
    )
