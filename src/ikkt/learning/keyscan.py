"""The per-demonstration structure a key-time scan reuses (:mod:`ikkt.learning.keytimes`).

:func:`superset_problem` merges the candidate problems: each term holds the union of its time
steps. :class:`DemoScan` evaluates a demonstration once in it and keeps, per step of every
term, the cost-gradient piece ``g_i = J_iᵀ φ_i`` (a window of ``(k+1)·n`` entries), the
largest constraint violation, and the superset's active rows (sorted by time). A candidate
problem then only needs

* ``M``'s columns: ``Σ_i a_ij g_i`` over its steps (``a_ij`` its ``A`` entries), cached per
  term and time selection, so a term the key time does not move is summed once per demo;
* its active rows: a row mask on the superset's active Jacobian (time order is kept);
* the banded projection and a p-column QR (:class:`ikkt.learning.ConstraintProjector`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from ..demos import Demonstration
from ..errors import IkktError, InvalidInputError, LearningError
from ..problem import MotionProblem, Term
from .kkt import ConstraintProjector, square_r
from .options import LearnOptions

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
#: largest ``a²·N`` (superset active rows, free variables) for which candidates use the dense
#: Gram matrix of the superset's active rows (one pivoted Cholesky of ≤ a×a per candidate)
DENSE_LIMIT = 1e8


def superset_problem(
    reference: MotionProblem, candidates: Sequence[Sequence[Term]]
) -> MotionProblem:
    """One problem whose every term holds the union of its time steps over the candidates.

    Terms are matched by name (the first candidate that has a term gives its feature).

    Args:
        reference: gives the robot, horizon, time step, order and prefix.
        candidates: each candidate's terms.

    Raises:
        InvalidInputError: a term name with different kinds or feature types in two candidates.
    """
    ref = reference
    sup = MotionProblem(
        ref.robot, T=ref.T, tau=ref.tau, order=ref.order, prefix=ref.prefix, name="superset"
    )
    first: dict[str, Term] = {}
    times: dict[str, set[int]] = {}
    for terms in candidates:
        for term in terms:
            got = first.setdefault(term.name, term)
            if got.kind != term.kind or type(got.feature) is not type(term.feature):
                raise InvalidInputError(
                    f"term {term.name!r} has different kinds or features between key-time "
                    "candidates; give terms that differ different names"
                )
            times.setdefault(term.name, set()).update(term.times.tolist())
    for name, term in first.items():
        ts = sorted(times[name])
        if term.kind == "cost":
            sup.add_cost(term.feature, ts, param=name, name=name, scaling="none")
        elif term.kind == "eq":
            sup.add_eq(term.feature, ts, name=name)
        else:
            sup.add_ineq(term.feature, ts, name=name)
    return sup


class DemoScan:
    """One demonstration evaluated once in the superset problem (module docstring).

    Args:
        sup: the superset problem (:func:`superset_problem`).
        reference: a candidate problem (to check the demonstration against).
        demo: the demonstration.
        opt: learning settings (active set tolerance, projection).

    Raises:
        DemonstrationError: the demonstration does not fit the problems.
    """

    def __init__(
        self, sup: MotionProblem, reference: MotionProblem, demo: Demonstration, opt: LearnOptions
    ) -> None:
        try:
            x, prefix, env = demo.check(reference)
        except IkktError as exc:
            raise type(exc)(f"key-time scan: {exc}") from None
        ev = sup.evaluate(x, env, env_checked=True, prefix=prefix)
        self.opt = opt
        self.N, self.first, self.size, self.T = sup.N, sup.first_free, sup.extended_size, sup.T
        self.index = {t.name: i for i, t in enumerate(sup.terms)}
        self.times = [t.times for t in sup.terms]
        self.pieces: dict[str, tuple[Array, IntArray]] = {}
        self.violation: dict[str, Array] = {}
        for te in ev.terms:
            t = te.term
            if t.kind == "cost":
                b = te.blocks
                self.pieces[t.name] = (np.einsum("tmw,tm->tw", b.jac, te.value), b.col0)
            elif t.kind == "eq":
                self.violation[t.name] = np.max(np.abs(te.value), axis=1)
            else:
                self.violation[t.name] = np.maximum(np.max(te.value, axis=1), 0.0)
        self.active = ev.active_rows(opt.active_tol)
        self.active_time = np.array(
            [self.times[i][s] for i, s in zip(self.active.term, self.active.step, strict=True)],
            dtype=np.intp,
        )
        self._columns: dict[tuple[str, bytes], Array] = {}
        a = self.active.size
        #: small active sets: a dense ``(a, N)`` copy and its Gram matrix, once per demo (a
        #: candidate then costs an a×a pivoted Cholesky); large ones use the banded projector
        self.dense = a * a * self.N <= DENSE_LIMIT
        self._jc_dense = self.active.jacobian.toarray() if self.dense else None
        self._gram = None if self._jc_dense is None else self._jc_dense @ self._jc_dense.T

    def _column(self, name: str, pos: IntArray, key: bytes, per_step: Array) -> Array:
        """``Σ_i a_i g_i`` over a term's steps ``pos`` (superset positions), ``(N,)``; cached."""
        hit = self._columns.get((name, key))
        if hit is not None:
            return hit
        g, col0 = self.pieces[name]
        W = g.shape[1]
        cols = (col0[pos][:, None] + np.arange(W)[None, :]).ravel()
        vals = (per_step[:, None] * g[pos]).ravel()
        out: Array = np.bincount(cols, weights=vals, minlength=self.size)[self.first :].astype(
            float
        )
        self._columns[(name, key)] = out
        return out

    def candidate(self, plan: CandidatePlan) -> tuple[Array, Array, float]:
        """``(R, 4MᵀM, violation)`` of a candidate: ``RᵀR = Q_d``, ``(p, p)``."""
        M = np.zeros((self.N, plan.p))
        for name, pos, key, cols in plan.costs:
            for j, (col, per_step) in enumerate(cols):
                M[:, col] += self._column(name, pos, key + bytes([j]), per_step)
        violation = max(
            (float(np.max(self.violation[name][pos])) for name, pos in plan.constraints),
            default=0.0,
        )
        rows = np.flatnonzero(plan.allowed[self.active.term, self.active_time])
        gram = 4.0 * (M.T @ M)
        if self._jc_dense is None or rows.size == 0:
            jc = self.active.jacobian[rows]
            o = self.opt
            PM = ConstraintProjector(jc, o.rank_tol, o.refine, o.projection).apply(M)[0]
            return r_factor(2.0 * PM), gram, violation
        return self._dense_r(rows, M), gram, violation

    def _dense_r(self, rows: IntArray, M: Array) -> Array:
        """``R`` (``(p, p)``, ``RᵀR = Q_d``) with ``PM = M − J_cᵀ(J_cJ_cᵀ)⁻¹J_cM`` from the
        superset's Gram matrix: a pivoted Cholesky (dropping redundant rows) and one step of
        iterative refinement, as the banded projector does; then a QR of ``2PM``."""
        assert self._jc_dense is not None and self._gram is not None
        G = self._gram[np.ix_(rows, rows)]
        tol = self.opt.rank_tol * float(np.max(np.diag(G)))
        c, piv, rank, info = lapack.dpstrf(G, tol=tol, lower=1)
        if info < 0:  # pragma: no cover - LAPACK argument error
            raise LearningError(f"pivoted Cholesky failed (dpstrf info {info})")
        J = self._jc_dense[rows[piv[:rank] - 1]]
        L = c[:rank, :rank]
        PM = M
        for _ in range(2 if self.opt.refine else 1):
            W, _ = lapack.dtrtrs(L, J @ PM, lower=1)
            Z, _ = lapack.dtrtrs(L, W, lower=1, trans=1)
            PM = PM - J.T @ Z
        return r_factor(2.0 * PM)

    def systems(self, plans: Sequence[CandidatePlan]) -> tuple[list[Array], list[Array]]:
        """Per candidate plan: ``R`` and ``4MᵀM``."""
        out = [self.candidate(plan) for plan in plans]
        return [r for r, _, _ in out], [g for _, g, _ in out]


