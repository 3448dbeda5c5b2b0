"""Refining θ by matching optimal motions to demonstrations (beyond the paper).

Inverse KKT (:func:`ikkt.learn.learn`) is exact on optimal demonstrations and fast, but with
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

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .banded import NotPositiveDefiniteError, cholesky_banded_lower, solve_banded_cholesky
from .demos import Demonstration
from .errors import InvalidInputError, LearningError
from .learn import active_constraints, cost_gradient_matrix
from .optimize import OptimizerOptions, Solution, optimize
from .problem import MotionProblem

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


@dataclass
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
        default_factory=lambda: OptimizerOptions(tol_stationarity=1e-9, tol_violation=1e-9)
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


def lagrangian_gradient(
    problem: MotionProblem,
    x: Array,
    env: Mapping[str, Array],
    theta: Array,
    multipliers: Mapping[str, Array],
) -> Array:
    """``∇ₓL = 2JᵀWΦ + Σ J_cᵀλ`` over the free variables, ``(N,)``."""
    ev = problem.evaluate(x, env, env_checked=True)
    size, first = problem.extended_size, problem.prefix_len * problem.n
    names = problem.parameters
    g = np.zeros(size)
    for te in ev.terms:
        t = te.term
        if t.kind == "cost":
            assert t.param is not None
            g += te.blocks.rmatvec(2.0 * theta[names.index(t.param)] * t.weight * te.value, size)
        else:
            g += te.blocks.rmatvec(np.asarray(multipliers[t.name]), size)
    return g[first:]


def lagrangian_hessian(
    problem: MotionProblem,
    x: Array,
    env: Mapping[str, Array],
    theta: Array,
    multipliers: Mapping[str, Array],
    step: float = 1e-6,
) -> Array:
    """The Lagrangian's Hessian in lower banded storage ``(b+1, N)``, by central differences.

    ``H`` is banded with half-bandwidth ``b = (k+1)n − 1``, so columns ``2b+1`` apart never
    share a row: ``2b+1`` pairs of gradient evaluations give all of it.
    """
    N, b = problem.N, problem.bandwidth
    ab = np.zeros((b + 1, N))
    stride = 2 * b + 1
    for c in range(min(stride, N)):
        cols = np.arange(c, N, stride)
        v = np.zeros(N)
        v[cols] = step
        V = v.reshape(problem.T, problem.n)
        d = lagrangian_gradient(problem, x + V, env, theta, multipliers)
        d -= lagrangian_gradient(problem, x - V, env, theta, multipliers)
        d /= 2.0 * step
        for j in cols:
            hi = min(j + b, N - 1)
            ab[: hi - j + 1, j] = d[j : hi + 1]
    return ab


def trajectory_sensitivity(
    problem: MotionProblem,
    solution: Solution,
    y: Mapping[str, Array],
    active_tol: float = 1e-7,
    fd_step: float = 1e-6,
) -> Array:
    """``∂x*/∂θ`` ``(N, p)`` at an optimum, from the KKT conditions (implicit function).

    With the active rows ``J_a`` held at zero, ``[H J_aᵀ; J_a 0][dx; dλ] = [−2M_j; 0]`` for
    every parameter ``j`` (``∇f = 2Mθ``); ``H`` is the Lagrangian's Hessian
    (:func:`lagrangian_hessian`). The system is solved with the banded Cholesky factor of
    ``H + ρJ_aᵀJ_a`` (same solution, positive definite at a strict local minimum) and the small
    dense ``a×a`` Schur complement.

    Raises:
        LearningError: the reduced Hessian is not positive definite (not a strict minimum).
    """
    env = problem.check_env(y)
    theta = problem.theta_vector(solution.theta)
    ab = lagrangian_hessian(problem, solution.x, env, theta, solution.multipliers, fd_step)
    ev = problem.evaluate(solution.x, env, env_checked=True)
    M = cost_gradient_matrix(problem, ev)
    ja, _ = active_constraints(problem, ev, active_tol)
    ja = sp.csr_matrix(ja)
    if ja.shape[0]:
        jtj = sp.coo_matrix(ja.T @ ja)
        low = jtj.row >= jtj.col
        rho = float(np.mean(np.abs(ab[0]))) / max(float(np.mean(jtj.diagonal())), 1e-300)
        np.add.at(ab, (jtj.row[low] - jtj.col[low], jtj.col[low]), rho * jtj.data[low])
    try:
        fac = cholesky_banded_lower(ab)
    except NotPositiveDefiniteError as exc:
        raise LearningError(
            "the Lagrangian's Hessian is not positive definite on the constraints' null space: "
            "the solution is not a strict local minimum"
        ) from exc
    Y = solve_banded_cholesky(fac, 2.0 * M)
    if not ja.shape[0]:
        return np.asarray(-Y)
    Ht = solve_banded_cholesky(fac, ja.T.toarray())
    G = np.asarray(ja @ Ht)
    dlam = np.linalg.lstsq(G, -np.asarray(ja @ Y), rcond=1e-12)[0]
    return np.asarray(-(Y + Ht @ dlam))


def refine_theta(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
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
        demos: the demonstrations.
        theta0: the start (every parameter; free ones are floored at ``floor · max θ``).
        free: parameters to fit (default: all); the others are held at ``theta0``.
        options: settings.

    Raises:
        LearningError: a forward solve does not converge.
    """
    t0 = time.perf_counter()
    opt = options or RefineOptions()
    names = problem.parameters
    free_t = tuple(names if free is None else free)
    fi = [names.index(f) for f in free_t]
    th = problem.theta_vector(theta0).astype(float)
    th /= th.max()
    th[fi] = np.maximum(th[fi], opt.floor)
    z = np.log(th[fi])
    x_hat = np.concatenate([d.x.ravel() for d in demos])
    checked = [d.check(problem) for d in demos]
    for d, (_, prefix, _) in zip(demos, checked, strict=True):
        if not np.allclose(prefix, problem.prefix, rtol=0.0, atol=1e-12):
            raise InvalidInputError(
                f"refine_theta: demonstration {d.name!r} starts elsewhere than the problem's "
                "prefix; build the problem with that start (MotionProblem(..., prefix=...))"
            )

    def theta_of(zz: Array) -> Array:
        t = th.copy()
        t[fi] = np.exp(zz)
        return t

    def solve_all(tv: Array, warm: Sequence[Solution] | None) -> list[Solution]:
        out = []
        for i, (d, (x, _, env)) in enumerate(zip(demos, checked, strict=True)):
            init = x if warm is None else warm[i].x
            mult = None if warm is None else warm[i].multipliers
            sol = optimize(problem, tv, env, init=init, options=opt.forward, multipliers=mult)
            if not sol.converged:
                raise LearningError(f"refine: forward solve for {d.name!r} failed: {sol.reason}")
            out.append(sol)
        return out

    def residual(sols: Sequence[Solution]) -> Array:
        return np.concatenate([s.x.ravel() for s in sols]) - x_hat

    sols = solve_all(theta_of(z), None)
    r = residual(sols)
    rms_start = float(np.sqrt(np.mean(r * r)))
    mu = opt.damping_init
    converged = False
    it = 0
    for it in range(1, opt.max_iterations + 1):
        blocks = []
        for s, (_, _, env) in zip(sols, checked, strict=True):
            S = trajectory_sensitivity(problem, s, env, opt.active_tol, opt.fd_step)
            blocks.append(S[:, fi] * np.exp(z)[None, :])  # d x / d log θ
        Sz = np.vstack(blocks)
        g = Sz.T @ r
        H = Sz.T @ Sz
        f0 = float(r @ r)
        step_ok = False
        dz = np.zeros_like(z)
        while mu <= 1e8:
            # pinv: the overall scale of θ does not change x*, a null direction of H
            dz = -np.linalg.pinv(H + mu * np.diag(np.diag(H)), rcond=1e-10, hermitian=True) @ g
            big = float(np.max(np.abs(dz), initial=0.0))
            if big > opt.max_step:
                dz *= opt.max_step / big
            try:
                trial = solve_all(theta_of(z + dz), sols)
            except LearningError:
                mu *= 10.0
                continue
            r_t = residual(trial)
            if float(r_t @ r_t) < f0:
                z, sols, r = z + dz, trial, r_t
                mu = max(mu / 3.0, 1e-12)
                step_ok = True
                break
            mu *= 10.0
        log.debug("refine %d: rms %.3e, max |dlog θ| %.2e", it, np.sqrt(np.mean(r * r)), dz.max())
        if not step_ok or float(np.max(np.abs(dz))) < opt.tol:
            converged = True
            break
    t = theta_of(z)
    t /= t.sum()
    return RefineResult(
        theta=dict(zip(names, map(float, t), strict=True)),
        free=free_t,
        rms=float(np.sqrt(np.mean(r * r))),
        rms_start=rms_start,
        iterations=it,
        converged=converged,
        seconds=time.perf_counter() - t0,
    )


# ============================================================================ the experiment
