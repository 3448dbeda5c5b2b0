"""The small QPs in θ that inverse KKT learning reduces to.

The convex problems are solved exactly by an active-set method: a homogeneous least-squares
problem ``min ‖Bz‖²`` over a cone with ``cᵀz = 1`` equals ``NNLS([B; cᵀ], [0; 1])`` rescaled
(:func:`normalised_nnls`), and SciPy's NNLS is Lawson–Hanson's exact active-set algorithm.
The paper's ``‖θ‖² ≥ 1`` variant is non-convex and solved by projected Newton
(:func:`sphere_qp`). See docs/learning.md for the choices.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.optimize import nnls

from ..errors import LearningError
from .kkt import DemoKKT

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


def normalised_nnls(B: Array, c: Array) -> Array:
    """Exact solution of ``min ‖Bz‖²`` s.t. ``z ≥ 0``, ``cᵀz = 1`` (``c ≥ 0``, not all 0).

    For ``u ≥ 0`` write ``u = s·z`` with ``cᵀz = 1``: ``‖Bu‖² + (cᵀu − 1)² = s²q + (s − 1)²``
    with ``q = ‖Bz‖²``, minimal at ``s = 1/(1 + q)`` with value ``q/(1 + q)``, increasing in
    ``q``. So ``u* = NNLS([B; cᵀ], [0; 1])`` gives ``z* = u*/cᵀu*`` (``cᵀu* > 0`` since ``u = 0``
    scores 1 and any feasible ``z`` less). Columns are scaled to unit norm first.

    Args:
        B: ``(r, q)``.
        c: ``(q,)`` non-negative, weights of the normalisation.

    Returns:
        ``(q,)`` the minimiser (one of them when it is not unique).
    """
    r, q = B.shape
    scale = np.sqrt(np.sum(B * B, axis=0) + c * c)
    scale[scale == 0] = 1.0
    Bs = B / scale
    norm = float(np.linalg.norm(Bs, 2)) if Bs.size else 0.0
    if norm > 0:
        Bs = Bs / norm
    A = np.vstack([Bs, (c / scale)[None, :]])
    rhs = np.zeros(r + 1)
    rhs[-1] = 1.0
    u, _ = nnls(A, rhs, maxiter=max(50, 10 * q))
    z = u / scale
    s = float(c @ z)
    if not s > 0:  # pragma: no cover - excluded by the argument above
        raise LearningError("the normalised least-squares problem has no solution")
    return np.asarray(z / s)


def simplex_qp(R: Array) -> Array:
    """``min θᵀQθ`` over ``θ ≥ 0, Σθ = 1`` with ``Q = RᵀR`` (exact, see :func:`normalised_nnls`)."""
    return normalised_nnls(R, np.ones(R.shape[1]))


def sphere_qp(
    Q: Array,
    starts: Sequence[Array] = (),
    max_iterations: int = 200,
    tol: float = 1e-12,
) -> Array:
    """The paper's ``min θᵀQθ`` s.t. ``θ ≥ 0, ‖θ‖² ≥ 1`` (solution on ``‖θ‖ = 1``).

    Equivalent to minimising the Rayleigh quotient ``ρ(θ) = θᵀQθ/θᵀθ`` over ``θ ≥ 0``:
    non-convex. Projected Newton (Bertsekas 1982): variables at 0 with a positive gradient are
    held at their bound, the others take a Newton step on the sphere's tangent space with the
    Hessian's eigenvalues made positive (|λ|, floored), then a projected Armijo search. It
    starts from ``starts``, every vertex ``e_i`` and the uniform vector and keeps the best
    local minimum.

    Returns:
        ``(p,)`` unit-norm, non-negative.
    """
    p = Q.shape[0]
    tr = float(np.trace(Q))
    Qn = Q / tr if tr > 0 else Q
    cands = [np.asarray(s, dtype=float) for s in starts] + list(np.eye(p)) + [np.ones(p)]
    best, best_val = np.ones(p) / np.sqrt(p), np.inf
    for s in cands:
        th = _projected_newton(Qn, s, max_iterations, tol)
        val = float(th @ Qn @ th)
        if val < best_val - 1e-15:
            best, best_val = th, val
    return best


def _projected_newton(Q: Array, start: Array, max_iterations: int, tol: float) -> Array:
    p = Q.shape[0]
    th = np.maximum(start, 0.0)
    nrm = float(np.linalg.norm(th))
    th = th / nrm if nrm > 0 else np.ones(p) / np.sqrt(p)
    for _ in range(max_iterations):
        rho = float(th @ Q @ th)
        g = 2.0 * (Q @ th - rho * th)
        pg = th - np.maximum(th - g, 0.0)
        pg_norm = float(np.linalg.norm(pg))
        if pg_norm <= tol:
            break
        eps = min(1e-6, pg_norm)
        free = ~((th <= eps) & (g > 0))
        d = -g.copy()
        idx = np.flatnonzero(free)
        if idx.size:
            H = 2.0 * (Q - rho * np.eye(p)) - 2.0 * (np.outer(th, g) + np.outer(g, th))
            Hf = H[np.ix_(idx, idx)]
            tf = th[idx]
            # tangent space of the sphere within the free variables
            basis = sla.null_space(tf[None, :]) if np.linalg.norm(tf) > 0 else np.eye(idx.size)
            if basis.shape[1]:
                Hr = basis.T @ Hf @ basis
                w, V = np.linalg.eigh(0.5 * (Hr + Hr.T))
                floor = 1e-10 * max(1.0, float(np.max(np.abs(w))))
                w = np.maximum(np.abs(w), floor)
                step = basis @ (V @ ((V.T @ (basis.T @ g[idx])) / w))
                d[idx] = -step
            else:
                d[idx] = 0.0
        alpha, accepted = 1.0, False
        for _ls in range(60):
            raw = np.maximum(th + alpha * d, 0.0)
            nr = float(np.linalg.norm(raw))
            if nr > 0:
                cand = raw / nr
                if float(cand @ Q @ cand) <= rho + 1e-4 * float(g @ (raw - th)):
                    accepted = True
                    break
            alpha *= 0.5
        if not accepted:
            break
        th = cand
    return th


def solve_joint(systems: list[DemoKKT], fit_idx: IntArray) -> tuple[Array, list[Array]]:
    """Solve the joint ``(θ, λ_I ≥ 0)`` problem; returns θ over ``fit_idx`` and λ_I per demo."""
    q = fit_idx.size
    blocks = [s.joint for s in systems]
    assert all(b is not None for b in blocks)
    sizes = [b.ineq_rows.size for b in blocks if b is not None]
    ncol = q + int(sum(sizes))
    rows = []
    off = q
    for b, a_i in zip(blocks, sizes, strict=True):
        assert b is not None
        p = b.R.shape[1] - a_i
        R = b.R
        blk = np.zeros((R.shape[0], ncol))
        blk[:, :q] = R[:, fit_idx]
        blk[:, off : off + a_i] = R[:, p:]
        rows.append(blk)
        off += a_i
    B = np.vstack(rows)
    c = np.zeros(ncol)
    c[:q] = 1.0
    z = normalised_nnls(B, c)
    lam = []
    off = q
    for a_i in sizes:
        lam.append(z[off : off + a_i])
        off += a_i
    return z[:q], lam
