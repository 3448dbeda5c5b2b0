"""Robust inverse KKT: θ from noisy, non-optimal demonstrations (errors-in-variables).

Plain inverse KKT (:func:`ikkt.learn.learn`) minimises the KKT residual at the recorded
``x̂``; with noise that residual is dominated by ``Hε`` (``H`` the Lagrangian Hessian, ``∝ 1/τ⁴``
for an acceleration cost) and θ is biased. :func:`learn_robust` instead finds the maximum
likelihood estimate under Gaussian noise on the joint values::

    min_{θ ∈ Δ, x̃_d, λ_d}  Σ_d ‖x̃_d − x̂_d‖²_{Σ⁻¹}
    s.t.  2M(x̃_d)θ + J_c(x̃_d)ᵀλ_d = 0,  c(x̃_d) = 0 (working rows),  λ_ineq ≥ 0,  g(x̃_d) ≤ 0

by a Gauss–Newton/SQP iteration in ``(x̃, λ, θ)`` with no inner forward solves: each
demonstration linearises its KKT conditions at ``x̃_d`` (one banded factorisation, see
:mod:`ikkt._robust_kkt`), which gives ``x̃_d(θ') ≈ x̃_d + g_d + D_dθ'`` for every next ``θ'``,
and returns ``p``-sized reductions; θ' then solves the ``p``-dimensional least-squares problem
``min Σ_d ‖x̃_d + g_d + D_dθ' − x̂_d‖²_{Σ⁻¹}`` over the simplex (exact active set). At the
fixed point ``x̃_d = x*_d(θ)`` and ``θ`` is stationary for trajectory matching. On exact
demonstrations the answer is plain inverse KKT's. The noise level is estimated from the data
(:func:`estimate_noise`) unless given; the residual against it is the misfit statistic; the
inverse Fisher information on the simplex's tangent space is θ's covariance.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from . import _robust_adapter as ad
from ._robust_demo import (
    DemoData,
    DemoReduction,
    DemoSolution,
    Linearisation,
    StepSettings,
    linearise,
    multipliers_by_term,
    reduce_at,
)
from .demos import Demonstration
from .errors import DemonstrationError, InvalidInputError, LearningError, UnknownParameterError
from .learn import LearnOptions, learn
from .problem import MotionProblem

log = logging.getLogger(__name__)
Array = NDArray[np.float64]

__all__ = [
    "NoiseEstimate",
    "RobustDemoFit",
    "RobustOptions",
    "RobustResult",
    "cramer_rao",
    "estimate_noise",
    "learn_robust",
]


# ---------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class RobustOptions:
    """Settings of :func:`learn_robust`.

    Attributes:
        sigma: noise standard deviation of the joint values [rad, or m for prismatic
            joints]: a scalar or ``(n,)`` per joint. ``None`` (default): estimated from the
            demonstrations (:func:`estimate_noise`).
        covariance: ``(n, n)`` noise covariance of one configuration (instead of ``sigma``).
        curvature: include the curvature of nonlinear features and constraints in the
            Lagrangian Hessian (exact sensitivities; costs ``s·n`` extra evaluations per
            demonstration once, ``s`` = 1 + the largest order of a nonlinear term). ``False``:
            Gauss–Newton Hessian only (cheaper, less efficient estimates).
        max_iterations: linearisations (outer iterations; each costs one evaluation of the
            problem per demonstration).
        max_inner: Levenberg–Marquardt iterations on θ per linearisation (each costs one
            banded factorisation per demonstration, no evaluation).
        chi2_tol: stop fitting θ when the misfit (a χ² in noise units) would fall by less
            than this: θ then changes by a small fraction of its standard deviation.
        x_tol: stop when every corrected trajectory moves by less than this times the
            smallest noise level per step, the active sets stay the same and θ has settled.
        fd_step: finite-difference step [rad] of the row Hessians.
        active_sigmas: at the start, inequality rows within this many noise standard
            deviations of 0 at ``x̂`` join the working set (rows with λ < 0 leave it later,
            violated rows join it).
        feasibility_tol: an inequality row with ``g(x̃) >`` this joins the working set.
        difference_order: order ``q`` of the differences that estimate σ (4: ``Δ⁴x̂`` has
            variance ``70σ²`` for white noise).
        misfit_threshold: ``χ²/dof`` above this means the feature family cannot explain the
            demonstrations.
        support_sigmas: a parameter with ``θ_j`` at 0 or below this many standard deviations
            is reported as not supported by the data.
        prune: refit without the unsupported parameters (their θ set to 0).
        exclude: parameter names held at θ = 0.
        sigma_floor: smallest noise level used [rad] (exact demonstrations estimate ~0).
        init: ``"plain"``: start from the best (lowest misfit) of plain inverse KKT's θ,
            uniform θ and their mean; ``"uniform"``: from uniform θ.
        exact_tol: demonstrations whose plain inverse KKT residual (the unexplained fraction
            of the squared cost gradient) is at most this are exact (optimal to numerical
            precision): θ is then inverse KKT's, which solves the KKT conditions exactly,
            while trajectory matching would only reach the demonstrations' own optimisation
            error divided by the sensitivities (≈ 1e-8 relative on box-slide). Noise of 1e-7
            rad already gives ≥ 1e-13.
    """

    sigma: float | ArrayLike | None = None
    covariance: ArrayLike | None = None
    curvature: bool = True
    max_iterations: int = 30
    max_inner: int = 30
    chi2_tol: float = 1e-3
    x_tol: float = 1e-2
    fd_step: float = 1e-6
    active_sigmas: float = 0.0
    feasibility_tol: float = 1e-9
    difference_order: int = 4
    misfit_threshold: float = 2.0
    support_sigmas: float = 2.0
    prune: bool = False
    exclude: tuple[str, ...] = ()
    sigma_floor: float = 1e-9
    init: str = "plain"
    exact_tol: float = 1e-16

    def validate(self, problem: MotionProblem) -> None:
        """Check the values against ``problem``.

        Raises:
            InvalidInputError: a bad value or shape.
            UnknownParameterError: ``exclude`` names an unknown parameter.
        """
        if self.sigma is not None and self.covariance is not None:
            raise InvalidInputError("RobustOptions: give sigma or covariance, not both")
        for name in ("chi2_tol", "x_tol", "fd_step", "misfit_threshold", "sigma_floor"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v <= 0:
                raise InvalidInputError(f"RobustOptions.{name} must be finite and > 0, got {v}")
        for name in ("active_sigmas", "feasibility_tol", "support_sigmas"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"RobustOptions.{name} must be finite and ≥ 0, got {v}")
        if int(self.max_iterations) < 1:
            raise InvalidInputError("RobustOptions.max_iterations must be ≥ 1")
        if int(self.difference_order) not in (2, 3, 4, 5, 6, 7, 8):
            raise InvalidInputError("RobustOptions.difference_order must be in 2..8")
        if self.init not in ("plain", "uniform"):
            raise InvalidInputError(
                f"RobustOptions.init must be 'plain' or 'uniform', got {self.init!r}"
            )
        if isinstance(self.exclude, str):
            raise InvalidInputError("RobustOptions.exclude must be a sequence of names, not a str")
        unknown = [e for e in self.exclude if e not in problem.parameters]
        if unknown:
            raise UnknownParameterError(
                f"RobustOptions.exclude names unknown parameter(s) {unknown}; the problem's "
                f"parameters are {list(problem.parameters)}"
            )


# ---------------------------------------------------------------------------------- noise
@dataclass
class NoiseEstimate:
    """The noise model: per-joint standard deviations and where they come from.

    Attributes:
        sigma: ``(n,)`` standard deviation per joint [rad].
        covariance: ``(n, n)`` covariance of one configuration.
        source: ``"given"`` (sigma), ``"covariance"`` or ``"differences"`` (estimated).
        per_joint: the estimate is per joint (``False``: pooled over joints, too few samples).
        samples: number of differences per joint used (0 when given).
        order: difference order used.
    """

    sigma: Array
    covariance: Array
    source: str
    per_joint: bool
    samples: int
    order: int


def estimate_noise(
    demos: Sequence[Demonstration],
    order: int = 4,
    min_samples: int = 30,
    floor: float = 1e-9,
) -> NoiseEstimate:
    """σ per joint from high-order differences of the recordings (no model needed).

    For white noise ``ε``, ``Δ^q ε`` has variance ``C(2q, q)·σ²`` (70σ² for ``q = 4``), while
    ``Δ^q x`` of a smooth motion is ``O(τ^q)``: the robust scale (1.4826 × median absolute
    value) of ``Δ^q x̂`` divided by ``√C(2q, q)`` estimates σ, and the median ignores the few
    kinks (contacts, via points) of an optimal motion. Per joint when every joint has at least
    ``min_samples`` differences, else pooled over joints.

    Args:
        demos: demonstrations (same number of joints).
        order: difference order ``q``.
        min_samples: per-joint sample count needed for per-joint estimates.
        floor: smallest returned σ [rad].

    Raises:
        LearningError: fewer than ``order + 1`` time steps in every demonstration.
    """
    diffs = [np.diff(d.x, n=order, axis=0) for d in demos if d.T > order]
    if not diffs:
        raise LearningError(
            f"cannot estimate the noise: every demonstration has ≤ {order} time steps; give "
            "RobustOptions(sigma=...)"
        )
    stack = np.vstack(diffs)
    c = float(np.sqrt(sum(_binom(order, i) ** 2 for i in range(order + 1))))
    per_joint = stack.shape[0] >= min_samples
    if per_joint:
        sig = 1.4826 * np.median(np.abs(stack), axis=0) / c
    else:
        sig = np.full(stack.shape[1], 1.4826 * float(np.median(np.abs(stack))) / c)
    sig = np.maximum(sig, floor)
    return NoiseEstimate(sig, np.diag(sig**2), "differences", per_joint, stack.shape[0], order)


def _binom(n: int, k: int) -> float:
    from math import comb

    return float(comb(n, k))


def _noise_model(
    problem: MotionProblem, demos: Sequence[Demonstration], opt: RobustOptions
) -> NoiseEstimate:
    n = problem.n
    if opt.covariance is not None:
        cov = np.asarray(opt.covariance, dtype=float)
        if cov.shape != (n, n):
            raise InvalidInputError(
                f"RobustOptions.covariance must be ({n}, {n}) (one configuration of "
                f"{problem.robot.name!r}), got shape {cov.shape}"
            )
        if not np.all(np.isfinite(cov)) or not np.allclose(cov, cov.T, rtol=1e-10, atol=0):
            raise InvalidInputError("RobustOptions.covariance must be finite and symmetric")
        if np.min(np.linalg.eigvalsh(cov)) <= 0:
            raise InvalidInputError("RobustOptions.covariance must be positive definite")
        return NoiseEstimate(np.sqrt(np.diag(cov)), cov, "covariance", True, 0, 0)
    if opt.sigma is not None:
        sig = np.asarray(opt.sigma, dtype=float)
        if sig.ndim == 0:
            sig = np.full(n, float(sig))
        if sig.shape != (n,):
            raise InvalidInputError(
                f"RobustOptions.sigma must be a scalar or ({n},) per joint, got shape {sig.shape}"
            )
        if not np.all(np.isfinite(sig)) or np.any(sig <= 0):
            raise InvalidInputError(
                f"RobustOptions.sigma must be finite and > 0 [rad], got {sig.tolist()}; for "
                "exact demonstrations use ikkt.learn"
            )
        return NoiseEstimate(sig, np.diag(sig**2), "given", True, 0, 0)
    return estimate_noise(demos, opt.difference_order, floor=opt.sigma_floor)


# ---------------------------------------------------------------------------------- result
@dataclass
class RobustDemoFit:
    """Per-demonstration outcome of :func:`learn_robust`.

    Attributes:
        name: the demonstration's name.
        x: ``(T, n)`` corrected trajectory ``x̃`` (a KKT point of the problem at θ̂).
        rms: RMS of ``x̃ − x̂`` over joints and time steps [rad].
        rms_over_sigma: ``rms`` divided by the RMS noise level σ̂ (≈ 1 when noise explains it).
        chi2: ``‖x̃ − x̂‖²_{Σ⁻¹}``.
        multipliers: per constraint term ``(nt, dim)`` at ``x̃`` (0 on inactive rows).
        n_active: active (working) constraint rows.
        max_violation: largest constraint violation at ``x̃``.
        min_inequality_multiplier: smallest active inequality multiplier (``inf`` with none).
    """

    name: str
    x: Array
    rms: float
    rms_over_sigma: float
    chi2: float
    multipliers: dict[str, Array]
    n_active: int
    max_violation: float
    min_inequality_multiplier: float


@dataclass
class RobustResult:
    """Result of :func:`learn_robust`.

    Attributes:
        parameters: parameter names (θ order).
        theta: θ̂ by name, ``Σθ = 1``.
        theta_vector: ``(p,)`` the same.
        std: per parameter, the standard deviation of θ̂ from the inverse Fisher information on
            the simplex's tangent space (the Cramér–Rao bound at θ̂; NaN for parameters not
            fitted).
        covariance: ``(p, p)`` that covariance (0 rows/columns for parameters not fitted).
        crb_rms: ``sqrt(mean_j var_j)`` over the fitted parameters.
        fisher: ``(p, p)`` ``Σ_d D_dᵀΣ⁻¹D_d``.
        noise: the noise model used (given or estimated).
        sigma_model: ``(n,)`` noise level per joint implied by the residual, ``sqrt(Σ (x̃ −
            x̂)²/dof)``.
        misfit: ``χ²/dof`` of the residual against the noise model (≈ 1: noise explains it).
        dof: degrees of freedom ``Σ_d N_d − (q − 1)`` (``q`` fitted parameters).
        explained: ``misfit ≤ threshold``.
        verdict: the sentence printed by :meth:`summary`.
        unsupported: parameters at θ = 0 or below ``support_sigmas`` standard deviations.
        unidentifiable: parameters the data do not determine, with the reason.
        fitted: parameters that were estimated.
        theta_start: the starting θ (plain inverse KKT, or uniform).
        demos: per demonstration.
        iterations: SQP iterations.
        converged: the tolerances were met.
        seconds: wall time.
        evaluations: problem evaluations per demonstration (cost unit for benchmarks).
        exact: the demonstrations were exact (KKT residual at numerical precision) and θ is
            plain inverse KKT's (see ``RobustOptions.exact_tol``).
        history: per iteration: inner steps, θ change, x̃ step, misfit, gain, violation.
    """

    parameters: tuple[str, ...]
    theta: dict[str, float]
    theta_vector: Array
    std: dict[str, float]
    covariance: Array
    crb_rms: float
    fisher: Array
    noise: NoiseEstimate
    sigma_model: Array
    misfit: float
    dof: int
    explained: bool
    verdict: str
    unsupported: list[str]
    unidentifiable: dict[str, str]
    fitted: tuple[str, ...]
    theta_start: dict[str, float]
    demos: list[RobustDemoFit]
    iterations: int
    converged: bool
    seconds: float
    evaluations: float = 0.0
    exact: bool = False
    history: list[dict[str, float]] = field(default_factory=list, repr=False)

    def summary(self) -> str:
        """σ̂, per-demo fit, θ ± std, the misfit verdict and the unsupported parameters."""
        src = {"given": "given", "covariance": "given covariance", "differences": "estimated"}
        sig = ", ".join(f"{s:.2e}" for s in self.noise.sigma)
        lines = [
            f"robust θ ({len(self.demos)} demonstrations, {self.iterations} iterations, "
            f"{'converged' if self.converged else 'NOT converged'}, {self.seconds:.2f} s)",
            f"  noise σ̂ per joint [rad] ({src.get(self.noise.source, self.noise.source)}): {sig}",
            "  residual-implied σ per joint [rad]: "
            + ", ".join(f"{s:.2e}" for s in self.sigma_model),
            f"  misfit χ²/dof = {self.misfit:.3g} (dof {self.dof}): {self.verdict}",
        ]
        for p in self.parameters:
            tag = ""
            if p in self.unidentifiable:
                tag = f"  (NOT identifiable: {self.unidentifiable[p]})"
            elif p in self.unsupported:
                tag = "  (not supported by the data)"
            std = self.std[p]
            pm = f" ± {std:.2g}" if np.isfinite(std) else ""
            lines.append(f"  {p:>20s} = {self.theta[p]:.6g}{pm}{tag}")
        lines.append(f"  Cramér–Rao RMS of θ (Σθ = 1): {self.crb_rms:.3g}")
        if self.unsupported:
            lines.append("  unsupported (θ ≈ 0 within noise): " + ", ".join(self.unsupported))
        for d in self.demos:
            lines.append(
                f"  demo {d.name}: RMS x̃ − x̂ {d.rms:.2e} rad = {d.rms_over_sigma:.2f} σ̂, "
                f"{d.n_active} active rows, violation {d.max_violation:.1e}"
            )
        return "\n".join(lines)


# ---------------------------------------------------------------------------------- learning
def learn_robust(
    problem: MotionProblem,
    demos: Sequence[Demonstration | str | Path],
    options: RobustOptions | None = None,
) -> RobustResult:
    """Learn θ from noisy demonstrations by maximum likelihood (errors in variables).

    Args:
        problem: the motion problem whose cost parameters are learned.
        demos: demonstrations (or paths of demonstration files) fitting the problem.
        options: settings (:class:`RobustOptions`); the noise level is estimated by default.

    Returns:
        A :class:`RobustResult`: θ̂ with its standard deviations, corrected trajectories,
        per-demonstration fit, noise estimate, misfit verdict and unsupported parameters.

    Raises:
        InvalidInputError: bad options (σ ≤ 0 or NaN, a covariance of the wrong shape, ...).
        LearningError: no demonstrations or cost parameters, fewer samples than parameters,
            or a singular KKT system.
        DemonstrationError: a demonstration that does not fit the problem.
    """
    t0 = time.perf_counter()
    opt = options or RobustOptions()
    opt.validate(problem)
    names = problem.parameters
    p = len(names)
    if p == 0:
        raise LearningError("the problem has no cost parameters: add cost terms to learn")
    demo_list = _load(demos)
    noise = _noise_model(problem, demo_list, opt)
    data = _demo_data(problem, demo_list, noise)
    samples = sum(d.x.size for d in data)
    if samples <= p:
        raise LearningError(
            f"{samples} recorded values for {p} parameters: robust learning needs more samples "
            "than parameters (more or longer demonstrations)"
        )
    settings = StepSettings(
        curvature=opt.curvature,
        fd_step=opt.fd_step,
        active_sigmas=opt.active_sigmas,
        feasibility_tol=opt.feasibility_tol,
    )
    fit = np.array([nm not in opt.exclude for nm in names])
    unident: dict[str, str] = {nm: "excluded by RobustOptions.exclude" for nm in opt.exclude}
    starts, theta_start, exact = _start(problem, demo_list, opt, noise, fit)
    lins = [linearise(problem, d, d.x, None, settings) for d in data]
    reds, sols, theta = _reduce_start(problem, lins, data, starts, settings)
    _mark_unidentifiable(reds, names, fit, unident)
    if not np.all(fit[theta > 0]):
        theta = np.where(fit, theta, 0.0)
        theta /= theta.sum()
        reds, sols = _reduce_all(problem, lins, data, theta, sols, settings)
    run = (0, True, [], exact)
    if not exact:
        theta, lins, reds, sols, run = _iterate(
            problem, data, noise, opt, settings, theta, fit, lins, reds, sols
        )
    reds, sols = _reduce_all(problem, lins, data, theta, sols, settings, fisher=True)
    return _finish(
        problem, data, noise, opt, theta, theta_start, lins, reds, sols, fit, unident, run, t0
    )


def _iterate(
    problem: MotionProblem,
    data: Sequence[DemoData],
    noise: NoiseEstimate,
    opt: RobustOptions,
    settings: StepSettings,
    theta: Array,
    fit: NDArray[np.bool_],
    lins: list[Linearisation],
    reds: list[DemoReduction],
    sols: list[DemoSolution],
) -> tuple[
    Array,
    list[Linearisation],
    list[DemoReduction],
    list[DemoSolution],
    tuple[int, bool, list[dict[str, float]], bool],
]:
    """The SQP loop: fit θ on the linearised misfit, move every x̃ by its step, relinearise.

    A trust region over iterations: the misfit at the new linearisation (for the new θ) is
    compared with the decrease the old one predicted; a poor ratio raises the smallest
    Levenberg–Marquardt damping of the next θ fit, a rise of the misfit undoes the step.
    """
    x_tol = max(opt.x_tol * float(np.min(noise.sigma)), 1e-12)
    history: list[dict[str, float]] = []
    converged = False
    outer = 0
    mu_min = 0.0
    last_active: list[NDArray[np.intp]] = []
    for outer in range(1, opt.max_iterations + 1):
        f_in = sum(r.misfit for r in reds)
        theta_new, reds_new, sols_new, inner, gain, mu = _fit_theta(
            problem, lins, data, theta, fit, reds, sols, opt, settings, mu_min
        )
        step = max(r.step for r in reds_new)
        settled = len(last_active) == len(sols_new) and all(
            np.array_equal(a, s.active_rows) for a, s in zip(last_active, sols_new, strict=True)
        )
        record = {
            "outer": outer,
            "inner": inner,
            "dtheta": float(np.max(np.abs(theta_new - theta))),
            "x_step": step,
            "misfit": f_in - gain,
            "gain": gain,
            "violation": max(lin.violation for lin in lins),
            "mu_min": mu_min,
        }
        history.append(record)
        log.debug("robust %d: %s", outer, record)
        if step <= x_tol and settled and gain <= opt.chi2_tol:
            theta, reds, sols = theta_new, reds_new, sols_new
            converged = True
            break
        if outer == opt.max_iterations:
            theta, reds, sols = theta_new, reds_new, sols_new
            break
        new_lins = [
            linearise(problem, d, lin.x + s.dx, (lin, s), settings)
            for d, lin, s in zip(data, lins, sols_new, strict=True)
        ]
        new_reds, new_sols = _reduce_all(problem, new_lins, data, theta_new, None, settings)
        f_next = sum(r.misfit for r in new_reds)
        ratio = (f_in - f_next) / gain if gain > opt.chi2_tol else 1.0
        record["ratio"] = ratio
        if ratio < 0.0 and gain > 10.0 * opt.chi2_tol:  # the model was wrong: undo, shrink
            mu_min = max(10.0 * mu, 1e-3)
            continue
        mu_min = max(10.0 * mu_min, 1e-3) if ratio < 0.25 else (0.0 if ratio > 0.75 else mu_min)
        last_active = [s.active_rows for s in sols_new]
        theta, lins, reds, sols = theta_new, new_lins, new_reds, new_sols
    return theta, lins, reds, sols, (outer, converged, history, False)


def _reduce_all(
    problem: MotionProblem,
    lins: Sequence[Linearisation],
    data: Sequence[DemoData],
    theta: Array,
    warm: Sequence[DemoSolution] | None,
    settings: StepSettings,
    fisher: bool = False,
) -> tuple[list[DemoReduction], list[DemoSolution]]:
    """:func:`reduce_at` for every demonstration (independent given θ: a map)."""
    guesses: Sequence[DemoSolution | None] = [None] * len(lins) if warm is None else warm
    pairs = [
        reduce_at(lin, d, theta, problem.n, g, settings, fisher)
        for lin, d, g in zip(lins, data, guesses, strict=True)
    ]
    return [r for r, _ in pairs], [s for _, s in pairs]


def _reduce_start(
    problem: MotionProblem,
    lins: Sequence[Linearisation],
    data: Sequence[DemoData],
    starts: Sequence[Array],
    settings: StepSettings,
) -> tuple[list[DemoReduction], list[DemoSolution], Array]:
    """Reductions at the start with the lowest misfit (one factorisation per demo and start)."""
    best: tuple[list[DemoReduction], list[DemoSolution], Array] | None = None
    best_f = np.inf
    for th in starts:
        try:
            reds, sols = _reduce_all(problem, lins, data, th, None, settings, fisher=True)
        except LearningError:
            continue
        f = sum(r.misfit for r in reds)
        log.debug("start %s: misfit %.4g", np.round(th, 3), f)
        if f < best_f:
            best, best_f = (reds, sols, th), f
    if best is None:
        raise LearningError(
            "the KKT system of a demonstration is singular at every starting θ: the problem's "
            "Hessian is singular on the constraints' null space (add a transition cost)"
        )
    return best


def _fit_theta(
    problem: MotionProblem,
    lins: Sequence[Linearisation],
    data: Sequence[DemoData],
    theta: Array,
    fit: NDArray[np.bool_],
    reds: list[DemoReduction],
    sols: list[DemoSolution],
    opt: RobustOptions,
    settings: StepSettings,
    mu_min: float = 0.0,
) -> tuple[Array, list[DemoReduction], list[DemoSolution], int, float, float]:
    """Levenberg–Marquardt over the simplex on ``Σ_d ‖x̃_d + dx_d(θ) − x̂_d‖²_{Σ⁻¹}``.

    Stops when the misfit (a χ²) would fall by less than ``opt.chi2_tol``: θ then moves by
    a small fraction of its standard deviation. Returns θ, the reductions and steps at θ,
    the iterations, the total decrease of the misfit and the last damping.
    """
    idx = np.flatnonzero(fit)
    f0 = f_start = sum(r.misfit for r in reds)
    mu = max(1e-4, mu_min)
    inner = 0
    for inner in range(1, opt.max_inner + 1):
        R = np.asarray(np.linalg.qr(np.vstack([r.R[:, idx] for r in reds]), mode="r"))
        d = np.clip(np.sum([r.gn_diag for r in reds], axis=0)[idx], 0.0, None)
        accepted = False
        while mu <= 1e12:
            th = np.zeros_like(theta)
            th[idx] = _lm_simplex(R, d, mu, theta[idx])
            predicted = f0 - float(np.sum((R @ th[idx]) ** 2))
            if predicted <= opt.chi2_tol:
                return theta, reds, sols, inner, f_start - f0, mu
            try:
                trial = _reduce_all(problem, lins, data, th, sols, settings)
            except LearningError:
                mu *= 10.0
                continue
            f = sum(r.misfit for r in trial[0])
            if f < f0:
                accepted = True
                mu = max(mu / 3.0, mu_min, 1e-12)
                break
            mu *= 10.0
        if not accepted:
            break
        theta, (reds, sols), f_prev, f0 = th, trial, f0, f
        if f_prev - f0 <= opt.chi2_tol:
            break
    return theta, reds, sols, inner, f_start - f0, mu


def _lm_simplex(R: Array, d: Array, mu: float, theta: Array) -> Array:
    """``argmin ‖Rθ'‖² + μ Σ_j d_j(θ'_j − θ_j)²`` over the simplex (homogeneous form)."""
    q = theta.size
    if q == 1:
        return np.ones(1)
    damp = np.sqrt(mu * np.maximum(d, 1e-300))[:, None] * (np.eye(q) - np.outer(theta, np.ones(q)))
    th = ad.simplex_least_squares(np.vstack([R, damp]))
    th = np.maximum(th, 0.0)
    return th / th.sum()


def _load(demos: Sequence[Demonstration | str | Path] | Demonstration) -> list[Demonstration]:
    if isinstance(demos, (str, Path, Demonstration)):
        demos = [demos]
    out = [d if isinstance(d, Demonstration) else Demonstration.load(d) for d in demos]
    if not out:
        raise LearningError("no demonstrations given")
    for d in out:
        if not isinstance(d, Demonstration):
            raise DemonstrationError(f"expected Demonstration objects, got {type(d).__name__}")
    return out


def _demo_data(
    problem: MotionProblem, demos: Sequence[Demonstration], noise: NoiseEstimate
) -> list[DemoData]:
    L = sla.cholesky(noise.covariance, lower=True)
    whiten = sla.solve_triangular(L, np.eye(problem.n), lower=True)
    out = []
    for d in demos:
        x, prefix, env = d.check(problem)
        out.append(DemoData(d.name, np.asarray(x, dtype=float), prefix, env, whiten))
    return out


def _start(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
    opt: RobustOptions,
    noise: NoiseEstimate,
    fit: NDArray[np.bool_],
) -> tuple[list[Array], dict[str, float], bool]:
    """Starting points over ``fit``: plain inverse KKT's θ (unless ``init="uniform"`` or it
    fails), uniform θ and their midpoint; the driver keeps the one with the lowest misfit.
    Returns them, plain's θ by name (uniform when plain was not used) and whether the
    demonstrations are exact (plain's unexplained gradient fraction ≤ ``opt.exact_tol``: then
    plain's θ is the answer and is the only start)."""
    names = problem.parameters
    uniform = fit / fit.sum()
    starts = [uniform]
    plain = uniform
    if opt.init == "plain":
        lo = LearnOptions(
            zero_features="report",
            active_tol=max(1e-6, 3.0 * float(np.max(noise.sigma))),
            exclude=tuple(opt.exclude),
        )
        exact = False
        try:
            res = learn(problem, demos, lo)
            th = np.where(fit, res.theta_vector, 0.0)
            if th.sum() > 0:
                plain = th / th.sum()
                exact = bool(res.objective_relative <= opt.exact_tol)
                starts = [plain] if exact else [plain, uniform, 0.5 * (plain + uniform)]
        except LearningError as exc:
            log.info("plain inverse KKT failed (%s); starting from uniform θ", exc)
        return starts, dict(zip(names, map(float, plain), strict=True)), exact
    return starts, dict(zip(names, map(float, plain), strict=True)), False


def _mark_unidentifiable(
    reds: Sequence[DemoReduction],
    names: Sequence[str],
    fit: NDArray[np.bool_],
    reasons: dict[str, str],
) -> None:
    """Parameters whose trajectory sensitivity is zero at every demonstration leave the fit."""
    F = sum((r.fisher for r in reds), np.zeros((len(names), len(names))))
    d = np.sqrt(np.clip(np.diag(F), 0.0, None))
    top = float(np.max(d[fit], initial=0.0))
    for j, nm in enumerate(names):
        if fit[j] and not d[j] > 1e-6 * top:
            fit[j] = False
            reasons[nm] = (
                "changing it does not move any optimal trajectory (the active constraints "
                f"absorb its gradient; sensitivity {d[j] / max(top, 1e-300):.1e} of the largest)"
            )
    if not np.any(fit):
        raise LearningError("no parameter changes the optimal trajectories: nothing to learn")


def _tangent_covariance(F: Array, fit: NDArray[np.bool_]) -> Array:
    """``B (BᵀFB)⁻¹ Bᵀ`` over the fitted parameters, ``B`` a basis of ``{Σδθ = 0}``."""
    p = F.shape[0]
    idx = np.flatnonzero(fit)
    cov = np.zeros((p, p))
    if idx.size < 2:
        return cov
    B = sla.null_space(np.ones((1, idx.size)))
    Ft = B.T @ F[np.ix_(idx, idx)] @ B
    inv = np.linalg.pinv(0.5 * (Ft + Ft.T), rcond=1e-13, hermitian=True)
    cov[np.ix_(idx, idx)] = B @ inv @ B.T
    return cov


def _finish(
    problem: MotionProblem,
    data: Sequence[DemoData],
    noise: NoiseEstimate,
    opt: RobustOptions,
    theta: Array,
    theta_start: dict[str, float],
    lins: Sequence[Linearisation],
    reds: Sequence[DemoReduction],
    sols: Sequence[DemoSolution],
    fit: NDArray[np.bool_],
    unident: dict[str, str],
    run: tuple[int, bool, list[dict[str, float]], bool],
    t0: float,
) -> RobustResult:
    iterations, converged, history, exact = run
    names = problem.parameters
    p = len(names)
    F = sum((r.fisher for r in reds), np.zeros((p, p)))
    cov = _tangent_covariance(F, fit)
    var = np.clip(np.diag(cov), 0.0, None)
    std = np.where(fit, np.sqrt(var), np.nan)
    crb_rms = float(np.sqrt(np.mean(var[fit]))) if np.any(fit) else float("nan")
    samples = sum(d.x.size for d in data)
    dof = max(samples - (int(fit.sum()) - 1), 1)
    sig_rms = float(np.sqrt(np.mean(noise.sigma**2)))
    fits, chi2, sq = [], 0.0, np.zeros(problem.n)
    for d, lin, s in zip(data, lins, sols, strict=True):
        x = lin.x + s.dx
        e = x - d.x
        c2 = float(np.sum((e @ d.whiten.T) ** 2))
        chi2 += c2
        sq += np.sum(e * e, axis=0)
        mult = multipliers_by_term(problem, lin, s.lam)
        ineq = lin.inequality & s.active
        fits.append(
            RobustDemoFit(
                name=d.name,
                x=x,
                rms=float(np.sqrt(np.mean(e * e))),
                rms_over_sigma=float(np.sqrt(np.mean(e * e))) / sig_rms,
                chi2=c2,
                multipliers=mult,
                n_active=int(s.active.sum()),
                max_violation=lin.violation,
                min_inequality_multiplier=float(np.min(s.lam[ineq], initial=np.inf)),
            )
        )
    sigma_model = np.sqrt(sq / (dof / problem.n))
    misfit = chi2 / dof
    explained = misfit <= opt.misfit_threshold
    how = "estimated" if noise.source == "differences" else "given"
    if exact:
        verdict = (
            "the demonstrations satisfy the KKT conditions to numerical precision (exact "
            "demonstrations): θ is inverse KKT's"
        )
    elif explained:
        verdict = f"noise explains the residual (RMS {np.sqrt(misfit):.2f}× the {how} σ)"
    else:
        verdict = (
            "no θ in this feature family explains these demonstrations: the residual is "
            f"{np.sqrt(misfit):.1f}× the {how} noise level; add the missing features or check "
            "the recordings"
        )
    unsupported = [
        nm
        for j, nm in enumerate(names)
        if fit[j] and (theta[j] <= 0.0 or theta[j] < opt.support_sigmas * std[j])
    ]
    return RobustResult(
        parameters=names,
        theta=dict(zip(names, map(float, theta), strict=True)),
        theta_vector=theta.copy(),
        std=dict(zip(names, map(float, std), strict=True)),
        covariance=cov,
        crb_rms=crb_rms,
        fisher=F,
        noise=noise,
        sigma_model=sigma_model,
        misfit=float(misfit),
        dof=int(dof),
        explained=bool(explained),
        verdict=verdict,
        unsupported=unsupported,
        unidentifiable=dict(unident),
        fitted=tuple(nm for j, nm in enumerate(names) if fit[j]),
        theta_start=theta_start,
        demos=fits,
        iterations=iterations,
        converged=converged,
        seconds=time.perf_counter() - t0,
        evaluations=float(np.mean([lin.evaluations for lin in lins])),
        exact=exact,
        history=history,
    )


# ---------------------------------------------------------------------------------- CRB
@dataclass
class CramerRao:
    """The Cramér–Rao bound of θ (``Σθ = 1`` over ``parameters``) at exact demonstrations.

    Attributes:
        parameters: the parameters the bound is for (θ normalised to sum 1 over them).
        std: per parameter, ``√CRB`` (the smallest standard deviation of an unbiased
            estimator) at the given noise level.
        rms: ``sqrt(mean_j CRB_j)``.
        fisher: ``(q, q)`` Fisher information over ``parameters``.
        covariance: ``(q, q)`` its inverse on the simplex's tangent space.
    """

    parameters: tuple[str, ...]
    std: dict[str, float]
    rms: float
    fisher: Array
    covariance: Array


def cramer_rao(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
    theta: ArrayLike | dict[str, float],
    sigma: float | ArrayLike = 1.0,
    parameters: Sequence[str] | None = None,
) -> CramerRao:
    """``√CRB`` of θ from demonstrations that are optimal for ``theta``.

    ``F = Σ_d S_dᵀΣ⁻¹S_d`` with ``S_d = ∂x*_d/∂θ`` from the KKT conditions at each
    demonstration (one banded factorisation each), restricted to the tangent space of the
    simplex over ``parameters``; the bound is ``diag(B(BᵀFB)⁻¹Bᵀ)``. It scales with σ.

    Args:
        problem: the problem.
        demos: optimal demonstrations (noise-free), e.g. forward solutions for ``theta``.
        theta: the true θ (mapping or ``(p,)``); parameters outside ``parameters`` are 0.
        sigma: noise standard deviation [rad], scalar or ``(n,)``.
        parameters: the estimated parameters (default: all).

    Raises:
        InvalidInputError: bad σ or unknown parameter names.
    """
    names = problem.parameters
    sel = tuple(names if parameters is None else parameters)
    unknown = [s for s in sel if s not in names]
    if unknown:
        raise UnknownParameterError(f"cramer_rao: unknown parameter(s) {unknown}")
    fit = np.array([nm in sel for nm in names])
    sel = tuple(nm for nm in names if nm in sel)
    th = np.where(fit, problem.theta_vector(theta), 0.0)
    th = th / th.sum()
    demo_list = _load(demos)
    noise = _noise_model(problem, demo_list, RobustOptions(sigma=sigma))
    data = _demo_data(problem, demo_list, noise)
    settings = StepSettings()
    F = np.zeros((len(names), len(names)))
    for d in data:
        lin = linearise(problem, d, d.x, None, settings)
        red, _ = reduce_at(lin, d, th, problem.n, None, settings, fisher=True)
        F += red.fisher
    cov = _tangent_covariance(F, fit)
    idx = np.flatnonzero(fit)
    var = np.clip(np.diag(cov)[idx], 0.0, None)
    return CramerRao(
        parameters=sel,
        std={nm: float(np.sqrt(v)) for nm, v in zip(sel, var, strict=True)},
        rms=float(np.sqrt(np.mean(var))),
        fisher=F[np.ix_(idx, idx)],
        covariance=cov[np.ix_(idx, idx)],
    )
