"""Refining θ by matching optimal motions to demonstrations (beyond the paper).

Inverse KKT (:func:`ikkt.learn`) is exact on optimal demonstrations and fast, but with
noisy demonstrations the KKT residual is dominated by the noise (an acceleration cost's
gradient is a fourth difference of ``x`` divided by ``τ⁴``), which biases θ. The remedy here is
the maximum-likelihood estimate under Gaussian noise on ``x``: minimise
``Σ_d ‖x*_d(θ) − x̂_d‖²`` over θ (log-parametrised, so θ > 0, normalised to Σ = 1), starting
from the inverse KKT estimate, by Levenberg–Marquardt with exact trajectory sensitivities
``∂x*/∂θ`` from the KKT conditions at each optimum (:func:`trajectory_sensitivity`). It costs
one forward solve and one banded sensitivity solve per demonstration and iteration: use it
when the demonstrations are noisy and the forward solves are affordable.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import parallel, progress
from ..checks import check_fields
from ..demos import Demonstration
from ..errors import InvalidInputError, LearningError, UnknownParameterError
from ..problem import MotionProblem
from ..solve import OptimizerOptions, Solution, optimize
from .learner import demonstrations
from .sensitivity import trajectory_sensitivity

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


@dataclass(frozen=True)
class RefineOptions:
    """Settings of :func:`refine_theta`.

    Attributes:
        max_iterations: Levenberg–Marquardt iterations (each: one forward solve and one
            sensitivity solve per demonstration).
        tol: stop when no log-parameter changes by more than this.
        damping_init: initial Levenberg–Marquardt damping (relative to diag(SᵀS)).
        active_tol: inequality rows with ``g ≥ −active_tol`` are held fixed in the sensitivity.
        fd_step: finite-difference step [rad] of the Lagrangian Hessian.
        floor: smallest θ_j / max θ at the start (parameters must be > 0 in log coordinates).
        max_step: largest change of any log-parameter per iteration (a trust region).
        forward: forward solver settings.
    """

    max_iterations: int = 30
    tol: float = 1e-6
    damping_init: float = 1e-3
    active_tol: float = 1e-7
    fd_step: float = 1e-6
    floor: float = 1e-3
    max_step: float = 1.0
    forward: OptimizerOptions = field(
        default_factory=lambda: OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-9)
    )

    def __post_init__(self) -> None:
        check_fields(
            self,
            counts=("max_iterations",),
            positive=("tol", "damping_init", "active_tol", "fd_step", "floor", "max_step"),
        )
        if not isinstance(self.forward, OptimizerOptions):
            raise InvalidInputError(
                f"RefineOptions.forward must be OptimizerOptions, got {type(self.forward).__name__}"
            )


@dataclass
class RefineResult:
    """Result of :func:`refine_theta`.

    Attributes:
        theta: θ by name, ``Σθ = 1``.
        free: the parameters that were fitted (the others are held at their start value).
        rms: root mean square of ``x*(θ) − x̂`` over all demonstrations and joints [rad].
        rms_start: the same at the start.
        iterations: iterations taken.
        converged: the step tolerance was reached.
        seconds: wall time.
    """

    theta: dict[str, float]
    free: tuple[str, ...]
    rms: float
    rms_start: float
    iterations: int
    converged: bool
    seconds: float


def refine_theta(
    problem: MotionProblem,
    demos: Sequence[Demonstration | str | Path] | Demonstration | str | Path,
    theta0: Mapping[str, float],
    free: Sequence[str] | None = None,
    options: RefineOptions | None = None,
) -> RefineResult:
    """θ whose optimal motions match the demonstrations best (trajectory matching).

    Minimises ``Σ_d ‖x*(θ, ŷ_d) − x̂_d‖²`` over the ``free`` parameters by Levenberg–Marquardt
    in ``log θ`` (which keeps θ > 0; the overall scale, which does not change ``x*``, is fixed
    by damping and the final normalisation). Sensitivities come from
    :func:`trajectory_sensitivity`. Under i.i.d. Gaussian noise on the joint values this is the
    maximum-likelihood estimate; it needs a start in the right basin, e.g. inverse KKT's θ.

    Args:
        problem: the problem.
        demos: the demonstrations (or their files; one or a list, as :func:`ikkt.learn`).
        theta0: the start (every parameter; free ones are floored at ``floor · max θ``).
        free: parameters to fit (default: all); the others are held at ``theta0``.
        options: settings.

    Raises:
        LearningError: no demonstrations, a forward solve at ``theta0`` does not converge, or
            its motion is not a strict local minimum (trial θ whose solves fail either way are
            rejected).
        InvalidInputError: a demonstration starts elsewhere than the problem's prefix, ``free``
            is empty or not a list of names, ``theta0`` is zero everywhere, or ``options`` is
            not :class:`RefineOptions`.
        UnknownParameterError: ``free`` or ``theta0`` names an unknown parameter.
        DemonstrationError: a demonstration that does not fit the problem.
    """
    t0 = time.perf_counter()
    if not isinstance(problem, MotionProblem):
        raise InvalidInputError(
            f"refine_theta needs a MotionProblem first, got {type(problem).__name__}"
        )
    if options is not None and not isinstance(options, RefineOptions):
        raise InvalidInputError(
            f"refine_theta options must be RefineOptions, got {type(options).__name__} "
            "(LearnOptions are ikkt.learn's, RobustOptions ikkt.learn_robust's)"
        )
    opt = options or RefineOptions()
    m = _Matcher(problem, demonstrations(demos), theta0, _free(problem, free), opt)
    sols = m.solve_all(m.z, None)
    S = m.sensitivities(m.z, sols)
    r = m.residual(sols)
    rms_start = float(np.sqrt(np.mean(r * r)))
    mu = opt.damping_init
    converged = False
    it = 0
    with progress.task("trajectory matching", total=opt.max_iterations, unit="it") as bar:
        for it in range(1, opt.max_iterations + 1):
            step = m.lm_step(sols, S, r, mu)
            dz = step.dz
            if step.accepted:
                m.z, sols, r, S = m.z + dz, step.sols, step.r, step.S
            mu = step.mu
            rms = np.sqrt(np.mean(r * r))
            log.debug("refine %d: rms %.3e, max |dlog θ| %.2e", it, rms, dz.max())
            bar.advance()
            if not step.accepted or float(np.max(np.abs(dz))) < opt.tol:
                converged = True
                break
    t = m.theta_of(m.z)
    t /= t.sum()
    return RefineResult(
        theta=dict(zip(problem.parameters, map(float, t), strict=True)),
        free=m.free,
        rms=float(np.sqrt(np.mean(r * r))),
        rms_start=rms_start,
        iterations=it,
        converged=converged,
        seconds=time.perf_counter() - t0,
    )


def checked_starts(problem: MotionProblem, demos: Sequence[Demonstration]) -> list[Any]:
    """Each demonstration checked against ``problem`` (:meth:`~ikkt.Demonstration.check`), as
    :func:`refine_theta` needs them: starting at the problem's prefix (its forward solves
    start there).

    Raises:
        InvalidInputError: a demonstration that starts elsewhere (named).
        DemonstrationError: a demonstration that does not fit the problem.
    """
    checked = [d.check(problem) for d in demos]
    for d, (_, prefix, _) in zip(demos, checked, strict=True):
        if not np.allclose(prefix, problem.prefix, rtol=0.0, atol=1e-12):
            raise InvalidInputError(
                f"refine_theta: {d.label} starts elsewhere than the problem's "
                "prefix; build the problem with that start (MotionProblem(..., prefix=...))"
            )
    return checked


def _free(problem: MotionProblem, free: Sequence[str] | None) -> tuple[str, ...]:
    """The parameters to fit: all (``None``), or at least one name of the problem's."""
    names = problem.parameters
    if free is None:
        return tuple(names)
    if isinstance(free, str) or not isinstance(free, (Sequence, set, frozenset)):
        raise InvalidInputError(
            f"refine_theta: free must be a list of parameter names, got {free!r}"
        )
    unknown = [f for f in free if f not in names]
    if unknown:
        raise UnknownParameterError(
            f"refine_theta: free names unknown parameter(s) {unknown}; the problem's "
            f"parameters are {list(names)}"
        )
    if not free:
        raise InvalidInputError(
            "refine_theta: free is empty, nothing to fit; name at least one parameter "
            f"(default None: all of {list(names)})"
        )
    return tuple(f for f in names if f in free)