@dataclass(frozen=True)
class CandidatePlan:
    """What a candidate takes from the superset, worked out once for all demonstrations.

    Attributes:
        p: number of parameters.
        costs: per cost term: its name, its steps' positions in the superset term, a cache key
            of its selection and weights, and per parameter (column, ``(nt,)`` A entries).
        constraints: per constraint term: its name and its steps' positions.
        allowed: ``(superset terms, T + 1)`` True where the candidate has the constraint row.
    """

    p: int
    costs: list[tuple[str, IntArray, bytes, list[tuple[int, Array]]]]
    constraints: list[tuple[str, IntArray]]
    allowed: NDArray[np.bool_]


def plan_candidate(
    sup: MotionProblem, terms: Sequence[Term], names: Sequence[str]
) -> CandidatePlan:
    """The :class:`CandidatePlan` of a candidate's terms in the superset problem ``sup``."""
    index = {t.name: i for i, t in enumerate(sup.terms)}
    allowed = np.zeros((len(sup.terms), sup.T + 1), dtype=bool)
    costs, cons = [], []
    for term in terms:
        i = index[term.name]
        pos = np.searchsorted(sup.terms[i].times, term.times)
        if term.kind == "cost":
            cols = [(names.index(n), a) for n, a in term.param_columns()]
            key = pos.tobytes() + b"".join(a.tobytes() for _, a in cols)
            costs.append((term.name, pos, key, cols))
        else:
            allowed[i, term.times] = True
            cons.append((term.name, pos))
    return CandidatePlan(len(names), costs, cons, allowed)


