"""Key times by the demonstrations' likelihood: the robust learner's criterion in the scan.

The plain scan (:func:`ikkt.learning.keytimes.scan_key_times`) ranks candidates by the inverse
KKT loss ``θᵀQ_d(t)θ``. Its noise part ``Hε`` (``H`` the Lagrangian Hessian, ``∝ 1/τ⁴`` for an
acceleration cost) is high-pass and unweighted: a key time that moves only a cost (a via point
at ``C``) changes the residual by one step's cost gradient, which that noise buries at σ =
1e-4 rad, while the motion itself moves by millimetres — what the likelihood sees. So, with a
robust learner, the key times are refined by maximum likelihood over ``(θ, t_d)``::

    min_{θ, t_d}  Σ_d χ²_d(t_d; θ),   χ²_d(t; θ) = ‖x*_d(θ; t) − x̂_d‖²_{Σ⁻¹}

(``x*_d(θ; t)``: the forward solver's optimum of the problem with its key time at ``t``,
warm-started at the recording; ``Σ`` the noise model the learner judged its misfit by). The
minimisation alternates ``t_d = argmin χ²_d(·; θ)`` over the feasible candidates and ``θ`` from
the learner at those key times until the key times stay; the first scoring covers every
feasible candidate, later ones the ``window`` candidates either side of each key time. A
θ biased by wrong key times (a via weight too small flattens the profile next to the true
step) can hold the alternation at them, so when the fit from the learner's θ at the plain
scan's key times is not explained by noise it is run again from uniform θ, and the lower
``Σ χ²`` wins.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from .. import parallel
from ..demos import Demonstration
from ..errors import LearningError
from ..problem import MotionProblem
from .multi import theta_of
from .robust.demo import DemoData
from .robust.newton import forward_motion
from .robust.noise import estimate_noise

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
#: χ²/N below which a result without its own verdict counts as explained by noise
EXPLAINED = 1.5


@dataclass
class Refined:
    """One alternation's outcome: key-time indices, ``χ²`` per demonstration and candidate at
    the final θ (NaN where not scored), the learner's result there, and ``Σ χ²``."""

    idx: IntArray
    chi2: list[Array]
    learned: object
    total: float
    rounds: int
    solves: int


class Likelihood:
    """``χ²_d(t; θ)`` for the demonstrations and candidates (problems built once each)."""

    def __init__(
        self,
        build: Callable[[int], MotionProblem],
        cands: IntArray,
        ds: Sequence[Demonstration],
        feasible: Sequence[NDArray[np.bool_]],
    ) -> None:
        self.build, self.cands, self.ds, self.feasible = build, cands, list(ds), feasible
        self.whiten = np.eye(0)
        self.problems: dict[int, MotionProblem] = {}
        self.solves = 0

    def set_noise(self, covariance: Array) -> None:
        """The noise model ``Σ`` (``(n, n)``, one configuration's) the ``χ²`` are against."""
        L = sla.cholesky(covariance, lower=True)
        self.whiten = sla.solve_triangular(L, np.eye(L.shape[0]), lower=True)

    def problem(self, j: int) -> MotionProblem:
        """Candidate ``j``'s problem (built at its first use)."""
        if j not in self.problems:
            self.problems[j] = self.build(int(self.cands[j]))
        return self.problems[j]

    def values(self, i: int) -> int:
        """The values demonstration ``i``'s ``χ²`` compares."""
        return int(self.ds[i].x.size)

    def chi2(self, i: int, j: int, theta: Array) -> float:
        """``χ²`` of demonstration ``i`` at candidate ``j`` (``inf``: the solver failed); one
        forward solve (counted by :meth:`profiles`)."""
        pb, d = self.problem(j), self.ds[i]
        x, prefix, env = d.check(pb)
        data = DemoData(d.name, np.asarray(x, dtype=float), prefix, env, self.whiten, pb)
        try:
            r = data.whitened(forward_motion(data, theta))
        except LearningError as exc:
            log.info("key-time likelihood: %s at t=%d: %s", d.name, self.cands[j], exc)
            return float("inf")
        return float(np.sum(r * r))

    def profiles(self, theta: Array, around: IntArray | None, window: int) -> list[Array]:
        """Per demonstration ``χ²`` at its feasible candidates (all, or those within
        ``window`` of ``around[i]``), NaN elsewhere. The solves are independent: they run in
        :func:`ikkt.parallel.current` processes (``with ikkt.parallel.workers(n):``), with
        the same numbers as in one."""
        todo: list[tuple[int, int]] = []
        for i, ok in enumerate(self.feasible):
            js = np.flatnonzero(ok)
            if around is not None:
                js = js[np.abs(js - around[i]) <= window]
            todo += [(i, int(j)) for j in js]
        for j in sorted({j for _, j in todo}):
            self.problem(j)  # built here, inherited by the worker processes
        out = [np.full(self.cands.size, np.nan) for _ in self.feasible]
        values = parallel.ordered_map(lambda ij: self.chi2(ij[0], ij[1], theta), todo)
        for (i, j), value in zip(todo, values, strict=True):
            out[i][j] = value
        self.solves += len(todo)
        return out


def _argmins(chi: list[Array], idx: IntArray) -> IntArray:
    """Each demonstration's lowest ``χ²`` (its current index where none is finite)."""
    out = idx.copy()
    for i, c in enumerate(chi):
        if np.any(np.isfinite(c)):
            out[i] = int(np.nanargmin(np.where(np.isfinite(c), c, np.nan)))
    return out