@dataclass
class _Step:
    """The outcome of one Levenberg–Marquardt iteration of :class:`_Matcher`."""

    accepted: bool
    dz: Array
    mu: float
    sols: list[Solution]
    r: Array
    S: Array


class _Matcher:
    """Trajectory matching in ``z = log θ_free``: forward solves, residuals, LM steps."""

    def __init__(
        self,
        problem: MotionProblem,
        demos: Sequence[Demonstration],
        theta0: Mapping[str, float],
        free: tuple[str, ...],
        opt: RefineOptions,
    ) -> None:
        names = problem.parameters
        self.problem, self.demos, self.opt = problem, list(demos), opt
        self.free = free
        self.fi = [names.index(f) for f in self.free]
        th = problem.theta_vector(theta0).astype(float)
        if not th.max() > 0:
            raise InvalidInputError(
                "refine_theta: theta0 is zero on every parameter; start from a θ with some "
                "weight, e.g. inverse KKT's (ikkt.learn(problem, demos).theta) or uniform θ"
            )
        th /= th.max()
        th[self.fi] = np.maximum(th[self.fi], opt.floor)
        self.th = th
        self.z = np.log(th[self.fi])
        self.x_hat = np.concatenate([d.x.ravel() for d in self.demos])
        self.checked = checked_starts(problem, self.demos)

    def theta_of(self, z: Array) -> Array:
        t = self.th.copy()
        t[self.fi] = np.exp(z)
        return t

    def solve_all(self, z: Array, warm: Sequence[Solution] | None) -> list[Solution]:
        """Forward solves for every demonstration's scene (warm-started from ``warm``)."""
        tv = self.theta_of(z)

        def solve(i: int) -> Solution:
            x, _, env = self.checked[i]
            init = x if warm is None else warm[i].x
            mult = None if warm is None else warm[i].multipliers
            return optimize(
                self.problem, tv, env, init=init, options=self.opt.forward, multipliers=mult
            )

        out = list(parallel.ordered_map(solve, range(len(self.demos))))
        for d, sol in zip(self.demos, out, strict=True):
            if not sol.converged:
                raise LearningError(f"refine: forward solve for {d.name!r} failed: {sol.reason}")
        return out

    def residual(self, sols: Sequence[Solution]) -> Array:
        return np.concatenate([s.x.ravel() for s in sols]) - self.x_hat

    def sensitivities(self, z: Array, sols: Sequence[Solution]) -> Array:
        """``∂x*/∂z`` of every demonstration stacked, ``(Σ N_d, free)``, at ``z``'s solutions.

        Raises:
            LearningError: a solution is not a strict local minimum.
        """

        def sensitivity(i: int) -> Array:
            env = self.checked[i][2]
            S = trajectory_sensitivity(
                self.problem, sols[i], env, self.opt.active_tol, self.opt.fd_step
            )
            out: Array = S[:, self.fi] * np.exp(z)[None, :]  # d x / d log θ
            return out

        return np.vstack(list(parallel.ordered_map(sensitivity, range(len(sols)))))

    def lm_step(self, sols: list[Solution], Sz: Array, r: Array, mu: float) -> _Step:
        """One Levenberg–Marquardt iteration from the solutions ``sols`` (their sensitivities
        ``Sz``, residual ``r``): raise ``mu`` until the residual decreases at a trial θ whose
        optimal motions are strict local minima (their sensitivities exist: a trial with a
        degenerate motion, e.g. a vanishing transition weight under mismatched
        demonstrations, is rejected like one that fits worse)."""
        g = Sz.T @ r
        H = Sz.T @ Sz
        f0 = float(r @ r)
        dz = np.zeros_like(self.z)
        while mu <= 1e8:
            # pinv: the overall scale of θ does not change x*, a null direction of H
            dz = -np.linalg.pinv(H + mu * np.diag(np.diag(H)), rcond=1e-10, hermitian=True) @ g
            big = float(np.max(np.abs(dz), initial=0.0))
            if big > self.opt.max_step:
                dz *= self.opt.max_step / big
            try:
                trial = self.solve_all(self.z + dz, sols)
                r_t = self.residual(trial)
                if float(r_t @ r_t) < f0:
                    S_t = self.sensitivities(self.z + dz, trial)
                    return _Step(True, dz, max(mu / 3.0, 1e-12), trial, r_t, S_t)
            except LearningError as exc:
                log.debug("refine: trial rejected (%s)", exc)
            mu *= 10.0
        return _Step(False, dz, mu, sols, r, Sz)
