"""Per-demonstration KKT systems (paper §4, eq. 11–12), without any N×N matrix.

Per demonstration ``d`` (``N = T·n`` free variables, ``p`` parameters, ``a`` active rows):

* ``M = Jᵀ diag(Φ) A`` (``(N, p)``), so ``∇f = 2 M θ``
  (:meth:`ikkt.Evaluation.cost_gradient_matrix`);
* ``J_c`` (``(a, N)``, sparse): every equality row and every inequality row with
  ``g ≥ −active_tol``, sorted by time so that ``J_c J_cᵀ`` is banded
  (:meth:`ikkt.Evaluation.active_rows`);
* ``λ(θ) = −(J_c J_cᵀ)⁻¹ J_c ∇f`` and the KKT residual ``P ∇f``, ``P = I − J_cᵀ(J_c J_cᵀ)⁻¹J_c``;
* ``Q_d = 4 (PM)ᵀ(PM) = 4 (MᵀM − (UᵀM)ᵀ(UᵀM))`` with ``U = J_cᵀ L⁻ᵀ`` an orthonormal basis of
  ``range(J_cᵀ)``, ``L Lᵀ = J_c J_cᵀ`` its banded Cholesky factorisation (redundant rows are
  found by the pivots and dropped: see :class:`ConstraintProjector`).

``P`` and ``U`` are never formed: ``PM = M − J_cᵀ Z``, ``Z = (J_c J_cᵀ)⁻¹ J_c M``, computed with
a banded solve (``O(a·b²)``, ``b`` the row bandwidth) and one step of iterative refinement;
memory is ``O(N·(p + a))`` per demonstration and is released before the next one.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import lapack

from .. import parallel
from ..demos import Demonstration
from ..errors import DemonstrationError, LearningError
from ..evaluation import ActiveSet, TermViolation
from ..linalg.banded import (
    cholesky_banded_or_none,
    gram_banded,
    independent_rows_banded,
    upper_mask,
)
from ..linalg.sparse_rows import SparseRows
from ..problem import MotionProblem
from ._collect import Scoped, collect
from .options import LearnOptions, task_keys

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
log = logging.getLogger(__name__)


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
        jc: sp.csr_matrix | SparseRows,
        rank_tol: float = 1e-10,
        refine: bool = True,
        method: str = "banded",
    ) -> None:
        rows = jc if isinstance(jc, SparseRows) else SparseRows.from_csr(jc)
        self.a, self.N = rows.shape
        self.refine = refine
        self.method = method
        self.keep: NDArray[np.bool_] = np.ones(self.a, dtype=bool)
        self.bandwidth = 0
        self._rank: int | None = None
        self._jc = rows
        if self.a == 0:
            return
        if method == "dense":
            self._init_dense(rank_tol)
            return
        ab = gram_banded(rows)
        factor = cholesky_banded_or_none(ab, rank_tol)
        if factor is None:
            self.keep = independent_rows_banded(ab, rank_tol)
            rows = rows.take(np.flatnonzero(self.keep))
            ab = gram_banded(rows)
            factor = cholesky_banded_or_none(ab, 0.0)
            if factor is None:  # pragma: no cover - only with pathological scaling
                raise LearningError(
                    "the active constraint Jacobian is numerically rank deficient beyond what "
                    "rank_tol resolves; raise LearnOptions.rank_tol"
                )
        self.bandwidth = ab.shape[0] - 1
        self._kept = rows
        self._data = rows.data
        self._columns = rows.indices.astype(np.intp, copy=False)
        self._entry_rows = rows.entry_rows
        self._bins: dict[int, tuple[IntArray, IntArray]] = {}
        self._factor = factor

    @property
    def rank(self) -> int:
        """Number of independent active rows."""
        if self._rank is None:
            self._rank = int(self.keep.sum())
        return self._rank

    def _init_dense(self, rank_tol: float) -> None:
        jt = self._jc.csr.T.toarray()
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
        if self.rank == 0:
            return X.copy(), Z
        if self.method == "dense":
            c = self._u.T @ X
            PX = X - self._u @ c
            Z[self._piv] = sla.solve_triangular(self._r11, c)
            return PX, Z
        zk = self._solve(self._product(X))
        PX = X - self._transpose_product(zk)
        if self.refine:
            dz = self._solve(self._product(PX))
            PX -= self._transpose_product(dz)
            zk += dz
        if self.rank == self.a:  # no redundant rows: Z is zk (in C order, as Z[keep] = zk)
            return PX, np.ascontiguousarray(zk)
        Z[self.keep] = zk
        return PX, Z

    # J_k X and J_kᵀ Z as bincounts over the entries of the kept rows: each sum in the order
    # of scipy's CSR/CSC products (entry order), bit for bit, without their per-call overhead
    def _bin_indices(self, r: int) -> tuple[IntArray, IntArray]:
        """The flat bins of ``J_k X``'s and ``J_kᵀ Z``'s entry products for ``r`` columns."""
        hit = self._bins.get(r)
        if hit is None:
            cols = np.arange(r)
            hit = (
                (self._entry_rows[:, None] * r + cols).ravel(),
                (self._columns[:, None] * r + cols).ravel(),
            )
            self._bins[r] = hit
        return hit

    def _product(self, X: Array) -> Array:
        """``J_k X`` ``(rank, r)`` for ``X`` ``(N, r)``."""
        r = X.shape[1]
        w = self._data[:, None] * X.take(self._columns, axis=0)
        out = np.bincount(self._bin_indices(r)[0], w.ravel(), minlength=self._kept.shape[0] * r)
        return out.astype(np.float64, copy=False).reshape(-1, r)

    def _transpose_product(self, Z: Array) -> Array:
        """``J_kᵀ Z`` ``(N, r)`` for ``Z`` ``(rank, r)``."""
        r = Z.shape[1]
        w = self._data[:, None] * Z.take(self._entry_rows, axis=0)
        out = np.bincount(self._bin_indices(r)[1], w.ravel(), minlength=self.N * r)
        return out.astype(np.float64, copy=False).reshape(-1, r)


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
        over_tolerance: the constraint terms violated by more than
            ``LearnOptions.constraint_tol`` (with ``constraint_violations="report"``).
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
    active: ActiveSet
    redundant: NDArray[np.bool_]
    violations: dict[str, float]
    bandwidth: int
    phi: Array | None = None
    jacobian: sp.csr_matrix | None = None
    M: Array | None = None
    jc: sp.csr_matrix | None = None
    joint: JointBlock | None = None
    over_tolerance: list[TermViolation] = field(default_factory=list)


@dataclass
class JointBlock:
    """A demonstration's part of the joint problem: ``RᵀR = [2M̃, J̃_Iᵀ]ᵀ[2M̃, J̃_Iᵀ]``.

    ``M̃ = P_E M``, ``J̃_Iᵀ = P_E J_Iᵀ`` (``P_E``: projection off the equality rows); the
    equality multipliers follow as ``κ = −(2 ZM θ + ZI λ_I)``.
    """

    R: Array  # (p + a_I, p + a_I)
    ineq_rows: IntArray  # positions of the inequality rows among the active rows
    eq_rows: IntArray
    ZM: Array  # (a_E, p)
    ZI: Array  # (a_E, a_I)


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
        DemonstrationError: the demonstration does not fit the problem, or (with
            ``constraint_violations="error"``) violates a constraint by more than
            ``constraint_tol``.
    """
    opt = options or LearnOptions()
    x, prefix, env = demo.check(problem)
    ev = problem.evaluate(x, env, env_checked=True, prefix=prefix)
    report = ev.constraint_report(opt.active_tol)
    over = constraint_violations(demo.label, report, opt)
    M = ev.cost_gradient_matrix()
    rows = ev.active_rows(opt.active_tol)
    proj = ConstraintProjector(rows.sparse_rows, opt.rank_tol, opt.refine, opt.projection)
    PM, Z = proj.apply(M)
    R = qr_r(2.0 * PM)
    Q = R.T @ R
    gram = 4.0 * (M.T @ M)
    violations = {v.term: v.max_violation for v in report}  # ev.violations(), read off
    joint = joint_block(rows.jacobian, rows, M, opt) if opt.method == "joint" else None
    return DemoKKT(
        name=demo.name,
        Q=Q,
        gram=gram,
        R=square_r(R, M.shape[1]),
        Z=Z,
        active=rows,
        redundant=~proj.keep,
        violations=violations,
        bandwidth=proj.bandwidth,
        phi=ev.values("cost") if keep_matrices else None,
        jacobian=ev.jacobian("cost") if keep_matrices else None,
        M=M if keep_matrices else None,
        jc=rows.jacobian if keep_matrices else None,
        joint=joint,
        over_tolerance=over,
    )