def _descend(
    lik: Likelihood,
    learn: Callable[[IntArray], object],
    ref: MotionProblem,
    idx: IntArray,
    theta: Array,
    learned: object | None,
    rounds: int,
    window: int,
) -> Refined:
    """Alternate ``t_d = argmin χ²_d(·; θ)`` and θ from the learner until the key times stay
    (``learned``: the learner's result at ``idx``, ``None`` when θ is only a start)."""
    first = lik.solves
    chi = lik.profiles(theta, None, window)
    used = 0
    for r in range(1, rounds + 1):
        used = r
        new = _argmins(chi, idx)
        if learned is not None and np.array_equal(new, idx):
            break
        idx, learned = new, learn(new)
        theta = theta_of(learned, ref)
        chi = lik.profiles(theta, idx, window)
    assert learned is not None
    total = float(sum(c[j] for c, j in zip(chi, idx, strict=True)))
    return Refined(idx, chi, learned, total, used, lik.solves - first)


def explained(r: Refined, values: int) -> bool:
    """The learner says noise explains its fit (its ``explained``), else ``Σχ²/N`` is low."""
    ok = getattr(r.learned, "explained", None)
    return bool(ok) if ok is not None else r.total <= EXPLAINED * values


def refine(
    lik: Likelihood,
    learn: Callable[[IntArray], object],
    ref: MotionProblem,
    idx: IntArray,
    learned: object,
    rounds: int,
    window: int,
) -> Refined:
    """Maximum likelihood over θ and the key times (module doc): from the learner's θ at the
    plain scan's key times ``idx``; unless that fit is explained, from uniform θ, then from
    the best key times all shifted by −1 and +1 (the lowest ``Σχ²`` wins)."""
    values = sum(lik.values(i) for i in range(len(lik.ds)))
    best = _descend(lik, learn, ref, idx, theta_of(learned, ref), learned, rounds, window)
    if explained(best, values):
        return best
    p = len(ref.parameters)
    other = _descend(lik, learn, ref, idx, np.full(p, 1.0 / p), None, rounds, window)
    best = other if other.total < best.total else best
    for shift in (-1, 1):  # every key time one step off, with a θ that compensates
        if explained(best, values):
            break
        moved = _shifted(best.idx, shift, lik.feasible)
        if np.array_equal(moved, best.idx):
            continue
        got = learn(moved)
        trial = _descend(lik, learn, ref, moved, theta_of(got, ref), got, rounds, window)
        log.info(
            "key-time likelihood: Σχ² %.4g, shifted by %+d: %.4g", best.total, shift, trial.total
        )
        best = trial if trial.total < best.total else best
    best.solves = lik.solves
    return best


def _shifted(idx: IntArray, shift: int, feasible: Sequence[NDArray[np.bool_]]) -> IntArray:
    """``idx + shift`` where that candidate is feasible, else ``idx``."""
    out = idx.copy()
    for i, ok in enumerate(feasible):
        j = int(idx[i]) + shift
        if 0 <= j < ok.size and ok[j]:
            out[i] = j
    return out


def refines(mode: str, learned: object, feasible: list[NDArray[np.bool_]]) -> bool:
    """Whether the likelihood refines the key times (``KeyTimeOptions.refine``): a choice
    left (a demonstration with more than one feasible candidate), inexact demonstrations,
    and ``"likelihood"`` or a learner's result with a noise model (a robust learner's)."""
    if mode == "none" or all(int(np.sum(f)) <= 1 for f in feasible):
        return False
    if getattr(learned, "exact", False):
        return False
    return mode == "likelihood" or getattr(learned, "noise_reference", None) is not None


def refine_key_times(
    mode: str,
    lik: Likelihood,
    learn: Callable[[IntArray], object],
    ref: MotionProblem,
    idx: IntArray,
    learned: object,
    rounds: int,
    window: int,
) -> Refined | None:
    """:func:`refine` when :func:`refines` says so (``mode``: ``KeyTimeOptions.refine``),
    against the learner's noise model; ``None`` otherwise. The learner runs once per set of
    key times (``learned`` is its result at ``idx``): the descents and shifts reach the same
    sets again, and the learners are deterministic."""
    if not refines(mode, learned, list(lik.feasible)):
        return None
    lik.set_noise(noise_covariance(learned, lik.ds))
    seen: dict[tuple[int, ...], object] = {tuple(map(int, idx)): learned}

    def learn_once(ix: IntArray) -> object:
        key = tuple(map(int, ix))
        if key not in seen:
            seen[key] = learn(ix)
        return seen[key]

    return refine(lik, learn_once, ref, idx, learned, rounds, window)


def unexplained_warning(
    key: str, r: Refined | None, lik: Likelihood, found: list[int]
) -> str | None:
    """With the refinement, when no θ explains the demonstrations at the key times it found,
    the sentence saying that they may be wrong (its confidences are conditional on θ)."""
    if r is None or explained(r, sum(lik.values(i) for i in range(len(lik.ds)))):
        return None
    misfit = getattr(r.learned, "misfit", None)
    level = "" if misfit is None else f" (χ²/dof {float(misfit):.3g})"
    return (
        f"key time {key}: the demonstrations' likelihood chose {found}, but no θ explains the "
        f"demonstrations at these key times{level}; the key times may be wrong — the "
        "alternation of θ and key times can stop where every key time is off with a θ that "
        "compensates, and each profile's confidence holds only at that θ — check them "
        "(e.g. scan_key_times with KeyTimeOptions(candidates=...) around them) before "
        "blaming the recordings or the features"
    )


def noise_covariance(learned: object, ds: Sequence[Demonstration]) -> Array:
    """The noise model a robust learner judged its misfit by (its ``noise_reference``), or
    the difference-based estimate from the demonstrations."""
    ref = getattr(learned, "noise_reference", None)
    cov = getattr(ref, "covariance", None)
    if cov is None:
        cov = estimate_noise(list(ds)).covariance
    return np.asarray(cov, dtype=float)
