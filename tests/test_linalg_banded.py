"""The banded Gauss–Newton assembly and solve agree with dense linear algebra."""

from __future__ import annotations

import numpy as np
import pytest

from ikkt.linalg.banded import (
    BandedAccumulator,
    BlockRows,
    NotPositiveDefiniteError,
    banded_matvec,
    banded_to_dense,
    cholesky_banded_lower,
    solve_spd_banded,
)


def random_families(rng: np.random.Generator, T: int, n: int, k: int):
    """Block rows like a k-order problem: families of order 0..k at random time subsets."""
    size = (T + k) * n
    fams = []
    for o in range(k + 1):
        for _ in range(2):
            times = np.sort(
                rng.choice(np.arange(1, T + 1), size=rng.integers(1, T + 1), replace=False)
            )
            rows = times + k - 1
            col0 = ((rows - o) * n).astype(np.intp)
            m = int(rng.integers(1, 4))
            jac = rng.standard_normal((times.size, m, (o + 1) * n))
            w = rng.random((times.size, m)) + 0.1
            fams.append((BlockRows(jac, col0), w))
    return fams, size


def dense_of(blocks: BlockRows, size: int) -> np.ndarray:
    return blocks.to_sparse(size).toarray()


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("k", [0, 1, 2])
def test_assembly_equals_dense(seed: int, k: int) -> None:
    rng = np.random.default_rng(seed)
    T, n = int(rng.integers(3, 12)), int(rng.integers(1, 5))
    fams, size = random_families(rng, T, n, k)
    bw = (k + 1) * n - 1
    acc = BandedAccumulator([(b.col0, b.width) for b, _ in fams], size, bw)
    ab = acc.assemble([b for b, _ in fams], [w for _, w in fams])
    dense = sum(dense_of(b, size).T @ np.diag(w.ravel()) @ dense_of(b, size) for b, w in fams)
    np.testing.assert_allclose(banded_to_dense(ab), dense, rtol=1e-12, atol=1e-12)
    # entries outside the band are zero in the dense matrix
    i, j = np.indices(dense.shape)
    assert np.all(dense[np.abs(i - j) > bw] == 0)


@pytest.mark.parametrize("seed", range(5))
def test_banded_solve_equals_dense_solve(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    T, n, k = int(rng.integers(5, 30)), int(rng.integers(1, 8)), 2
    fams, size = random_families(rng, T, n, k)
    acc = BandedAccumulator([(b.col0, b.width) for b, _ in fams], size, (k + 1) * n - 1)
    ab = acc.assemble([b for b, _ in fams], [w for _, w in fams])
    ab[0] += 0.5  # make it SPD
    rhs = rng.standard_normal(size)
    x = solve_spd_banded(ab, rhs)
    dense = banded_to_dense(ab)
    np.testing.assert_allclose(x, np.linalg.solve(dense, rhs), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(banded_matvec(ab, x), rhs, rtol=1e-9, atol=1e-9)


def test_blockrows_products_match_sparse() -> None:
    rng = np.random.default_rng(7)
    fams, size = random_families(rng, 10, 3, 2)
    for b, _ in fams:
        mat = dense_of(b, size)
        v = rng.standard_normal(size)
        r = rng.standard_normal((b.jac.shape[0], b.jac.shape[1]))
        np.testing.assert_allclose(b.matvec(v).ravel(), mat @ v, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.rmatvec(r, size), mat.T @ r.ravel(), rtol=1e-12, atol=1e-12)


def test_not_positive_definite_is_reported() -> None:
    ab = np.array([[1.0, -1.0, 1.0], [2.0, 0.0, 0.0]])  # indefinite tridiagonal
    with pytest.raises(NotPositiveDefiniteError):
        cholesky_banded_lower(ab)