#: the violation warnings already logged in the current :func:`violations_warned_once` scope
_WARNED: Scoped[set[str]] = Scoped("ikkt_violations_warned", set)


@contextlib.contextmanager
def violations_warned_once() -> Iterator[None]:
    """One run: inside, each warning about demonstrations (:func:`warn_once`: a constraint
    violation — the same demonstration, term, size and place —, a repeated demonstration, or
    demonstrations no θ makes optimal) is logged once; repeats go to the debug log.

    A run that learns the same noisy demonstrations with several learners (``ikkt learn``: plain
    inverse KKT, then the robust fit's start; an experiment: each of its learners) would
    otherwise print every warning once per learner. Outside a scope every learn warns.
    """
    with _WARNED.scope():
        yield


@dataclass(frozen=True)
class ViolationNote:
    """One demonstration's constraint term violated beyond ``tol``, as
    :func:`constraint_violations` would warn about it (``who``: the demonstration's label)."""

    who: str
    term: str
    kind: str
    size: float
    tol: float


#: where :func:`constraint_violations` records its warnings (:func:`violations_collected`)
_COLLECTED: Scoped[list[ViolationNote]] = Scoped("ikkt_violations_collected", list)


def violations_collected() -> contextlib.AbstractContextManager[list[ViolationNote]]:
    """Inside, the warnings on demonstrations that violate constraints (learning anyway:
    ``constraint_violations='report'``) are recorded in the yielded list instead of logged,
    for a caller that summarises them (:func:`ikkt.cross_validate`: one line per cause over
    its folds, where each fold warned again with a slightly different set)."""
    return _COLLECTED.scope()


