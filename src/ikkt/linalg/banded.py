"""Block-banded storage and solves.

A feature row at time ``t`` depends on ``x_{t-o..t}`` only, so its Jacobian is a dense block of
width ``(o+1)·n`` starting at column ``(t-o)·n`` (in the extended variable vector that holds
the prefix first). The Gauss–Newton matrix ``H = Jᵀ diag(w) J`` is then banded with half-bandwidth
``(k+1)·n − 1``. This module keeps Jacobians in that "row-shifted" block form, accumulates
``H`` straight into LAPACK lower banded storage (``ab[i − j, j] = H[i, j]``, ``i ≥ j``) and solves
with a banded Cholesky factorisation. No ``N×N`` matrix is ever formed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import lapack

from .. import speedups
from ..errors import IkktError
from .sparse_rows import SparseRows

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


class NotPositiveDefiniteError(IkktError):
    """The banded matrix is not (numerically) positive definite."""


@dataclass
class BlockRows:
    """Rows of a Jacobian stored as dense blocks over a contiguous window of columns.

    Attributes:
        jac: ``(nt, m, W)`` blocks: ``nt`` time steps, ``m`` rows each, window width ``W``.
        col0: ``(nt,)`` first column of each block.
        constant: the blocks do not change between evaluations (a linear feature's cached
            Jacobian): :class:`BandedAccumulator` may reuse their band.
        window: ``(nt, W)`` the columns of each block, ``col0[:, None] + arange(W)`` (given by
            the problem's layout, which keeps it; computed when not given).
    """

    jac: Array
    col0: IntArray
    constant: bool = False
    window: IntArray | None = field(default=None, repr=False, compare=False)
    _transpose: sp.csr_matrix | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def width(self) -> int:
        return int(self.jac.shape[2])

    def columns(self) -> IntArray:
        """``(nt, W)`` the column of every block entry (:attr:`window`)."""
        if self.window is None:
            self.window = self.col0[:, None] + np.arange(self.width)[None, :]
        return self.window

    def matvec(self, v: Array) -> Array:
        """``J v`` as ``(nt, m)``."""
        return np.einsum("tmw,tw->tm", self.jac, v[self.columns()])

    def rmatvec(self, r: Array, size: int) -> Array:
        """``Jᵀ r`` for ``r`` of shape ``(nt, m)``, as a vector of length ``size``.

        With the ``active_rows`` speed-up, time steps whose ``r`` is all zero are skipped when
        they are the majority."""
        sw = speedups.current()
        if self.constant and sw.cached_bands:  # a cached sparse transpose of the fixed rows
            if self._transpose is None or self._transpose.shape[0] != size:
                self._transpose = sp.csr_matrix(self.to_sparse(size).T)
            out_t: Array = self._transpose @ r.ravel()
            return out_t
        jac, idx = self.jac, self.columns()
        if sw.active_rows and r.shape[0] > 8:
            live = np.flatnonzero(
                np.logical_or.reduce(r, axis=1)
            )  # rows with an entry ≠ 0 (or NaN)
            if 2 * live.size < r.shape[0]:
                jac, idx, r = jac.take(live, axis=0), idx.take(live, axis=0), r.take(live, axis=0)
        contrib = np.einsum("tmw,tm->tw", jac, r)
        out: Array = np.bincount(idx.ravel(), weights=contrib.ravel(), minlength=size).astype(
            np.float64, copy=False
        )[:size]
        return out

    def to_sparse(self, size: int, first_col: int = 0) -> sp.csr_matrix:
        """The rows as a sparse ``(nt·m, size − first_col)`` matrix (drops columns < first_col)."""
        nt, m, w = self.jac.shape
        cols = np.broadcast_to(
            self.col0[:, None, None] + np.arange(w)[None, None, :] - first_col, (nt, m, w)
        )
        rows = np.broadcast_to(np.arange(nt * m).reshape(nt, m, 1), (nt, m, w))
        keep = (cols >= 0) & (self.jac != 0.0)
        return sp.csr_matrix(
            (self.jac[keep], (rows[keep], cols[keep])), shape=(nt * m, size - first_col)
        )


@lru_cache(maxsize=32)
def lower_triangle(width: int) -> tuple[IntArray, IntArray]:
    """Row and column indices ``(a, b)``, ``a ≥ b``, of a ``width×width`` lower triangle
    (cached: read-only arrays)."""
    a, b = np.tril_indices(width)
    a, b = a.astype(np.intp), b.astype(np.intp)
    a.flags.writeable = b.flags.writeable = False
    return a, b


@lru_cache(maxsize=64)
def upper_mask(k: int, q: int) -> NDArray[np.bool_]:
    """``(k, q)`` True on and above the diagonal (cached: read-only)."""
    mask = np.triu(np.ones((k, q), dtype=bool))
    mask.flags.writeable = False
    return mask


def band_indices(col0: IntArray, width: int, size: int) -> IntArray:
    """Flat indices into ``(bw+1, size)`` lower banded storage of each block's lower triangle.

    Returns ``(nt, width·(width+1)/2)`` indices ``(a − b)·size + col0 + b``.
    """
    a, b = lower_triangle(width)
    return ((a - b) * size)[None, :] + col0[:, None] + b[None, :]


class BandedAccumulator:
    """Accumulates ``Σ Jᵀ diag(w) J`` of several :class:`BlockRows` into banded storage.

    The index pattern depends only on the structure (block widths and column offsets), so it is
    computed once and reused across iterations.

    Args:
        patterns: for each block family, ``(col0, width)``.
        size: number of columns (variables) ``N``.
        bandwidth: half-bandwidth ``b``; every block must fit (``width − 1 ≤ b``).
    """

    def __init__(self, patterns: Sequence[tuple[IntArray, int]], size: int, bandwidth: int) -> None:
        self.size = size
        self.bandwidth = bandwidth
        self._idx: list[IntArray] = []
        self._tri = []
        self._tri_flat: list[IntArray] = []
        for col0, width in patterns:
            if width - 1 > bandwidth:
                raise ValueError(f"block width {width} exceeds bandwidth {bandwidth}")
            self._idx.append(band_indices(col0, width, size))
            a, b = lower_triangle(width)
            self._tri.append((a, b))
            self._tri_flat.append(a * width + b)  # (a, b) in a flattened width×width block
        self._all = (
            np.concatenate([i.ravel() for i in self._idx]) if self._idx else np.zeros(0, np.intp)
        )
        self._nbins = (bandwidth + 1) * size
        self._cache: dict[int, tuple[BlockRows, Array, Array]] = {}

    def assemble(self, blocks: Sequence[BlockRows], weights: Sequence[Array]) -> Array:
        """Banded ``(b+1, N)`` lower storage of ``Σ_f J_fᵀ diag(w_f) J_f``.

        With the ``cached_bands`` speed-up, the band of a family with constant blocks is
        reused while its weights are unchanged; with ``active_rows``, time steps whose
        weights are all zero are skipped.

        Args:
            blocks: one :class:`BlockRows` per pattern, in the constructor's order.
            weights: ``(nt, m)`` row weights per block family.
        """
        sw = speedups.current()
        if not (sw.cached_bands or sw.active_rows):
            vals = [
                self._products(blk.jac, w, f)
                for f, (blk, w) in enumerate(zip(blocks, weights, strict=True))
            ]
            allv = np.concatenate(vals) if vals else np.zeros(0)
            return self._bins(self._all, allv).reshape(self.bandwidth + 1, self.size)
        vals, idx = [], []
        fixed: Array | None = None
        cached = False  # ``fixed`` is a cached band itself (to be copied before it is returned)
        for f, (blk, w) in enumerate(zip(blocks, weights, strict=True)):
            jac, ix = blk.jac, self._idx[f]
            live = (
                np.flatnonzero(np.logical_or.reduce(w, axis=1)) if sw.active_rows else None
            )  # w ≠ 0 (or NaN)
            if live is not None and live.size == 0:
                continue
            if sw.cached_bands and blk.constant:
                band = self._constant_band(f, blk, w)
                fixed, cached = (band, True) if fixed is None else (fixed + band, False)
                continue
            if live is not None and live.size < w.shape[0]:
                jac, w, ix = jac.take(live, axis=0), w.take(live, axis=0), ix.take(live, axis=0)
            vals.append(self._products(jac, w, f))
            idx.append(ix.ravel())
        ab = self._bins(np.concatenate(idx), np.concatenate(vals)) if vals else None
        if ab is None:
            ab = np.zeros(self._nbins) if fixed is None else fixed.copy() if cached else fixed
        elif fixed is not None:
            ab += fixed  # (read only: a cached band is not copied on this, the usual, path)
        return ab.reshape(self.bandwidth + 1, self.size)

    def assemble_matrices(self, items: Sequence[tuple[int, IntArray, Array]]) -> Array:
        """Banded ``(b+1, N)`` lower storage of symmetric window matrices placed like the
        blocks of some families' time steps.

        Args:
            items: ``(family, steps, mats)``: ``mats`` ``(len(steps), W, W)`` symmetric, one per
                selected time step of that family (``W`` its window width).
        """
        vals, idx = [], []
        for family, steps, mats in items:
            a, b = self._tri[family]
            vals.append(mats[:, a, b].ravel())
            idx.append(self._idx[family][steps].ravel())
        if not vals:
            return np.zeros((self.bandwidth + 1, self.size))
        ab = self._bins(np.concatenate(idx), np.concatenate(vals))
        return ab.reshape(self.bandwidth + 1, self.size)

    def _products(self, jac: Array, w: Array, family: int) -> Array:
        """The lower triangles of ``J_tᵀ diag(w_t) J_t``, flattened."""
        g = np.matmul((jac * w[:, :, None]).transpose(0, 2, 1), jac)
        nt, width = g.shape[0], g.shape[1]
        # g[:, a, b] for the lower triangle (a, b), as one take of the flattened blocks
        out: Array = g.reshape(nt, width * width).take(self._tri_flat[family], axis=1)
        return out.ravel()

    def _bins(self, idx: IntArray, vals: Array) -> Array:
        out: Array = np.bincount(idx, weights=vals, minlength=self._nbins).astype(
            np.float64, copy=False
        )
        return out

    def _constant_band(self, family: int, blk: BlockRows, w: Array) -> Array:
        """The flat band of a constant family, cached while ``blk`` and ``w`` are the same."""
        hit = self._cache.get(family)
        if hit is not None and hit[0] is blk and np.array_equal(hit[1], w):
            return hit[2]
        band = self._bins(self._idx[family].ravel(), self._products(blk.jac, w, family))
        self._cache[family] = (blk, w.copy(), band)
        return band


def banded_matvec(ab: Array, v: Array) -> Array:
    """``H v`` for symmetric ``H`` in lower banded storage ``ab`` (``(b+1, N)``)."""
    n = ab.shape[1]
    out = ab[0] * v
    for d in range(1, ab.shape[0]):
        band = ab[d, : n - d]
        out[d:] += band * v[: n - d]
        out[: n - d] += band * v[d:]
    return out


def banded_to_dense(ab: Array) -> Array:
    """Dense symmetric matrix of lower banded storage (for tests and small problems only)."""
    n = ab.shape[1]
    h = np.zeros((n, n))
    for d in range(ab.shape[0]):
        i = np.arange(n - d)
        h[i + d, i] = ab[d, : n - d]
        h[i, i + d] = ab[d, : n - d]
    return h


def cholesky_banded_lower(ab: Array, overwrite: bool = False) -> Array:
    """Lower banded Cholesky factor of ``ab`` (LAPACK ``dpbtrf``).

    Args:
        ab: ``(b+1, N)`` lower banded storage.
        overwrite: ``ab`` may be overwritten by the factor: no copy is made when it is
            Fortran-ordered (LAPACK's layout; a C-ordered ``ab`` is copied either way).

    Raises:
        NotPositiveDefiniteError: the matrix is not positive definite.
    """
    c, info = lapack.dpbtrf(ab, lower=1, overwrite_ab=int(overwrite))
    if info > 0:
        raise NotPositiveDefiniteError(f"banded matrix not positive definite (minor {info})")
    if info < 0:
        raise ValueError(f"dpbtrf: illegal argument {-info}")
    return c


def solve_banded_cholesky(factor: Array, rhs: Array) -> Array:
    """Solve ``H x = rhs`` given the lower banded Cholesky factor of ``H`` (``dpbtrs``)."""
    x, info = lapack.dpbtrs(factor, rhs, lower=1)
    if info != 0:
        raise ValueError(f"dpbtrs: illegal argument {-info}")
    return x


def solve_banded_triangular(factor: Array, rhs: Array, transpose: bool = False) -> Array:
    """``L⁻¹ rhs`` (or ``L⁻ᵀ rhs``) for the lower banded Cholesky factor ``L`` (``dtbtrs``):
    half of :func:`solve_banded_cholesky`, e.g. for a Schur complement ``(L⁻¹Jᵀ)ᵀ(L⁻¹Jᵀ)``.

    Args:
        factor: ``(b+1, N)`` from :func:`cholesky_banded_lower`.
        rhs: ``(N,)`` or ``(N, r)``.
    """
    b = rhs.reshape(rhs.shape[0], -1)
    x, info = lapack.dtbtrs(factor, b, uplo="L", trans="T" if transpose else "N")
    if info != 0:
        raise ValueError(f"dtbtrs: info {info}")
    out: Array = x.reshape(rhs.shape)
    return out


def solve_spd_banded(ab: Array, rhs: Array) -> Array:
    """Solve ``H x = rhs`` for SPD ``H`` in lower banded storage."""
    return solve_banded_cholesky(cholesky_banded_lower(ab), rhs)


# ---------------------------------------------------- semidefinite (rank-revealing) factorisation
_DENSE_GRAM_ENTRIES = 1_000_000


def gram_banded(jc: sp.csr_matrix | SparseRows) -> Array:
    """``J_c J_cᵀ`` in lower banded storage ``(b+1, a)``, ``b`` from the sparsity structure.

    For a small ``J_c`` (``a·N ≤ 10⁶`` entries, ``O(N·a)`` memory) the rows are made dense,
    ``b`` comes from the rows' column ranges (rows sorted by time, as
    :meth:`ikkt.Evaluation.active_rows` gives them; the band may then hold a few more
    structural zeros, which change nothing) and each of the ``b + 1`` diagonals is one
    row-wise product."""
    rows = jc if isinstance(jc, SparseRows) else SparseRows.from_csr(jc)
    a = rows.shape[0]
    indptr, indices = rows.indptr, rows.indices
    if (
        0 < a
        and a * rows.shape[1] <= _DENSE_GRAM_ENTRIES
        and rows.nnz
        and bool((indptr[1:] > indptr[:-1]).all())
    ):
        dense = rows.toarray()
        first, last = indices[indptr[:-1]], indices[indptr[1:] - 1]
        reach = np.maximum.accumulate(last)  # rows j ≤ i overlap row i iff last_j ≥ first_i
        j_min = np.searchsorted(reach, first, side="left")
        b = int((np.arange(a) - j_min).max(initial=0))
        ab = np.zeros((b + 1, a))
        for d in range(b + 1):  # diagonal d: row i+d · row i (einsum: no threaded BLAS call,
            # which on a loaded machine costs 60× its single-thread time at this size)
            ab[d, : a - d] = np.einsum("ij,ij->i", dense[d:], dense[: a - d])
        return ab
    jc = rows.csr
    g = (jc @ jc.T).tocoo()
    lower = g.row >= g.col
    i, j, v = g.row[lower], g.col[lower], g.data[lower]
    b = int(np.max(i - j)) if i.size else 0
    ab = np.zeros((b + 1, a))
    ab[i - j, j] = v
    return ab


def cholesky_banded_or_none(ab: Array, rank_tol: float) -> Array | None:
    """Lower banded Cholesky factor, or ``None`` when not positive definite or when a pivot
    ``L_jj²`` is below ``rank_tol`` times its diagonal entry ``G_jj`` (a nearly dependent row)."""
    if ab.shape[1] == 0:
        return ab
    diag = ab[0]
    if (diag <= 0).any():
        return None
    c, info = lapack.dpbtrf(ab, lower=1)
    if info != 0:
        return None
    if rank_tol > 0 and (c[0] ** 2 / diag).min() < rank_tol:
        return None
    return np.asarray(c)


def independent_rows_banded(ab: Array, rank_tol: float) -> NDArray[np.bool_]:
    """Rows kept by a banded semidefinite Cholesky that skips pivots below ``rank_tol·G_jj``.

    Right-looking on the lower banded storage; a skipped row gets a zero column, which is
    exactly the factorisation of the rows kept so far. ``O(a·b²)``.
    """
    L = ab.copy()
    b1, a = L.shape
    b = b1 - 1
    keep = np.ones(a, dtype=bool)
    diag0 = ab[0].copy()
    tri_i, tri_j = np.tril_indices(b)  # pairs (i ≥ j) of the trailing block below a pivot
    flat = L.reshape(-1)
    for j in range(a):
        d = L[0, j]
        if not d > rank_tol * diag0[j] or diag0[j] <= 0:
            keep[j] = False
            L[:, j] = 0.0
            continue
        piv = np.sqrt(d)
        m = min(b, a - 1 - j)
        col = L[1 : m + 1, j] / piv
        L[0, j] = piv
        L[1 : m + 1, j] = col
        if m == 0:
            continue
        if m == b:
            ii, jj = tri_i, tri_j
        else:
            ii, jj = np.tril_indices(m)
        # G[j+1+ii, j+1+jj] -= col[ii]·col[jj]  ->  band row ii−jj, column j+1+jj
        flat[(ii - jj) * a + j + 1 + jj] -= col[ii] * col[jj]
    return keep
