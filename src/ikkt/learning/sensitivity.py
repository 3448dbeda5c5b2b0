"""KKT sensitivities: the Lagrangian's Hessian and ``∂x*/∂θ`` at an optimum.

At a strict local minimum with active rows ``J_a`` the KKT conditions define ``x*(θ)``
implicitly; differentiating them gives ``[H J_aᵀ; J_a 0][dx; dλ] = [−2M dθ; 0]``, solved with
a banded factorisation and a small Schur complement (:func:`trajectory_sensitivity`).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import LearningError
from ..linalg.banded import NotPositiveDefiniteError, cholesky_banded_lower, solve_banded_cholesky
from ..problem import MotionProblem
from ..solve import Solution

Array = NDArray[np.float64]


def lagrangian_gradient(
    problem: MotionProblem,
    x: Array,
    env: Mapping[str, Array],
    theta: Array,
    multipliers: Mapping[str, Array],
) -> Array:
    """``∇ₓL = 2JᵀWΦ + Σ J_cᵀλ`` over the free variables, ``(N,)``."""
    return problem.evaluate(x, env, env_checked=True).lagrangian_gradient(theta, multipliers)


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
    M = ev.cost_gradient_matrix()
    ja = ev.active_rows(active_tol).jacobian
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