def constraint_violations(
    who: str, report: list[TermViolation], opt: LearnOptions
) -> list[TermViolation]:
    """The terms of a demonstration's :meth:`~ikkt.Evaluation.constraint_report` violated by
    more than ``opt.constraint_tol`` (``who``: the demonstration's
    :attr:`~ikkt.Demonstration.label`).

    Raises:
        DemonstrationError: with ``constraint_violations="error"``, naming the demonstration,
            each violated term, the time step and row of its largest violation, and the fixes.
    """
    over = [v for v in report if v.max_violation > opt.constraint_tol]
    if not over:
        return []
    where = "; ".join(
        f"term {v.term!r} ({v.kind}) by {v.max_violation:.3g} at t={v.time} row {v.row}"
        for v in over
    )
    msg = (
        f"{who} violates the problem's constraints beyond "
        f"LearnOptions.constraint_tol={opt.constraint_tol:g}: {where}"
    )
    if opt.constraint_violations == "error":
        raise DemonstrationError(
            f"{msg}; fix the demonstration or the problem, raise constraint_tol to the "
            f"recording's noise, or set LearnOptions(constraint_violations='report'){task_keys()}"
        )
    tol = opt.constraint_tol
    notes = [ViolationNote(who, v.term, v.kind, v.max_violation, tol) for v in over]
    if collect(_COLLECTED, *notes):  # cross_validate says them once for all folds
        return over
    warn_once(log, f"{msg} (learning anyway: constraint_violations='report'{task_keys()})")
    return over


