"""Held-out distances at a recording's own samples, after the best time alignment.

A held-out demonstration imported from a recording has grid values placed by the import's
timing, off by up to a sample and what stays within the noise band, and a continuous motion's
timing is not its grid's either: on recordings of the tutorial's wipe task padded with 0.5 s of
rest that alone puts a floor of ≈ 1 mm under every method's distance, ten times robust θ's
distance to recordings over the horizon. So when the import kept the recording's samples
(``metadata["recording"]["timed"]``) a plan is compared with the recording there: its motion
(the cubic spline through its grid values, at rest outside the horizon,
:class:`~ikkt.learning.robust.timing.TimedSamples`) at the samples, after the onset and the
duration that bring it closest to the recording in the distance reported (joint distances
aligned in joint space, weighted by the recording's noise level; tool distances in the tool's
positions), within :data:`~ikkt.learning.robust.timing.BOUND_SAMPLES` samples and a grid step
of the import's — two parameters for every method alike, as the robust fit fits them for the
training recordings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..demos import Demonstration
from ..problem import MotionProblem
from .robust.samples import recorded_samples
from .robust.timing import TimedSamples

Array = NDArray[np.float64]
#: Gauss–Newton steps of an alignment at most (it settles in 2–4)
ALIGN_STEPS = 12
#: a step of an alignment that does not lower the distance is halved at most this often
HALVINGS = 4
#: finite-difference step of the tool alignment's Jacobian (onset in grid steps, log h)
FD = 1e-5
#: the noise level the joint alignment weighs joints by when the import recorded none [rad]
DEFAULT_SIGMA = 1e-4


@dataclass(frozen=True)
class TimedHeldout:
    """A held-out recording's samples, its joint weights and its tool positions there."""

    samples: TimedSamples
    whiten: Array
    tips: Array


def timed_heldout(
    problem: MotionProblem, demo: Demonstration, tips: Callable[[Array], Array]
) -> TimedHeldout | None:
    """The samples of ``demo``'s recording to compare plans with (``None``: none kept, or the
    grid values are no longer the import's); ``tips``: the tool positions of configurations."""
    ts = recorded_samples(demo)
    if not isinstance(ts, TimedSamples):
        return None
    k = problem.prefix.shape[0]
    ts = ts if ts.k == k else replace(ts, k=k)
    sigma = demo.metadata["recording"].get("noise_sigma") or [DEFAULT_SIGMA] * problem.n
    sig = np.maximum(np.asarray(sigma, dtype=np.float64), 1e-9)
    return TimedHeldout(ts, np.diag(1.0 / sig), tips(ts.values))


def aligned_distances(
    held: TimedHeldout, problem: MotionProblem, x: Array, tips: Callable[[Array], Array]
) -> tuple[float, float]:
    """RMS joint [rad] and tool [m] distances of the motion of the plan ``x`` ``(T, n)`` from
    the recording at its samples, each after its own best onset and duration."""
    prefix = problem.prefix

    def joints(ts: TimedSamples) -> Array:
        return np.asarray(ts.residual(x, prefix) @ held.whiten.T).ravel()

    def tool(ts: TimedSamples) -> Array:
        return np.asarray(tips(ts.motion(x, prefix)) - held.tips).ravel()

    ts_j = _align(_start(held.samples, joints, problem.tau), joints)
    ts_t = _align(_start(held.samples, tool, problem.tau), tool)
    dq = ts_j.residual(x, prefix)
    dp = tips(ts_t.motion(x, prefix)) - held.tips
    return float(np.sqrt(np.mean(dq * dq))), float(np.sqrt(np.mean(np.sum(dp * dp, axis=1))))


def _start(ts: TimedSamples, residual: Callable[[TimedSamples], Array], tau: float) -> TimedSamples:
    """Where the alignment starts: the import's timing, or the onset within the bound (in
    steps of ``tau``) at which the plan's own duration (``T·τ``; the import's onset-only)
    lies closest, whichever is closer. Gauss–Newton from the import's timing alone stopped in
    a local minimum 0.14 s off behind zero-phase smoothing (16 mm for a plan at θ*)."""

    def cost(t: TimedSamples) -> float:
        r = residual(t)
        return float(r @ r)

    scale = np.log(tau / ts.step) if ts.duration_fitted else 0.0
    b = ts.bound if np.isfinite(ts.bound) else 0.0
    shifts = np.arange(-b, b + 0.5 * tau, tau) / ts.step
    return min([ts, *(ts.retimed(np.array([o, scale])) for o in shifts)], key=cost)


def _align(ts: TimedSamples, residual: Callable[[TimedSamples], Array]) -> TimedSamples:
    """The timing that minimises ``‖residual‖²`` (Gauss–Newton with a finite-difference
    Jacobian in the onset [steps] and ``log h``; a step that does not lower it is halved, up
    to :data:`HALVINGS` times: far from the recording's timing — an import whose onset lies
    0.14 s off, as behind zero-phase smoothing — the full step overshoots)."""
    r = residual(ts)
    best = float(r @ r)
    q = ts.timing_parameters
    for _ in range(ALIGN_STEPS):
        J = np.column_stack([(residual(ts.retimed(FD * e)) - r) / FD for e in np.eye(2)[:q]])
        d = np.zeros(2)
        d[:q] = np.clip(np.linalg.lstsq(J, -r, rcond=None)[0], -1.0, 1.0)
        for _ in range(HALVINGS + 1):
            trial = ts.retimed(d)
            rt = residual(trial)
            f = float(rt @ rt)
            if f < best:
                break
            d = 0.5 * d
        if not f < best:
            break
        ts, r, small, best = trial, rt, best - f <= 1e-9 * best, f
        if small:
            break
    return ts