def r_factor(X: Array) -> Array:
    """The ``(q, q)`` R factor of a QR factorisation of ``X`` ``(r, q)`` (zero-padded rows if
    ``r < q``), by LAPACK ``dgeqrf`` directly (the wrappers' overhead matters per candidate)."""
    r, q = X.shape
    if r == 0:
        return np.zeros((q, q))
    qr, _, _, info = lapack.dgeqrf(X)
    if info != 0:  # pragma: no cover - LAPACK argument error
        raise LearningError(f"QR failed (dgeqrf info {info})")
    return square_r(np.triu(qr[: min(r, q)]), q)


def violations(
    reference: MotionProblem,
    candidates: Sequence[Sequence[Term]],
    demo: Demonstration,
    con_sup: MotionProblem | None,
) -> Array:
    """``(c,)`` each candidate's largest constraint violation at the demonstration.

    ``con_sup`` is the superset of the candidates' constraint terms (``None``: there are
    none); it is evaluated once, values only (no Jacobians).

    Raises:
        DemonstrationError: the demonstration does not fit the problems.
    """
    if con_sup is None:
        return np.zeros(len(candidates))
    try:
        x, prefix, env = demo.check(reference)
    except IkktError as exc:
        raise type(exc)(f"key-time scan: {exc}") from None
    ev = con_sup.evaluate(x, env, env_checked=True, prefix=prefix, jacobians=False)
    per: dict[str, tuple[IntArray, Array]] = {}
    for te in ev.terms:
        v = te.value
        worst = np.max(np.abs(v), axis=1) if te.term.kind == "eq" else np.max(v, axis=1)
        per[te.term.name] = (te.term.times, np.maximum(worst, 0.0))
    out = np.zeros(len(candidates))
    for c, terms in enumerate(candidates):
        for term in terms:
            if term.kind != "cost":
                times, worst = per[term.name]
                out[c] = max(out[c], float(np.max(worst[np.searchsorted(times, term.times)])))
    return out


def feasible_mask(viol: Array, tol: float, name: str) -> NDArray[np.bool_]:
    """Candidates violated by at most ``tol``; if none, the least violated ones (≤ 2× the
    least violation), with a warning."""
    ok: NDArray[np.bool_] = viol <= tol
    if not ok.any():
        log.warning(
            "key-time scan: demonstration %r violates every candidate's constraints by more "
            "than %g (least: %g); keeping the least violated candidates",
            name,
            tol,
            float(viol.min()),
        )
        ok = viol <= 2.0 * float(viol.min())
    return ok


def constraint_superset(
    reference: MotionProblem, candidates: Sequence[Sequence[Term]]
) -> MotionProblem | None:
    """The superset of the candidates' constraint terms (``None`` without constraints)."""
    cons = [[t for t in terms if t.kind != "cost"] for terms in candidates]
    return superset_problem(reference, cons) if any(cons) else None
