"""Inverse KKT learning: cost parameters θ from demonstrations (paper §4).

Per demonstration ``d`` (``N = T·n`` free variables, ``p`` parameters, ``a`` active rows):

* ``M = Jᵀ diag(Φ) A`` (``(N, p)``; column ``j`` is ``Jᵀ(Φ ∘ A[:, j])``), so ``∇f = 2 M θ``;
* ``J_c`` (``(a, N)``, sparse): every equality row and every inequality row with
  ``g ≥ −active_tol``, sorted by time so that ``J_c J_cᵀ`` is banded;
* ``λ(θ) = −(J_c J_cᵀ)⁻¹ J_c ∇f`` and the KKT residual ``P ∇f``, ``P = I − J_cᵀ(J_c J_cᵀ)⁻¹J_c``;
* ``Q_d = 4 (PM)ᵀ(PM) = 4 (MᵀM − (UᵀM)ᵀ(UᵀM))`` with ``U = J_cᵀ L⁻ᵀ`` an orthonormal basis of
  ``range(J_cᵀ)``, ``L Lᵀ = J_c J_cᵀ`` its banded Cholesky factorisation (redundant rows are
  found by the pivots and dropped: see :class:`ConstraintProjector`).

``P`` and ``U`` are never formed: ``PM = M − J_cᵀ Z``, ``Z = (J_c J_cᵀ)⁻¹ J_c M``, computed with
a banded solve (``O(a·b²)``, ``b`` the row bandwidth) and one step of iterative refinement;
memory is ``O(N·(p + a))`` per demonstration and is released before the next one.

Then ``Q = Σ_d Q_d`` and θ solves ``min θᵀQθ`` over ``θ ≥ 0, Σθ = 1`` (default, convex), or
the paper's ``‖θ‖² ≥ 1`` (non-convex, projected Newton), or, beyond the paper, the joint problem
over ``(θ, λ)`` with ``λ_ineq ≥ 0``. The convex problems are solved exactly by an active-set
method: a homogeneous least-squares problem ``min ‖Bz‖²`` over a cone with ``cᵀz = 1`` equals
``NNLS([B; cᵀ], [0; 1])`` rescaled (see :func:`normalised_nnls`), and SciPy's NNLS is
Lawson–Hanson's exact active-set algorithm. See docs/learning.md for the choices.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import lapack
from scipy.optimize import nnls

from ._io import write_atomic
from .demos import Demonstration
from .errors import (
    DemonstrationError,
    InvalidInputError,
    LearningError,
    UnknownParameterError,
)
from .problem import Evaluation, MotionProblem

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
Method = Literal["simplex", "sphere", "joint"]

MODEL_FORMAT = "ikkt-learned-model"
MODEL_VERSION = 1


# ---------------------------------------------------------------------------------------- options
@dataclass
class LearnOptions:
    """Settings of :func:`learn`.

    Attributes:
        method: ``"simplex"``: ``min θᵀQθ`` s.t. ``θ ≥ 0, Σθ = 1`` (convex, exact).
            ``"sphere"``: the paper's ``θ ≥ 0, ‖θ‖² ≥ 1`` (non-convex; projected Newton from
            several starts). ``"joint"``: ``min Σ_d ‖2M_dθ + J_{c,d}ᵀλ_d‖²`` over ``θ ≥ 0,
            Σθ = 1`` and the multipliers, with inequality multipliers ``≥ 0`` (dense in the
            number of active inequality rows: for moderate ``a``). The result's θ is always
            reported normalised to ``Σθ = 1``.
        active_tol: an inequality row is active at a demonstration when ``g ≥ −active_tol``
            [the feature's unit]; equalities are always active. With noisy demonstrations use
            a few times the noise's effect on ``g``.
        rank_tol: an active row whose part orthogonal to the earlier rows (in time order) has
            squared norm below ``rank_tol`` times its own squared norm is redundant and dropped
            (its multiplier is reported 0).
        refine: one step of iterative refinement of the projection (recommended).
        projection: ``"banded"`` (banded Cholesky of ``J_c J_cᵀ``, linear in T) or
            ``"dense"`` (pivoted QR of the dense ``J_cᵀ``, ``O(N·a²)``, a reference for tests).
        excitation_tol: a parameter whose projected feature gradient is this small relative to
            its feature gradient (``‖PM_j‖/‖M_j‖`` over all demonstrations) is unidentifiable:
            the constraints explain its gradient. It is left out of the fit (θ_j = 0).
        identifiability_tol: eigenvalues of ``Q`` on the simplex's tangent space below this
            fraction of the largest mark directions the data cannot distinguish.
        component_tol: in such a direction (unit vector), parameters with a component of at
            least this fraction of the largest one are named unidentifiable.
        zero_features: a parameter whose feature gradient ``M_j`` is zero at every
            demonstration: ``"error"`` (default, :class:`LearningError`) or ``"report"``
            (left out of the fit and named unidentifiable).
        exclude: parameter names held at θ = 0 and not learned.
        ridge: ``ρ`` of ``min θᵀ(Q + ρI)θ`` (``"simplex"`` and the start of ``"sphere"``),
            relative to the mean diagonal of ``Q`` over the fitted parameters (``ρ =
            ridge·tr(Q)/p``). 0 (default) is the paper's problem. On demonstrations that no θ
            makes optimal (a human's or another generator's), ``θᵀQθ`` is nearly flat over the
            features they satisfy and the plain QP returns an arbitrary vertex of that flat
            set (often one feature); a small ridge (1e-4) picks its minimum-norm point instead,
            spreading the weight over those features, while features the demonstrations
            contradict (``Q_jj ≫ ρ``) still get little. It biases exact recoveries by
            ``O(ridge)``, so leave it 0 for optimal demonstrations.
        newton_max_iterations: projected Newton iterations per start (``"sphere"``).
        newton_tol: projected-gradient tolerance of projected Newton (``"sphere"``).
    """

    method: Method = "simplex"
    active_tol: float = 1e-4
    rank_tol: float = 1e-10
    refine: bool = True
    projection: Literal["banded", "dense"] = "banded"
    excitation_tol: float = 1e-6
    identifiability_tol: float = 1e-8
    component_tol: float = 0.3
    zero_features: Literal["error", "report"] = "error"
    exclude: tuple[str, ...] = ()
    ridge: float = 0.0
    newton_max_iterations: int = 200
    newton_tol: float = 1e-12

    def validate(self, problem: MotionProblem | None = None) -> None:
        """Check the values (and ``exclude`` against ``problem``).

        Raises:
            InvalidInputError: a bad value.
            UnknownParameterError: ``exclude`` names a parameter the problem does not have.
        """
        if self.method not in ("simplex", "sphere", "joint"):
            raise InvalidInputError(
                f"LearnOptions.method must be 'simplex', 'sphere' or 'joint', got {self.method!r}"
            )
        if self.projection not in ("banded", "dense"):
            raise InvalidInputError(
                f"LearnOptions.projection must be 'banded' or 'dense', got {self.projection!r}"
            )
        if self.zero_features not in ("error", "report"):
            raise InvalidInputError(
                "LearnOptions.zero_features must be 'error' or 'report', "
                f"got {self.zero_features!r}"
            )
        for name in ("active_tol", "rank_tol", "excitation_tol", "identifiability_tol", "ridge"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"LearnOptions.{name} must be finite and ≥ 0, got {v}")
        if not 0 < float(self.component_tol) <= 1:
            raise InvalidInputError("LearnOptions.component_tol must be in (0, 1]")
        if int(self.newton_max_iterations) < 1 or not float(self.newton_tol) > 0:
            raise InvalidInputError("LearnOptions: newton_max_iterations ≥ 1, newton_tol > 0")
        if isinstance(self.exclude, str):
            raise InvalidInputError("LearnOptions.exclude must be a sequence of names, not a str")
        if problem is not None:
            unknown = [e for e in self.exclude if e not in problem.parameters]
            if unknown:
                raise UnknownParameterError(
                    f"LearnOptions.exclude names unknown parameter(s) {unknown}; the problem's "
                    f"parameters are {list(problem.parameters)}"
                )


# ---------------------------------------------------------------------------- projection (banded)
class ConstraintProjector:
    """Projection onto the null space of ``J_c`` without forming ``P`` or ``U``.

    ``apply(X)`` returns ``PX = X − J_cᵀZ`` and ``Z = (J_c J_cᵀ)⁻¹ J_c X`` for an ``(N, r)``
    block ``X``. With ``"banded"``, ``G = J_c J_cᵀ`` is assembled from the sparse ``J_c``
    straight into LAPACK lower banded storage (its half-bandwidth ``b`` is read from the
    sparsity structure) and factorised with ``dpbtrf``: ``O(a·b²)`` time, ``O(a·b)`` memory.
    If a pivot is below ``rank_tol`` times its diagonal entry (or the factorisation fails),
    rows are redundant: a semidefinite banded Cholesky that skips tiny pivots, in time order,
    marks them, they are dropped and the rest is factorised again. Thus ``U = J_cᵀL⁻ᵀ`` (kept
    rows) is an orthonormal basis of ``range(J_cᵀ)``, revealed by the pivots. ``"dense"``
    instead uses a pivoted QR of the dense ``J_cᵀ`` (``O(N·a²)``; for tests and small ``a``).

    Args:
        jc: ``(a, N)`` sparse active-constraint Jacobian, rows sorted by time.
        rank_tol: relative pivot tolerance (see :class:`LearnOptions`).
        refine: do one step of iterative refinement in :meth:`apply`.
        method: ``"banded"`` or ``"dense"``.
    """

    def __init__(
        self,
        jc: sp.csr_matrix,
        rank_tol: float = 1e-10,
        refine: bool = True,
        method: str = "banded",
    ) -> None:
        self.a = int(jc.shape[0])
        self.N = int(jc.shape[1])
        self.refine = refine
        self.method = method
        self.keep: NDArray[np.bool_] = np.ones(self.a, dtype=bool)
        self.bandwidth = 0
        self._jc = jc
        if self.a == 0:
            return
        if method == "dense":
            self._init_dense(rank_tol)
            return
        ab = _gram_banded(jc)
        factor = _factor_or_none(ab, rank_tol)
        if factor is None:
            self.keep = _independent_rows(ab, rank_tol)
            jc = jc[np.flatnonzero(self.keep)]
            ab = _gram_banded(jc)
            factor = _factor_or_none(ab, 0.0)
            if factor is None:  # pragma: no cover - only with pathological scaling
                raise LearningError(
                    "the active constraint Jacobian is numerically rank deficient beyond what "
                    "rank_tol resolves; raise LearnOptions.rank_tol"
                )
        self.bandwidth = ab.shape[0] - 1
        self._kept = jc
        self._factor = factor

    @property
    def rank(self) -> int:
        """Number of independent active rows."""
        return int(self.keep.sum())

    def _init_dense(self, rank_tol: float) -> None:
        jt = self._jc.T.toarray()
        q, r, piv = sla.qr(jt, mode="economic", pivoting=True)
        d = np.abs(np.diag(r))
        tol = np.sqrt(rank_tol) * (d[0] if d.size else 0.0)
        rank = int(np.sum(d > tol)) if d.size and d[0] > 0 else 0
        self._u = q[:, :rank]
        self._r11 = r[:rank, :rank]
        self._piv = piv[:rank]
        self.keep = np.zeros(self.a, dtype=bool)
        self.keep[piv[:rank]] = True

    def _solve(self, rhs: Array) -> Array:
        """``Z`` (kept rows) with ``J_cᵀZ`` the projection of ``X`` onto ``range(J_cᵀ)``."""
        x, info = lapack.dpbtrs(self._factor, rhs, lower=1)
        if info != 0:  # pragma: no cover
            raise LearningError(f"banded solve failed (dpbtrs info {info})")
        return np.asarray(x)

    def apply(self, X: Array) -> tuple[Array, Array]:
        """``(PX, Z)`` for ``X`` ``(N, r)``: ``PX = X − J_cᵀZ`` and ``Z`` ``(a, r)``.

        ``Z`` is 0 on dropped (redundant) rows.
        """
        Z = np.zeros((self.a, X.shape[1]))
        if self.a == 0 or self.rank == 0:
            return X.copy(), Z
        if self.method == "dense":
            c = self._u.T @ X
            PX = X - self._u @ c
            Z[self._piv] = sla.solve_triangular(self._r11, c)
            return PX, Z
        jk = self._kept
        zk = self._solve(np.asarray(jk @ X))
        PX = X - np.asarray(jk.T @ zk)
        if self.refine:
            dz = self._solve(np.asarray(jk @ PX))
            PX -= np.asarray(jk.T @ dz)
            zk += dz
        Z[self.keep] = zk
        return PX, Z


def _gram_banded(jc: sp.csr_matrix) -> Array:
    """``J_c J_cᵀ`` in lower banded storage ``(b+1, a)``, ``b`` from the sparsity structure."""
    a = jc.shape[0]
    g = (jc @ jc.T).tocoo()
    lower = g.row >= g.col
    i, j, v = g.row[lower], g.col[lower], g.data[lower]
    b = int(np.max(i - j)) if i.size else 0
    ab = np.zeros((b + 1, a))
    ab[i - j, j] = v
    return ab


def _factor_or_none(ab: Array, rank_tol: float) -> Array | None:
    """Banded Cholesky factor, or None when not positive definite or a pivot is tiny."""
    if ab.shape[1] == 0:
        return ab
    diag = ab[0]
    if np.any(diag <= 0):
        return None
    c, info = lapack.dpbtrf(ab, lower=1)
    if info != 0:
        return None
    if rank_tol > 0 and np.min(c[0] ** 2 / diag) < rank_tol:
        return None
    return np.asarray(c)


def _independent_rows(ab: Array, rank_tol: float) -> NDArray[np.bool_]:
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


# ------------------------------------------------------------------------- per-demonstration data
@dataclass
class ActiveRows:
    """The active constraint rows of one demonstration, in the (time-sorted) order of ``J_c``.

    Attributes:
        term: ``(a,)`` index of the constraint term in ``problem.terms``.
        step: ``(a,)`` index into that term's time steps.
        row: ``(a,)`` feature row (0..dim-1).
        inequality: ``(a,)`` True for inequality rows.
    """

    term: IntArray
    step: IntArray
    row: IntArray
    inequality: NDArray[np.bool_]

    @property
    def size(self) -> int:
        return int(self.term.size)


@dataclass
class DemoKKT:
    """The KKT data of one demonstration (see the module docstring for the formulas).

    Attributes:
        name: the demonstration's name.
        Q: ``(p, p)`` ``Q_d = 4 (PM)ᵀ(PM)``.
        gram: ``(p, p)`` ``4 MᵀM`` (so ``‖∇f‖² = θᵀ gram θ``).
        R: ``(p, p)`` upper triangular with ``RᵀR = Q_d`` (from a QR of ``2PM``).
        Z: ``(a, p)``: ``λ(θ) = −2 Z θ`` (0 on redundant rows).
        active: the active rows.
        redundant: ``(a,)`` True for rows dropped as redundant.
        violations: per constraint term, the largest violation at the demonstration.
        bandwidth: half-bandwidth of ``J_c J_cᵀ`` in rows.
        phi: ``(m,)`` cost features Φ (with ``keep_matrices``).
        jacobian: ``(m, N)`` sparse ``J = ∂Φ/∂x`` (with ``keep_matrices``).
        M: ``(N, p)`` ``Jᵀ diag(Φ) A`` (with ``keep_matrices``).
        jc: ``(a, N)`` sparse active-constraint Jacobian (with ``keep_matrices``).
        joint: per-demonstration block of the joint ``(θ, λ)`` problem (``method="joint"``).
    """

    name: str
    Q: Array
    gram: Array
    R: Array
    Z: Array
    active: ActiveRows
    redundant: NDArray[np.bool_]
    violations: dict[str, float]
    bandwidth: int
    phi: Array | None = None
    jacobian: sp.csr_matrix | None = None
    M: Array | None = None
    jc: sp.csr_matrix | None = None
    joint: _JointBlock | None = None


@dataclass
class _JointBlock:
    """A demonstration's part of the joint problem: ``RᵀR = [2M̃, J̃_Iᵀ]ᵀ[2M̃, J̃_Iᵀ]``.

    ``M̃ = P_E M``, ``J̃_Iᵀ = P_E J_Iᵀ`` (``P_E``: projection off the equality rows); the
    equality multipliers follow as ``κ = −(2 ZM θ + ZI λ_I)``.
    """

    R: Array  # (p + a_I, p + a_I)
    ineq_rows: IntArray  # positions of the inequality rows among the active rows
    eq_rows: IntArray
    ZM: Array  # (a_E, p)
    ZI: Array  # (a_E, a_I)


def cost_gradient_matrix(problem: MotionProblem, ev: Evaluation) -> Array:
    """``M = Jᵀ diag(Φ) A`` (``(N, p)``) at an evaluation: ``∇f = 2 M θ``."""
    size, first = problem.extended_size, problem.prefix_len * problem.n
    names = problem.parameters
    M = np.zeros((problem.N, len(names)))
    for te in ev.of_kind("cost"):
        term = te.term
        assert term.param is not None
        col = te.blocks.rmatvec(term.weight * te.value, size)[first:]
        M[:, names.index(term.param)] += col
    return M


def active_constraints(
    problem: MotionProblem, ev: Evaluation, active_tol: float
) -> tuple[sp.csr_matrix, ActiveRows]:
    """The sparse ``(a, N)`` Jacobian of the active rows, sorted by time, and the row map.

    Active: every equality row, and inequality rows with ``g ≥ −active_tol``.
    """
    size, first = problem.extended_size, problem.prefix_len * problem.n
    term_index = {id(t): i for i, t in enumerate(problem.terms)}
    ri, ci, vi = [], [], []
    keys_t, keys_term, keys_step, keys_row, keys_ineq = [], [], [], [], []
    off = 0
    for te in ev.terms:
        kind = te.term.kind
        if kind == "cost":
            continue
        val = te.value
        mask = np.ones(val.shape, dtype=bool) if kind == "eq" else val >= -active_tol
        step, row = np.nonzero(mask)
        if step.size == 0:
            continue
        jac = te.blocks.jac[step, row]  # (r, W)
        w = jac.shape[1]
        cols = te.blocks.col0[step][:, None] + np.arange(w)[None, :] - first
        rows = np.broadcast_to(np.arange(off, off + step.size)[:, None], cols.shape)
        keep = (cols >= 0) & (jac != 0.0)
        ri.append(rows[keep])
        ci.append(cols[keep])
        vi.append(jac[keep])
        keys_t.append(te.term.times[step])
        keys_term.append(np.full(step.size, term_index[id(te.term)]))
        keys_step.append(step)
        keys_row.append(row)
        keys_ineq.append(np.full(step.size, kind == "ineq"))
        off += step.size
    a = off
    if a == 0:
        empty = np.zeros(0, dtype=np.intp)
        return sp.csr_matrix((0, problem.N)), ActiveRows(
            empty, empty, empty, np.zeros(0, dtype=bool)
        )
    t_all = np.concatenate(keys_t)
    term_all = np.concatenate(keys_term).astype(np.intp)
    order = np.lexsort((np.concatenate(keys_row), term_all, t_all))  # by time, term, row
    inv = np.empty(a, dtype=np.intp)
    inv[order] = np.arange(a)
    jc = sp.csr_matrix(
        (np.concatenate(vi), (inv[np.concatenate(ri)], np.concatenate(ci))),
        shape=(a, size - first),
    )
    rows_map = ActiveRows(
        term_all[order],
        np.concatenate(keys_step).astype(np.intp)[order],
        np.concatenate(keys_row).astype(np.intp)[order],
        np.concatenate(keys_ineq)[order],
    )
    return jc, rows_map


def kkt_system(
    problem: MotionProblem,
    demo: Demonstration,
    options: LearnOptions | None = None,
    keep_matrices: bool = True,
) -> DemoKKT:
    """Φ, J, M, the active set and ``Q_d`` of one demonstration.

    Args:
        problem: the problem.
        demo: the demonstration (checked against the problem).
        options: learning settings (active set tolerance, projection).
        keep_matrices: keep Φ, J, M and ``J_c`` in the result (memory ``O(N·(p + a))``).

    Raises:
        DemonstrationError: the demonstration does not fit the problem.
    """
    opt = options or LearnOptions()
    x, prefix, env = demo.check(problem)
    ev = problem.evaluate(x, env, env_checked=True, prefix=prefix)
    M = cost_gradient_matrix(problem, ev)
    jc, rows = active_constraints(problem, ev, opt.active_tol)
    proj = ConstraintProjector(jc, opt.rank_tol, opt.refine, opt.projection)
    PM, Z = proj.apply(M)
    R = _qr_r(2.0 * PM)
    Q = R.T @ R
    gram = 4.0 * (M.T @ M)
    violations = {}
    for te in ev.terms:
        if te.term.kind == "eq":
            violations[te.term.name] = float(np.max(np.abs(te.value)))
        elif te.term.kind == "ineq":
            violations[te.term.name] = float(max(np.max(te.value), 0.0))
    joint = _joint_block(jc, rows, M, opt) if opt.method == "joint" else None
    return DemoKKT(
        name=demo.name,
        Q=Q,
        gram=gram,
        R=_square_r(R, M.shape[1]),
        Z=Z,
        active=rows,
        redundant=~proj.keep,
        violations=violations,
        bandwidth=proj.bandwidth,
        phi=ev.values("cost") if keep_matrices else None,
        jacobian=ev.jacobian("cost") if keep_matrices else None,
        M=M if keep_matrices else None,
        jc=jc if keep_matrices else None,
        joint=joint,
    )


def _qr_r(X: Array) -> Array:
    """The ``R`` factor (``(min(r, q), q)``) of a QR factorisation of ``X`` ``(r, q)``."""
    return np.asarray(sla.qr(X, mode="economic")[1]) if X.shape[0] else np.zeros((0, X.shape[1]))


def _square_r(R: Array, p: int) -> Array:
    """Pad a QR ``R`` factor with fewer than ``p`` rows (short ``N``) to ``(p, p)``."""
    if R.shape[0] == p:
        return R
    out = np.zeros((p, R.shape[1]))
    out[: R.shape[0]] = R
    return out


def _joint_block(jc: sp.csr_matrix, rows: ActiveRows, M: Array, opt: LearnOptions) -> _JointBlock:
    """Project off the equality rows and compress ``[2M̃, J̃_Iᵀ]`` to its R factor."""
    eq = np.flatnonzero(~rows.inequality)
    iq = np.flatnonzero(rows.inequality)
    proj_e = ConstraintProjector(jc[eq], opt.rank_tol, opt.refine, opt.projection)
    ji_t = np.asarray(jc[iq].T.toarray()) if iq.size else np.zeros((M.shape[0], 0))
    X = np.hstack([2.0 * M, ji_t])
    PX, Z = proj_e.apply(X)
    R = _qr_r(PX)
    R = _square_r(R, X.shape[1])
    p = M.shape[1]
    return _JointBlock(R, iq, eq, Z[:, :p] / 2.0, Z[:, p:])


# ------------------------------------------------------------------------------------- QP solvers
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


# ------------------------------------------------------------------------------------- reports
@dataclass
class IdentifiabilityReport:
    """Which parameters the demonstrations determine.

    Attributes:
        parameters: all parameter names (θ order).
        identifiable: per parameter: True when its (normalised) value is learned.
        reasons: per unidentifiable parameter, why.
        excitation: per parameter ``‖PM_j‖/‖M_j‖`` over all demonstrations (0: the active
            constraints explain its feature gradient; NaN: zero features or excluded).
        fitted: parameters the QP was solved over (the others are θ = 0).
        tangent_eigenvalues: ``(q−1,)`` ascending eigenvalues of ``Q`` restricted to the
            tangent space ``{v: Σv = 0}`` of the simplex over ``fitted``.
        tangent_relative: the same divided by the largest.
        directions: near-null tangent directions (relative eigenvalue ≤
            ``identifiability_tol``), each as named unit-vector components.
    """

    parameters: tuple[str, ...]
    identifiable: dict[str, bool]
    reasons: dict[str, str]
    excitation: dict[str, float]
    fitted: tuple[str, ...]
    tangent_eigenvalues: Array
    tangent_relative: Array
    directions: list[dict[str, float]] = field(default_factory=list)

    @property
    def unidentifiable(self) -> list[str]:
        """Names of the parameters whose value the data do not determine."""
        return [p for p in self.parameters if not self.identifiable[p]]

    @property
    def condition(self) -> float:
        """Largest over smallest tangent eigenvalue (inf when singular, 1 with one parameter)."""
        ev = self.tangent_eigenvalues
        if ev.size == 0:
            return 1.0
        return float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf")

    def summary(self) -> str:
        lines = [f"tangent-space condition number {self.condition:.3g}"]
        for name in self.parameters:
            state = "identifiable" if self.identifiable[name] else "NOT identifiable"
            extra = f": {self.reasons[name]}" if name in self.reasons else ""
            lines.append(f"  {name}: {state} (excitation {self.excitation[name]:.2e}){extra}")
        return "\n".join(lines)


@dataclass
class DemoResult:
    """Per-demonstration outcome of :func:`learn`.

    KKT residuals are ``‖∇f + J_cᵀλ‖₂`` at the demonstration with the multipliers that fit
    best for that θ (``"after"``: the learned θ and the method's multipliers; ``"before"``: the
    uniform θ over the fitted parameters, closed-form multipliers), both with ``Σθ = 1``; the
    relative versions divide by ``‖∇f‖₂``.

    Attributes:
        name: the demonstration's name.
        multipliers: per constraint term, ``(nt, dim)`` multipliers at the learned θ (0 on
            inactive and redundant rows).
        active: per constraint term, ``(nt, dim)`` True on active rows.
        n_active: number of active rows.
        n_redundant: active rows dropped as redundant.
        kkt_before, kkt_after: absolute residuals.
        kkt_relative_before, kkt_relative_after: relative residuals.
        negative_multipliers: active inequality rows with ``λ < 0`` at the learned θ (the
            closed form does not enforce the sign; ``method="joint"`` does).
        min_inequality_multiplier: the smallest inequality multiplier (0 with none).
        max_violation: largest constraint violation at the demonstration.
        bandwidth: half-bandwidth (rows) of ``J_c J_cᵀ``.
    """

    name: str
    multipliers: dict[str, Array]
    active: dict[str, NDArray[np.bool_]]
    n_active: int
    n_redundant: int
    kkt_before: float
    kkt_after: float
    kkt_relative_before: float
    kkt_relative_after: float
    negative_multipliers: int
    min_inequality_multiplier: float
    max_violation: float
    bandwidth: int


@dataclass
class LearnResult:
    """Result of :func:`learn`.

    Attributes:
        parameters: parameter names (θ order = ``problem.parameters``).
        theta: learned θ by name, ``Σθ = 1`` (0 for left-out parameters).
        theta_vector: ``(p,)`` the same.
        method: the QP variant used.
        objective: ``θᵀQθ`` at the result.
        objective_relative: ``θᵀQθ / θᵀ(Σ_d 4M_dᵀM_d)θ``: the fraction of the squared cost
            gradient the constraints cannot explain (0 for exactly optimal demonstrations).
        Q: ``(p, p)`` ``Σ_d Q_d``.
        identifiability: the identifiability report.
        demos: per demonstration.
        options: the settings used.
        problem: the problem's description (``problem.describe()``).
        seconds: wall time.
    """

    parameters: tuple[str, ...]
    theta: dict[str, float]
    theta_vector: Array
    method: str
    objective: float
    objective_relative: float
    Q: Array
    identifiability: IdentifiabilityReport
    demos: list[DemoResult]
    options: LearnOptions
    problem: dict[str, Any]
    seconds: float

    @property
    def identifiable(self) -> dict[str, bool]:
        """Per parameter, whether its value is learned."""
        return dict(self.identifiability.identifiable)

    @property
    def unidentifiable(self) -> list[str]:
        """Parameters the data cannot determine (never read their θ as learned)."""
        return self.identifiability.unidentifiable

    def theta_identifiable(self) -> dict[str, float]:
        """θ of the identifiable parameters only, renormalised to sum 1."""
        names = [p for p in self.parameters if self.identifiability.identifiable[p]]
        total = sum(self.theta[p] for p in names)
        return {p: (self.theta[p] / total if total > 0 else 0.0) for p in names}

    def model(self, name: str | None = None) -> LearnedModel:
        """A :class:`LearnedModel` to save and to use with :func:`ikkt.optimize`."""
        return LearnedModel(
            parameters=self.parameters,
            theta=dict(self.theta),
            identifiable=self.identifiable,
            problem=self.problem,
            provenance={
                "ikkt_version": _version(),
                "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                "name": name or str(self.problem.get("name", "model")),
                "method": self.method,
                "demonstrations": [d.name for d in self.demos],
                "options": _jsonable(asdict(self.options)),
                "objective_relative": self.objective_relative,
                "unidentifiable": self.unidentifiable,
            },
        )

    def summary(self) -> str:
        """Human-readable lines: θ with identifiability, fit quality per demonstration."""
        lines = [
            f"learned θ ({self.method}, {len(self.demos)} demonstrations, {self.seconds:.3f} s); "
            f"unexplained gradient fraction {self.objective_relative:.2e}"
        ]
        for p in self.parameters:
            tag = "" if self.identifiability.identifiable[p] else "  (NOT identifiable)"
            lines.append(f"  {p:>20s} = {self.theta[p]:.6g}{tag}")
        for d in self.demos:
            lines.append(
                f"  demo {d.name}: KKT residual {d.kkt_relative_before:.2e} -> "
                f"{d.kkt_relative_after:.2e} (relative), {d.n_active} active rows"
                + (f", {d.negative_multipliers} negative λ" if d.negative_multipliers else "")
            )
        return "\n".join(lines)


# ------------------------------------------------------------------------------------- learning
def learn(
    problem: MotionProblem,
    demos: Sequence[Demonstration | str | Path],
    options: LearnOptions | None = None,
) -> LearnResult:
    """Learn the cost parameters θ of ``problem`` from demonstrations (inverse KKT).

    Args:
        problem: the motion problem whose cost parameters are learned (``problem.parameters``).
        demos: demonstrations (or paths of demonstration files), each with ``T``, ``n`` and
            environment matching the problem.
        options: settings (:class:`LearnOptions`).

    Returns:
        A :class:`LearnResult`: θ (``Σθ = 1``), multipliers and KKT residuals per
        demonstration, and the identifiability report.

    Raises:
        LearningError: no demonstrations, no cost parameters, zero features (by default),
            or no information at all (``Q = 0``: the constraints explain every cost gradient).
        DemonstrationError: a demonstration that does not fit the problem (names it).
        UnknownParameterError: ``options.exclude`` names an unknown parameter.
    """
    t0 = time.perf_counter()
    opt = options or LearnOptions()
    opt.validate(problem)
    names = problem.parameters
    p = len(names)
    if p == 0:
        raise LearningError(
            "the problem has no cost parameters: add cost terms (problem.add_cost) to learn"
        )
    if isinstance(demos, (str, Path, Demonstration)):
        demos = [demos]
    demo_list = [d if isinstance(d, Demonstration) else Demonstration.load(d) for d in demos]
    if not demo_list:
        raise LearningError("no demonstrations given")
    for d in demo_list:
        if not isinstance(d, Demonstration):
            raise DemonstrationError(f"expected Demonstration objects, got {type(d).__name__}")

    systems: list[DemoKKT] = []
    R_all = np.zeros((0, p))
    for d in demo_list:
        sysd = kkt_system(problem, d, opt, keep_matrices=False)
        systems.append(sysd)
        R_all = _qr_r(np.vstack([R_all, sysd.R]))
        log.debug("demo %s: %d active rows", d.name, sysd.active.size)
    Q = sum((s.Q for s in systems), np.zeros((p, p)))
    gram = sum((s.gram for s in systems), np.zeros((p, p)))

    # ---- parameters with no information
    diag_g = np.diag(gram).copy()
    diag_q = np.clip(np.diag(Q), 0.0, None)
    reasons: dict[str, str] = {}
    excitation: dict[str, float] = {}
    largest = float(np.sqrt(diag_g.max())) if diag_g.size else 0.0
    if not largest > 0:
        raise LearningError(
            "all cost features (or their Jacobians) are zero at every demonstration: the "
            "demonstrations carry no information about θ"
        )
    zero = [names[j] for j in range(p) if not np.sqrt(diag_g[j]) > 1e-12 * largest]
    zero_set = set(zero)
    if zero and opt.zero_features == "error":
        raise LearningError(
            f"parameter(s) {zero} have zero cost features (or zero feature Jacobians) at every "
            "demonstration, so the demonstrations say nothing about their weights; remove "
            "those terms, list them in LearnOptions.exclude, or set zero_features='report'"
        )
    for j, name in enumerate(names):
        if name in opt.exclude:
            excitation[name] = float("nan")
            reasons[name] = "excluded by LearnOptions.exclude (held at θ = 0)"
        elif name in zero_set:
            excitation[name] = float("nan")
            reasons[name] = "its cost features are zero at every demonstration"
        else:
            rho = float(np.sqrt(diag_q[j] / diag_g[j]))
            excitation[name] = rho
            if rho <= opt.excitation_tol:
                reasons[name] = (
                    f"the active constraints explain its feature gradient at every "
                    f"demonstration (‖PM‖/‖M‖ = {rho:.1e} ≤ {opt.excitation_tol:.0e})"
                )
    fit = [j for j in range(p) if names[j] not in reasons]
    if not fit:
        raise LearningError(
            "no information about θ: Q = Σ_d Q_d is zero on every parameter, i.e. the active "
            f"constraints explain every cost gradient at every demonstration ({reasons})"
        )
    fit_idx = np.array(fit, dtype=np.intp)
    Rf = R_all[:, fit_idx]
    Qf = Q[np.ix_(fit_idx, fit_idx)]

    # ---- the QP
    lam_joint: list[Array] | None = None
    if opt.method == "joint":
        th_f, lam_joint = _solve_joint(systems, fit_idx)
    else:
        Rq = Rf
        if opt.ridge > 0:
            rho = opt.ridge * float(np.trace(Qf)) / len(fit)
            Rq = np.vstack([Rf, np.sqrt(rho) * np.eye(len(fit))])
        th_f = simplex_qp(Rq)
        if opt.method == "sphere":
            th_s = sphere_qp(
                Qf, [th_f], max_iterations=opt.newton_max_iterations, tol=opt.newton_tol
            )
            th_f = th_s / th_s.sum() if th_s.sum() > 0 else th_f
    theta = np.zeros(p)
    theta[fit_idx] = np.maximum(th_f, 0.0)
    theta /= theta.sum()

    # ---- identifiability on the simplex's tangent space
    tangent_ev, tangent_rel, directions = _tangent_analysis(Rf, [names[j] for j in fit], opt)
    for direc in directions:
        for name, comp in direc.items():
            big = max(abs(v) for v in direc.values())
            if abs(comp) >= opt.component_tol * big and name not in reasons:
                others = [k for k, v in direc.items() if k != name and abs(v) >= 0.3 * big]
                reasons[name] = (
                    "the data cannot tell it apart from "
                    + (", ".join(others) if others else "the other parameters")
                    + " (near-zero curvature of the KKT loss on the simplex)"
                )
    report = IdentifiabilityReport(
        parameters=names,
        identifiable={n: n not in reasons for n in names},
        reasons=reasons,
        excitation=excitation,
        fitted=tuple(names[j] for j in fit),
        tangent_eigenvalues=tangent_ev,
        tangent_relative=tangent_rel,
        directions=directions,
    )

    # ---- per-demonstration results
    theta_before = np.zeros(p)
    theta_before[fit_idx] = 1.0 / fit_idx.size
    results = [
        _demo_result(
            problem, s, theta, theta_before, None if lam_joint is None else lam_joint[i], opt
        )
        for i, s in enumerate(systems)
    ]
    obj = float(np.sum((R_all @ theta) ** 2))
    grad2 = float(theta @ gram @ theta)
    return LearnResult(
        parameters=names,
        theta=dict(zip(names, map(float, theta), strict=True)),
        theta_vector=theta,
        method=opt.method,
        objective=obj,
        objective_relative=obj / grad2 if grad2 > 0 else float("nan"),
        Q=Q,
        identifiability=report,
        demos=results,
        options=opt,
        problem=problem.describe(),
        seconds=time.perf_counter() - t0,
    )


def _tangent_analysis(
    Rf: Array, names: list[str], opt: LearnOptions
) -> tuple[Array, Array, list[dict[str, float]]]:
    """Eigenvalues of ``Q = RᵀR`` on ``{v: Σv = 0}`` and its near-null directions."""
    q = Rf.shape[1]
    if q < 2:
        return np.zeros(0), np.zeros(0), []
    B = sla.null_space(np.ones((1, q)))  # (q, q-1) orthonormal
    _, sv, vt = np.linalg.svd(Rf @ B, full_matrices=True)
    s_pad = np.zeros(q - 1)
    s_pad[: sv.size] = sv
    ev = (s_pad**2)[::-1]  # ascending
    vecs = vt[::-1]
    top = float(ev[-1])
    rel = ev / top if top > 0 else np.ones_like(ev)
    directions = []
    for k in range(q - 1):
        if rel[k] <= opt.identifiability_tol:
            v = B @ vecs[k]
            v = v / np.max(np.abs(v))
            directions.append({names[i]: float(v[i]) for i in range(q) if abs(v[i]) > 1e-3})
    return ev, rel, directions


def _solve_joint(systems: list[DemoKKT], fit_idx: IntArray) -> tuple[Array, list[Array]]:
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


def _sqrt_pos(v: float) -> float:
    return float(np.sqrt(v)) if v > 0 else 0.0


def _demo_result(
    problem: MotionProblem,
    s: DemoKKT,
    theta: Array,
    theta_before: Array,
    lam_ineq: Array | None,
    opt: LearnOptions,
) -> DemoResult:
    rows = s.active
    if lam_ineq is None:
        lam = -2.0 * (s.Z @ theta)
        after2 = float(np.sum((s.R @ theta) ** 2))
    else:
        jb = s.joint
        assert jb is not None
        lam = np.zeros(rows.size)
        lam[jb.ineq_rows] = lam_ineq
        lam[jb.eq_rows] = -(2.0 * jb.ZM @ theta + jb.ZI @ lam_ineq)
        z = np.concatenate([theta, lam_ineq])
        after2 = float(np.sum((jb.R @ z) ** 2))
    before2 = float(np.sum((s.R @ theta_before) ** 2))
    g_after = _sqrt_pos(float(theta @ s.gram @ theta))
    g_before = _sqrt_pos(float(theta_before @ s.gram @ theta_before))
    mult: dict[str, Array] = {}
    active: dict[str, NDArray[np.bool_]] = {}
    for i, t in enumerate(problem.terms):
        if t.kind == "cost":
            continue
        shape = (t.times.size, t.feature.dim)
        mult[t.name] = np.zeros(shape)
        active[t.name] = np.zeros(shape, dtype=bool)
        sel = rows.term == i
        mult[t.name][rows.step[sel], rows.row[sel]] = lam[sel]
        active[t.name][rows.step[sel], rows.row[sel]] = True
    lam_i = lam[rows.inequality]
    neg_tol = 1e-8 * max(float(np.max(np.abs(lam), initial=0.0)), 1e-300)
    after = _sqrt_pos(after2)
    before = _sqrt_pos(before2)
    return DemoResult(
        name=s.name,
        multipliers=mult,
        active=active,
        n_active=rows.size,
        n_redundant=int(s.redundant.sum()),
        kkt_before=before,
        kkt_after=after,
        kkt_relative_before=before / g_before if g_before > 0 else float("nan"),
        kkt_relative_after=after / g_after if g_after > 0 else float("nan"),
        negative_multipliers=int(np.sum(lam_i < -neg_tol)),
        min_inequality_multiplier=float(np.min(lam_i, initial=0.0)),
        max_violation=max(s.violations.values(), default=0.0),
        bandwidth=s.bandwidth,
    )


# ------------------------------------------------------------------------------------- the model
@dataclass
class LearnedModel:
    """A learned θ with what it belongs to, as saved in a JSON model file.

    File (``format`` ``"ikkt-learned-model"``, ``version`` 1): ``parameters`` (names, θ order),
    ``theta`` (by name, ``Σθ = 1``), ``identifiable`` (by name), ``problem`` (the problem's
    ``describe()``: robot, T, τ, terms...) and ``provenance`` (ikkt version, UTC date, method,
    demonstration names, options). Features are Python objects, so the problem is not rebuilt
    from the file: build it in code and use ``optimize(problem, model.theta_for(problem), y)``.

    Attributes:
        parameters: parameter names.
        theta: θ by name.
        identifiable: per parameter, whether its value was determined by the data.
        problem: description of the problem learned on.
        provenance: where the model comes from.
    """

    parameters: tuple[str, ...]
    theta: dict[str, float]
    identifiable: dict[str, bool]
    problem: dict[str, Any]
    provenance: dict[str, Any]

    def theta_for(self, problem: MotionProblem, check_terms: bool = False) -> dict[str, float]:
        """θ by name for ``problem``, checking that its parameters are the model's.

        Args:
            problem: the problem to solve with this θ.
            check_terms: also require the same term descriptions as the learning problem
                (horizon, time step and prefix may differ).

        Raises:
            UnknownParameterError: parameter names differ (lists the differences).
            InvalidInputError: with ``check_terms``, the terms differ.
        """
        mine, theirs = list(self.parameters), list(problem.parameters)
        if set(mine) != set(theirs):
            raise UnknownParameterError(
                f"the model's parameters {mine} do not match the problem's {theirs}: "
                f"missing from the problem {sorted(set(mine) - set(theirs))}, "
                f"unknown to the model {sorted(set(theirs) - set(mine))}"
            )
        if check_terms:
            a = _jsonable(self.problem.get("terms"))
            b = _jsonable(problem.describe().get("terms"))
            if json.dumps(a, sort_keys=True) != json.dumps(b, sort_keys=True):
                raise InvalidInputError(
                    "the problem's terms differ from those the model was learned on"
                )
        return {k: float(self.theta[k]) for k in theirs}

    def to_json(self) -> dict[str, Any]:
        """The JSON object written by :meth:`save`."""
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "parameters": list(self.parameters),
            "theta": {k: float(self.theta[k]) for k in self.parameters},
            "identifiable": {k: bool(self.identifiable.get(k, False)) for k in self.parameters},
            "problem": _jsonable(self.problem),
            "provenance": _jsonable(self.provenance),
        }

    def save(self, path: str | Path) -> Path:
        """Write the JSON file atomically (temporary file, then ``os.replace``)."""
        text = json.dumps(self.to_json(), indent=2, allow_nan=False)

        def write(tmp: str) -> None:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")

        return write_atomic(path, write, ".json")

    @classmethod
    def load(cls, path: str | Path) -> LearnedModel:
        """Read a model file.

        Raises:
            InvalidInputError: missing file, invalid JSON, wrong format or version, or
                inconsistent content (θ not matching the parameter names, negative or NaN θ).
        """
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError(f"model file {str(p)!r} does not exist")
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InvalidInputError(f"cannot read model file {str(p)!r}: {exc}") from exc
        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise InvalidInputError(f"{str(p)!r} is not an ikkt model (format {MODEL_FORMAT!r})")
        if int(data.get("version", -1)) > MODEL_VERSION:
            raise InvalidInputError(
                f"{str(p)!r}: model version {data.get('version')} is newer than this ikkt "
                f"supports ({MODEL_VERSION}); update ikkt"
            )
        params = data.get("parameters")
        theta = data.get("theta")
        if not isinstance(params, list) or not isinstance(theta, dict):
            raise InvalidInputError(f"{str(p)!r}: 'parameters' (list) and 'theta' (object) needed")
        if set(params) != set(theta):
            raise InvalidInputError(
                f"{str(p)!r}: theta names {sorted(theta)} differ from parameters {params}"
            )
        vals = np.array([theta[k] for k in params], dtype=float)
        if not np.all(np.isfinite(vals)) or np.any(vals < 0):
            raise InvalidInputError(f"{str(p)!r}: theta must be finite and ≥ 0")
        return cls(
            parameters=tuple(params),
            theta={k: float(theta[k]) for k in params},
            identifiable={k: bool(v) for k, v in dict(data.get("identifiable", {})).items()},
            problem=dict(data.get("problem", {})),
            provenance=dict(data.get("provenance", {})),
        )


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("ikkt")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and tuples for JSON."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, range):
        return list(obj)
    return obj


def relative_error(
    estimate: Mapping[str, float],
    truth: Mapping[str, float],
    names: Sequence[str] | None = None,
) -> dict[str, float]:
    """Per-parameter relative error ``|θ̂_j − θ*_j|/θ*_j``, both normalised to sum 1 over ``names``.

    Args:
        estimate: θ̂ by name.
        truth: θ* by name.
        names: the parameters to compare (default: all of ``truth``'s), e.g. the identifiable
            ones (``result.theta_identifiable()``'s keys).
    """
    keys = list(names if names is not None else truth.keys())
    t = np.array([truth[k] for k in keys], dtype=float)
    e = np.array([estimate[k] for k in keys], dtype=float)
    t = t / t.sum()
    e = e / e.sum()
    return {k: float(abs(e[i] - t[i]) / t[i]) for i, k in enumerate(keys)}
