"""The QPs in θ (ikkt.learning.qp) against brute-force enumeration of their solutions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import minimize

from ikkt.learning.qp import normalised_nnls, simplex_qp, sphere_qp


def _enumerate_simplex(Q: np.ndarray) -> float:
    """Reference: min θᵀQθ on the simplex by enumerating supports (KKT of each face)."""
    p = Q.shape[0]
    best = np.inf
    for k in range(1, p + 1):
        for S in itertools.combinations(range(p), k):
            idx = list(S)
            K = np.zeros((k + 1, k + 1))
            K[:k, :k] = 2 * Q[np.ix_(idx, idx)]
            K[:k, k] = 1
            K[k, :k] = 1
            rhs = np.zeros(k + 1)
            rhs[k] = 1
            sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
            th = sol[:k]
            if np.all(th >= -1e-12):
                full = np.zeros(p)
                full[idx] = th
                best = min(best, float(full @ Q @ full))
    return best


def _enumerate_sphere(Q: np.ndarray) -> float:
    """Reference: min θᵀQθ over θ ≥ 0, ‖θ‖ = 1: best non-negative eigenvector of a face."""
    p = Q.shape[0]
    best = np.inf
    for k in range(1, p + 1):
        for S in itertools.combinations(range(p), k):
            idx = list(S)
            w, V = np.linalg.eigh(Q[np.ix_(idx, idx)])
            for j in range(k):
                v = V[:, j] * np.sign(V[:, j].sum() or 1.0)
                if np.all(v >= -1e-12):
                    full = np.zeros(p)
                    full[idx] = np.maximum(v, 0)
                    full /= np.linalg.norm(full)
                    best = min(best, float(full @ Q @ full))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_simplex_qp_is_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = int(rng.integers(2, 7))
    R = rng.normal(size=(int(rng.integers(1, p + 2)), p))  # possibly rank deficient
    R[:, 0] *= 1e3  # badly scaled columns
    Q = R.T @ R
    th = simplex_qp(R)
    assert np.all(th >= 0) and th.sum() == pytest.approx(1.0, abs=1e-12)
    ref = _enumerate_simplex(Q)
    assert th @ Q @ th <= ref + 1e-9 * np.abs(Q).max()
    slsqp = minimize(
        lambda t: t @ Q @ t,
        np.ones(p) / p,
        jac=lambda t: 2 * Q @ t,
        bounds=[(0, None)] * p,
        constraints=[{"type": "eq", "fun": lambda t: t.sum() - 1}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert th @ Q @ th <= slsqp.fun + 1e-9 * np.abs(Q).max()


def test_normalised_nnls_handles_cones() -> None:
    """z ≥ 0 with only some coordinates normalised (the joint (θ, λ) structure)."""
    rng = np.random.default_rng(0)
    B = rng.normal(size=(6, 5))
    c = np.array([1.0, 1.0, 0.0, 0.0, 0.0])
    z = normalised_nnls(B, c)
    assert np.all(z >= 0) and c @ z == pytest.approx(1.0)
    res = minimize(
        lambda t: np.sum((B @ t) ** 2),
        np.full(5, 0.5),
        bounds=[(0, None)] * 5,
        constraints=[{"type": "eq", "fun": lambda t: c @ t - 1}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert np.sum((B @ z) ** 2) <= res.fun + 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_sphere_qp_finds_the_global_minimum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = 5
    X = rng.normal(size=(p, p))
    Q = X @ X.T + rng.normal(size=(p, p)) * 0.1
    Q = 0.5 * (Q + Q.T)
    Q -= min(0.0, np.linalg.eigvalsh(Q)[0]) * np.eye(p)  # PSD
    th = sphere_qp(Q)
    assert np.all(th >= 0) and np.linalg.norm(th) == pytest.approx(1.0)
    assert th @ Q @ th <= _enumerate_sphere(Q) + 1e-9 * np.abs(Q).max()