def warn_once(logger: logging.Logger, msg: str, kind: str | None = None) -> None:
    """``logger.warning(msg)``, once per :func:`violations_warned_once` scope (a repeat goes to
    the debug log); every time outside one. With ``kind``, once per kind: the first message of
    that kind is logged (saying that later ones are not), the others go to the debug log (an
    experiment's cross-validation learns many subsets of the same demonstrations: the drawer
    printed seven "no θ makes them optimal" lines)."""
    warned = _WARNED.get()
    key = msg if kind is None else f"kind:{kind}"
    if warned is not None and key in warned:
        logger.debug("%s (again)", msg)
        return
    said = msg
    if warned is not None:
        warned.add(key)
        if kind is not None:
            said += " (said once for this run)"
    # tagged: run in an ikkt.parallel worker process, it is said through the parent's
    # warn_once (_said_once), which knows what the earlier items said
    logger.warning("%s", said, extra={WARN_ONCE: (msg, kind)})


#: the attribute of a :func:`warn_once` warning's log record: its ``(msg, kind)``
WARN_ONCE = "ikkt_warn_once"


def _own_scope() -> contextlib.AbstractContextManager[object]:
    """Around each item an :mod:`ikkt.parallel` worker runs: a warn-once scope of its own when
    the caller has one (a worker that ran other items before says its warnings again; the
    caller's :func:`_said_once` says each once)."""
    return violations_warned_once() if _WARNED.get() is not None else contextlib.nullcontext()


def _said_once(record: logging.LogRecord) -> bool:
    """A worker's :func:`warn_once` record said here through this process's ``warn_once``
    (``True``); any other record is not one (``False``)."""
    once = getattr(record, WARN_ONCE, None)
    if once is None:
        return False
    warn_once(logging.getLogger(record.name), once[0], once[1])
    return True


parallel.register(__name__, scope=_own_scope, relay=_said_once)


def qr_r(X: Array) -> Array:
    """The ``R`` factor (``(min(r, q), q)``) of a QR factorisation of ``X`` ``(r, q)``.

    LAPACK ``dgeqrf`` with the optimal workspace, as ``scipy.linalg.qr(X, mode="r")`` calls it
    (the same R, and the same error on inf or NaN) without the wrapper's overhead, which is
    most of its time at ``q`` = a few parameters (two calls per demonstration in :func:`learn`).
    """
    r, q = X.shape
    if not r:
        return np.zeros((0, q))
    if not np.isfinite(X).all():
        raise ValueError("array must not contain infs or NaNs")
    qr, _, _, info = lapack.dgeqrf(X, lwork=_geqrf_lwork(r, q))
    if info != 0:  # pragma: no cover - LAPACK argument error
        raise LearningError(f"QR failed (dgeqrf info {info})")
    k = min(r, q)
    return np.where(upper_mask(k, q), qr[:k], 0.0)


@lru_cache(maxsize=64)
def _geqrf_lwork(r: int, q: int) -> int:
    """The optimal ``dgeqrf`` workspace for an ``(r, q)`` matrix (LAPACK's query)."""
    return int(lapack.dgeqrf(np.zeros((r, q)), lwork=-1)[2][0])


def square_r(R: Array, p: int) -> Array:
    """Pad a QR ``R`` factor with fewer than ``p`` rows (short ``N``) to ``(p, p)``."""
    if R.shape[0] == p:
        return R
    out = np.zeros((p, R.shape[1]))
    out[: R.shape[0]] = R
    return out


def joint_block(jc: sp.csr_matrix, rows: ActiveSet, M: Array, opt: LearnOptions) -> JointBlock:
    """Project off the equality rows and compress ``[2M̃, J̃_Iᵀ]`` to its R factor."""
    eq = np.flatnonzero(~rows.inequality)
    iq = np.flatnonzero(rows.inequality)
    proj_e = ConstraintProjector(jc[eq], opt.rank_tol, opt.refine, opt.projection)
    ji_t = np.asarray(jc[iq].T.toarray()) if iq.size else np.zeros((M.shape[0], 0))
    X = np.hstack([2.0 * M, ji_t])
    PX, Z = proj_e.apply(X)
    R = qr_r(PX)
    R = square_r(R, X.shape[1])
    p = M.shape[1]
    return JointBlock(R, iq, eq, Z[:, :p] / 2.0, Z[:, p:])
