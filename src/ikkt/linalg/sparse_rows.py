"""Rows of a sparse matrix as CSR arrays, made without scipy's constructor.

:meth:`ikkt.Evaluation.active_rows` gives each demonstration's active-constraint Jacobian in
this form: the learner's projection (:class:`ikkt.learning.kkt.ConstraintProjector`) reads
the arrays directly, and the ``scipy.sparse.csr_matrix`` (whose format checks cost more than
the rest of a small demonstration's projection) is made only when asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class SparseRows:
    """A sparse ``shape`` matrix in CSR arrays: row ``i``'s entries are
    ``data[indptr[i]:indptr[i+1]]`` at columns ``indices[...]`` (sorted within a row).

    Made by :meth:`from_csr` (which keeps the matrix), or from arrays whose entries are
    nonzero and unique per position (as :meth:`ikkt.Evaluation.active_rows` makes them).
    """

    data: Array
    indices: IntArray
    indptr: IntArray
    shape: tuple[int, int]

    @classmethod
    def from_csr(cls, m: sp.csr_matrix) -> SparseRows:
        """The arrays of a CSR matrix (which :attr:`csr` then returns)."""
        out = cls(m.data, m.indices, m.indptr, (int(m.shape[0]), int(m.shape[1])))
        out.__dict__["csr"] = m  # the cached_property's slot
        return out

    @classmethod
    def from_counts(cls, data: Array, indices: IntArray, counts: IntArray, n: int) -> SparseRows:
        """Rows of ``counts[i]`` entries each (``data``, ``indices`` row after row), ``n``
        columns."""
        indptr = np.zeros(counts.size + 1, dtype=np.intp)
        np.cumsum(counts, out=indptr[1:])
        return cls(data, indices, indptr, (int(counts.size), int(n)))

    @property
    def nnz(self) -> int:
        return int(self.data.size)

    @cached_property
    def entry_rows(self) -> IntArray:
        """``(nnz,)`` the row of each entry."""
        return np.repeat(np.arange(self.shape[0]), np.diff(self.indptr))

    @cached_property
    def csr(self) -> sp.csr_matrix:
        """The matrix (made once; int32 indices when they fit, as scipy would choose)."""
        a, n = self.shape
        index = np.int32 if max(a, n, self.nnz) < 2**31 else np.int64
        return sp.csr_matrix(
            (self.data, self.indices.astype(index), self.indptr.astype(index)), shape=self.shape
        )

    def toarray(self) -> Array:
        """The dense matrix (``csr.toarray()``)."""
        if "csr" in self.__dict__:  # a given matrix may hold duplicates or -0.0: scipy sums
            dense: Array = self.csr.toarray()
            return dense
        dense = np.zeros(self.shape)
        dense[self.entry_rows, self.indices] = self.data  # unique and nonzero: as scipy's sum
        return dense

    def take(self, rows: IntArray) -> SparseRows:
        """The rows ``rows`` (``csr[rows]``)."""
        return SparseRows.from_csr(self.csr[rows])
