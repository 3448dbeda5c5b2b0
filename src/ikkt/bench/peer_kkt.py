"""One KKT measure for every tool: ikkt's Lagrangian at a tool's x with least-squares multipliers.

Peers report multipliers in their own scaling (KOMO's duals of ×10 constraints and a cost
scaled by 16/T, crocoddyl's duals of an Euler-integrated cost) or none at all. To compare
accuracy on one measure, :func:`kkt_ls` takes only a trajectory ``x``, evaluates ikkt's own
problem there and chooses the multipliers that make ikkt's Lagrangian gradient smallest:

    λ* = argmin ‖∇f(x) + J_aᵀ λ‖₂  subject to  λ_i ≥ 0 on inequality rows,

over the *near-active* rows ``a`` (every equality row; inequality rows with
``g ≥ −active_tol``), a bounded least-squares problem with ``a`` columns (``a`` ≈ 10 here; no
``N × N`` matrix). It then reports :func:`ikkt.bench.peers.kkt_measures` with those
multipliers: ``kkt_rel_ls = ‖∇L‖∞ / ‖∇f‖∞`` and ``max_violation``. A solution whose
multipliers a tool got wrong scores no worse here than one whose multipliers it got right:
this measures the primal point only, which is what a user takes from a solver.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

Array = NDArray[np.float64]

#: inequality rows with ``g ≥ −ACTIVE_TOL`` [m or rad] may carry a multiplier
ACTIVE_TOL = 1e-4


# ============================================================================ ikkt internals
def _constraint_blocks(pb: Any, y: Mapping[str, Any], x: Array) -> tuple[Array, list[Any]]:
    """``(∇f, [(term name, kind, values (nt, dim), Jacobian (nt·dim, N) sparse)])`` at ``x``."""
    ev = pb.evaluate(np.asarray(x, dtype=float), y)
    gf = ev.cost_gradient(None)
    out = []
    for te in ev.terms:
        if te.term.kind == "cost":
            continue
        jac = sp.csr_matrix(te.blocks.to_sparse(pb.extended_size, pb.first_free))
        out.append((te.term.name, te.term.kind, np.asarray(te.value), jac))
    return gf, out


# ============================================================================ the measure
def least_squares_multipliers(
    pb: Any, y: Mapping[str, Any], x: Array, active_tol: float = ACTIVE_TOL
) -> dict[str, Array]:
    """Per constraint term, ``(nt, dim)`` multipliers minimising ``‖∇f + J_aᵀλ‖₂`` at ``x``.

    Rows that are not near-active get 0; inequality multipliers are ≥ 0 (bounded
    least squares, :func:`scipy.optimize.lsq_linear` with ``method="bvls"``).

    Args:
        pb: the ikkt problem (its cost parameters at their defaults, θ = 1).
        y: its environment.
        x: ``(T, n)`` the trajectory [rad].
        active_tol: inequality rows with ``g ≥ −active_tol`` are near-active.
    """
    gf, blocks = _constraint_blocks(pb, y, x)
    cols: list[Any] = []
    lower: list[float] = []
    where: list[tuple[str, NDArray[np.intp]]] = []
    for name, kind, val, jac in blocks:
        flat = val.ravel()
        rows = np.arange(flat.size) if kind == "eq" else np.flatnonzero(flat >= -active_tol)
        if rows.size:
            cols.append(jac[rows])
            lower += [-np.inf if kind == "eq" else 0.0] * rows.size
            where.append((name, rows))
    mult = {name: np.zeros_like(val) for name, _, val, _ in blocks}
    if not cols:
        return mult
    A = sp.vstack(cols).T.toarray()  # (N, a), a ≈ a few tens at most
    res = lsq_linear(A, -gf, bounds=(np.array(lower), np.inf), method="bvls", tol=1e-14)
    lam = np.asarray(res.x)
    k = 0
    for name, rows in where:
        flat = mult[name].reshape(-1)
        flat[rows] = lam[k : k + rows.size]
        k += rows.size
    return mult


def kkt_ls(
    pb: Any, y: Mapping[str, Any], x: Array, active_tol: float = ACTIVE_TOL
) -> dict[str, Any]:
    """ikkt's KKT measure at ``x`` with :func:`least_squares_multipliers` (θ = 1).

    Returns:
        ``{"kkt_rel_ls", "kkt_abs_ls", "max_violation", "active_rows", "cost_ikkt"}``:
        ``‖∇L‖∞ / ‖∇f‖∞``, ``‖∇L‖∞``, ``max(|h|, max(g, 0))`` [m, rad], the number of
        near-active inequality rows, and ikkt's objective at ``x``.
    """
    from .peers import kkt_measures

    mult = least_squares_multipliers(pb, y, x, active_tol)
    m = kkt_measures(pb, y, np.asarray(x, dtype=float), mult)
    _, blocks = _constraint_blocks(pb, y, x)
    active = sum(int(np.sum(v >= -active_tol)) for _, kind, v, _ in blocks if kind == "ineq")
    return {
        "kkt_rel_ls": m["kkt_rel"],
        "kkt_abs_ls": m["kkt_abs"],
        "max_violation": m["max_violation"],
        "active_rows": active,
        "cost_ikkt": float(pb.evaluate(np.asarray(x, dtype=float), y).cost()),
    }
