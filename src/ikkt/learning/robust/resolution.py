"""The recordings' resolution: the smallest residual a fit of an exact motion can reach.

A recording holds its values and its time stamps to a finite resolution, and the fit's motion
is a KKT point solved to a tolerance. On (nearly) noise-free recordings these set the residual,
not the noise: on the UR10 transfer of ``docs/robust-learning.md`` recorded without noise
(degrees printed to 1e-6, integer nanosecond stamps since the epoch that its generator computed
in float64: multiples of 256 ns, float64's spacing there) the residual was 1.35e-8 rad RMS with
θ exact to 4e-7, χ²/dof 2.05 against the difference-estimated σ: the stamps' rounding times the
motion's speed (up to 1.2 rad/s) is an error proportional to the speed, which the differences'
median — taken mostly where the motion is slow — does not see. The forward solver's own error
there was below 3e-10 rad, the fit's motion 1e-10 rad from the truth.

Per compared value the floor's variance is

    f² = s_j²/12 + (δ·v)²/12 + ε²

with ``s_j`` the step of joint ``j``'s readings (values on a lattice ``c + k·s``), ``δ`` the step
of the recording's stamps (times on a lattice finer than their intervals: a recorder that
samples unevenly and stamps to a clock's resolution), ``v`` the fitted motion's speed at the
sample [rad/s] (0 at rest) and ``ε`` the Newton tolerance of the fit's KKT solves (at least
1e-10 rad, the banded solves' precision). Rounding leaves an error uniform within a step,
hence the ``1/12``. A residual whose ``Σ r²/f²`` per degree of freedom is at most the misfit
threshold is exact to the recordings' resolution: the verdict says so and calls the fit
explained (:func:`~.verdict.misfit_verdict`), and no sample within ``GLITCH_SIGMAS·f`` of the
fitted motion is left out as a glitch (:func:`~.retime.drop_glitches`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...demos.noise import lattice_step, quantization_step
from .demo import DemoData
from .timing import TimedSamples

Array = NDArray[np.float64]
#: the precision of the fit's banded KKT solves [rad]: a Newton step cannot shrink below it
#: (:func:`~.fit.newton_tolerance`)
SOLVE_PRECISION = 1e-10


def stamp_step(times: ArrayLike) -> float:
    """The resolution of a recording's stamps [s]: their :func:`lattice_step` when it is finer
    than half their shortest interval, else 0 (stamps on an even clock, some samples lost,
    are the clock's ticks, not a rounding of the sampling times)."""
    t = np.asarray(times, dtype=np.float64)
    if t.size < 3:
        return 0.0
    step = lattice_step(t)
    shortest = float(np.min(np.diff(np.sort(t))))
    return step if 0.0 < step <= 0.5 * shortest else 0.0


def value_steps(values: Array, known: Array | None = None) -> Array:
    """``(n,)`` per joint the resolution of its readings ``values`` ``(m, n)``
    (:func:`~ikkt.demos.noise.quantization_step`, the import's ``encoder_step``), at least
    ``known`` (the steps the noise estimate found on the demonstrations)."""
    steps = quantization_step(values)
    if known is not None and known.shape == steps.shape:
        steps = np.maximum(steps, known)
    return steps


@dataclass(frozen=True)
class Floor:
    """One demonstration's resolution floor at its compared values.

    Attributes:
        sd: ``(m, n)`` the floor's standard deviation ``f`` per compared value [rad].
        stamp: its stamps' step ``δ`` [s] (0: none, or compared on its grid).
        steps: ``(n,)`` its readings' steps ``s`` per joint [rad] (0: continuous).
        residual: ``(m, n)`` the raw residual it is the floor of (:func:`raw_residual`).
    """

    sd: Array
    stamp: float
    steps: Array
    residual: Array


def raw_residual(d: DemoData, x: Array) -> Array:
    """``(m, n)`` the fitted motion of ``x`` ``(T, n)`` minus the recording where ``d`` compares
    them (:meth:`DemoData.residual` without the weights or the prewhitening of timed samples)."""
    ts = d.samples
    if isinstance(ts, TimedSamples):
        out: Array = ts.motion(x, d.prefix) - ts.values
        return out
    return d.residual(x)


def demo_floor(d: DemoData, x: Array, precision: float, known: Array | None = None) -> Floor:
    """The floor of demonstration ``d`` at the fitted trajectory ``x`` ``(T, n)``
    (``precision``: ``ε`` [rad]; ``known``: encoder steps found by the noise estimate), at
    its compared values (:func:`raw_residual`, kept in the floor)."""
    ts = d.samples
    values = ts.values if ts is not None else d.x
    steps = value_steps(values, known)
    r = raw_residual(d, x)
    var = np.broadcast_to(steps**2 / 12.0 + precision**2, r.shape).copy()
    stamp = 0.0
    if isinstance(ts, TimedSamples):  # a rounded stamp is off by the speed times its error
        stamp = stamp_step(ts.times)
        var += (stamp * ts.speed(x, d.prefix)) ** 2 / 12.0
    return Floor(np.sqrt(var), stamp, steps, r)


@dataclass(frozen=True)
class AtResolution:
    """The residual against the recordings' resolution (:func:`at_resolution`).

    Attributes:
        misfit: ``Σ r²/f²`` over the degrees of freedom (``r`` the raw residual,
            :func:`raw_residual`: under the hypothesis each value's mean square is ``f²``,
            whatever the weights and prewhitening of the likelihood).
        stamp: the largest stamps' step over the demonstrations [s].
        step: the largest readings' step over the demonstrations and joints [rad].
        precision: the fit's Newton tolerance ``ε`` [rad].
    """

    misfit: float
    stamp: float
    step: float
    precision: float


def at_resolution(
    data: Sequence[DemoData],
    xs: Sequence[Array],
    precision: float,
    fitted: int,
    known: Array | None = None,
) -> AtResolution:
    """The residual of the fitted trajectories ``xs`` of ``data`` against their floors
    (:func:`demo_floor`: each demonstration's residual, value and stamp steps computed once),
    per degree of freedom: the values compared less the ``fitted`` parameters (at least 1)."""
    chi2, stamp, step, values = 0.0, 0.0, 0.0, 0
    for d, x in zip(data, xs, strict=True):
        fl = demo_floor(d, x, precision, known)
        chi2 += float(np.sum((fl.residual / fl.sd) ** 2))
        values += fl.residual.size
        stamp, step = max(stamp, fl.stamp), max(step, float(np.max(fl.steps, initial=0.0)))
    return AtResolution(chi2 / max(values - fitted, 1), stamp, step, precision)
