"""Evaluation: every term of a problem at one trajectory — the one owner of the KKT quantities.

An :class:`Evaluation` is what :meth:`ikkt.MotionProblem.evaluate` returns. It holds the values
and the block-banded Jacobians of every term and derives from them everything the solver, the
learner and the reports need, always over the free variables ``x_1..x_T`` (``N = T·n``
columns; the prefix is fixed):

* values and sparse Jacobians per kind (:meth:`values`, :meth:`jacobian`);
* the cost ``Σ w φ²`` and its per-term parts for a θ (:meth:`cost`, :meth:`cost_terms`);
* constraint violations per term (:meth:`violations`, :meth:`constraint_report`);
* the active constraint rows for a tolerance, sorted by time (:meth:`active_rows`);
* ``M = Jᵀ diag(Φ) A`` with ``∇f = 2Mθ`` (:meth:`cost_gradient_matrix`), the cost gradient
  (:meth:`cost_gradient`) and the Lagrangian gradient ``∇f + Σ J_cᵀλ``
  (:meth:`lagrangian_gradient`) with its relative size (:meth:`stationarity`);
* ``Σ J_tᵀ diag(w_t) J_t`` in banded storage (:meth:`gauss_newton_matrix`) and ``Σ J_tᵀ r_t``
  (:meth:`transpose_product`), the building blocks of Gauss–Newton.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .errors import IkktError, InvalidInputError
from .linalg.banded import BlockRows
from .linalg.sparse_rows import SparseRows

if TYPE_CHECKING:
    from .features.base import Context
    from .problem import Kind, MotionProblem, Term

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
Theta = ArrayLike | Mapping[str, float] | None


@dataclass(frozen=True)
class TermEvaluation:
    """Values and window Jacobians of one term at one trajectory.

    Attributes:
        term: the term.
        value: ``(nt, dim)`` feature values at the term's time steps.
        jacobian_blocks: the Jacobian rows in block form (``None`` in a values-only
            evaluation); columns index the extended variable vector ``[prefix; x_1; …; x_T]``
            flattened.
        jacobian_steps: ``None`` when ``jacobian_blocks`` holds every time step; else the
            indices of the time steps it holds, its other blocks zero (the solver's
            completion of an accepted point, :meth:`Evaluation.complete` with ``steps``).
    """

    term: Term
    value: Array
    jacobian_blocks: BlockRows | None = None
    jacobian_steps: IntArray | None = None

    @property
    def blocks(self) -> BlockRows:
        """The Jacobian rows in block form.

        Raises:
            IkktError: the evaluation was made without Jacobians, or with those of some time
                steps only.
        """
        if self.jacobian_blocks is None or self.jacobian_steps is not None:
            how = "without Jacobians (evaluate(..., jacobians=False))"
            if self.jacobian_blocks is not None:
                how = "with the Jacobians of some time steps only (complete(steps=...))"
            raise IkktError(
                f"term {self.term.name!r} was evaluated {how}; call Evaluation.complete() first"
            )
        return self.jacobian_blocks

    @property
    def weighted_blocks(self) -> BlockRows:
        """The Jacobian blocks for products with row weights that vanish outside
        :attr:`jacobian_steps` (the zero blocks there are then exact); all blocks when the
        evaluation has them all.

        Raises:
            IkktError: the evaluation was made without Jacobians.
        """
        if self.jacobian_blocks is None:
            return self.blocks  # raises
        return self.jacobian_blocks


@dataclass(frozen=True, init=False)
class ActiveSet:
    """Active constraint rows at an evaluation, sorted by time (so ``J_c J_cᵀ`` is banded).

    Active: every equality row, and every inequality row with ``g ≥ −tol``.

    Attributes:
        jacobian: ``(a, N)`` sparse Jacobian of the active rows w.r.t. ``x_{1:T}`` (made on
            first use from :attr:`sparse_rows`, the same rows as CSR arrays).
        term: ``(a,)`` index of each row's term in ``problem.terms``.
        step: ``(a,)`` index into that term's time steps.
        row: ``(a,)`` feature row (0..dim-1).
        inequality: ``(a,)`` True for inequality rows.
        values: ``(a,)`` constraint values ``h`` or ``g`` of the rows.
    """

    sparse_rows: SparseRows
    term: IntArray
    step: IntArray
    row: IntArray
    inequality: NDArray[np.bool_]
    values: Array

    def __init__(
        self,
        jacobian: sp.csr_matrix | SparseRows,
        term: IntArray,
        step: IntArray,
        row: IntArray,
        inequality: NDArray[np.bool_],
        values: Array,
    ) -> None:
        rows = (
            jacobian
            if isinstance(jacobian, SparseRows)
            else SparseRows.from_csr(
                jacobian if isinstance(jacobian, sp.csr_matrix) else sp.csr_matrix(jacobian)
            )
        )
        for name, value in zip(
            ("sparse_rows", "term", "step", "row", "inequality", "values"),
            (rows, term, step, row, inequality, values),
            strict=True,
        ):
            object.__setattr__(self, name, value)

    @property
    def jacobian(self) -> sp.csr_matrix:
        """``(a, N)`` sparse Jacobian of the active rows w.r.t. ``x_{1:T}``."""
        return self.sparse_rows.csr

    @property
    def size(self) -> int:
        """Number of active rows ``a``."""
        return int(self.term.size)

    def subset(self, mask: NDArray[np.bool_]) -> ActiveSet:
        """The rows where ``mask`` is True, in the same order."""
        idx = np.flatnonzero(mask)
        return ActiveSet(
            self.sparse_rows.take(idx),
            self.term[idx],
            self.step[idx],
            self.row[idx],
            self.inequality[idx],
            self.values[idx],
        )


def by_constraint_term(
    problem: MotionProblem, term: IntArray, step: IntArray, row: IntArray, values: NDArray
) -> dict[str, NDArray]:
    """Row values scattered to per constraint term ``(nt, dim)`` arrays (0 / False elsewhere).

    ``term`` indexes ``problem.terms``, ``step`` the term's time steps, ``row`` the feature
    row (as :class:`ActiveSet` gives them); the arrays are views of one flat array of
    ``values``' dtype, filled by one assignment."""
    terms = problem.terms
    offsets, dims = [0] * len(terms), [1] * len(terms)  # per term (cost terms: unused)
    shapes: list[tuple[int, tuple[int, int]]] = []
    total = 0
    for i, t in enumerate(terms):
        if t.kind != "cost":
            shape = (int(t.times.size), int(t.feature.dim))
            offsets[i], dims[i] = total, shape[1]
            shapes.append((i, shape))
            total += shape[0] * shape[1]
    flat = np.zeros(total, dtype=values.dtype)
    if term.size:
        at = np.array(offsets, dtype=np.intp)[term] + step * np.array(dims, dtype=np.intp)[term]
        flat[at + row] = values
    return {
        terms[i].name: flat[offsets[i] : offsets[i] + shape[0] * shape[1]].reshape(shape)
        for i, shape in shapes
    }


@dataclass(frozen=True)
class TermViolation:
    """The largest violation of one constraint term.

    Attributes:
        term: term name.
        kind: ``"eq"`` (violation ``|h|``) or ``"ineq"`` (violation ``max(g, 0)``).
        max_violation: largest violation over the term's rows [the feature's unit].
        time: time step ``t`` (1..T) of the largest violation.
        row: feature row (0..dim-1) of the largest violation.
        active_rows: inequality rows with ``g ≥ −active_tol`` (equalities: all rows).
    """

    term: str
    kind: str
    max_violation: float
    time: int
    row: int
    active_rows: int


@dataclass(frozen=True)
class Stationarity:
    """Size of the Lagrangian gradient ``∇f + Σ J_cᵀλ`` at an evaluation.

    Attributes:
        residual: ``‖∇ₓL‖∞``.
        relative: ``residual`` divided by the largest of ``‖∇f‖∞`` and the per-term gradients
            (``‖2J_tᵀW_tφ_t‖∞`` of each cost term, ``‖J_tᵀλ_t‖∞`` of each constraint term), so it
            stays meaningful both when constraints balance the cost gradient and when cost terms
            balance each other. Without a cost gradient (``‖∇f‖∞ = 0``: no cost terms, θ = 0,
            or ``x`` at the cost's minimum) the exact multipliers are zero and ``relative`` is
            the absolute ``residual`` (``absolute`` is True).
        cost_gradient: ``‖∇f‖∞``.
        scale: the denominator of ``relative`` (1 when ``absolute``).
        absolute: True when there is no cost gradient to compare with.
    """

    residual: float
    relative: float
    cost_gradient: float
    scale: float
    absolute: bool = False


@dataclass(frozen=True)
class Evaluation:
    """All terms of a problem evaluated at one trajectory ``x_{1:T}`` and environment ``y``.

    Attributes:
        problem: the problem.
        x: ``(T, n)`` the configurations ``x_1..x_T``.
        prefix: ``(k, n)`` the fixed configurations before ``x_1`` used.
        env: the environment values by name.
        terms: one :class:`TermEvaluation` per term, in the problem's order.
        context: the evaluation context (extended trajectory and kinematics), kept so that a
            values-only evaluation can be completed without recomputing the kinematics.
    """

    problem: MotionProblem
    x: Array
    prefix: Array
    env: dict[str, Array]
    terms: list[TermEvaluation]
    context: Context | None = field(default=None, repr=False, compare=False)

    @property
    def has_jacobians(self) -> bool:
        """True when every term's Jacobian is present at every time step."""
        return all(
            te.jacobian_blocks is not None and te.jacobian_steps is None for te in self.terms
        )

    def complete(self, steps: Sequence[IntArray | None] | None = None) -> Evaluation:
        """This evaluation with the Jacobians (itself when it has them already).

        The values and the kinematics already computed are reused: completing a values-only
        evaluation costs the Jacobians only.

        Args:
            steps: per term, the time steps (indices into the term's times) whose Jacobian
                rows are needed, or ``None`` for all: the other blocks are left zero and
                :attr:`TermEvaluation.jacobian_steps` says so (the solver's accepted points,
                whose weights vanish on inactive inequality rows). Default: all of every term.
        """
        if self.has_jacobians:
            return self
        pb = self.problem
        ctx = self.context
        if ctx is None:
            return pb.evaluate(self.x, self.env, env_checked=True, prefix=self.prefix)
        done = [
            te if te.jacobian_blocks is not None and te.jacobian_steps is None else None
            for te in self.terms
        ]
        values = [te.value for te in self.terms]
        terms = pb.layout().term_evaluations(pb.terms, ctx, True, values, steps, done)
        return Evaluation(pb, self.x, self.prefix, self.env, terms, context=ctx)

    # ------------------------------------------------------------------ values and Jacobians
    def of_kind(self, kind: Kind) -> list[TermEvaluation]:
        """The evaluations of the terms of one kind, in the problem's order."""
        return [te for te in self.terms if te.term.kind == kind]

    def term(self, name: str) -> TermEvaluation:
        """The evaluation of the term called ``name``."""
        for te in self.terms:
            if te.term.name == name:
                return te
        raise InvalidInputError(f"no term {name!r}; terms: {', '.join(self.problem.term_names)}")

    def values(self, kind: Kind) -> Array:
        """Stacked values of all rows of ``kind`` (term order, then time, then dim)."""
        parts = [te.value.ravel() for te in self.of_kind(kind)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def jacobian(self, kind: Kind) -> sp.csr_matrix:
        """Sparse ``(rows, N)`` Jacobian of all rows of ``kind`` w.r.t. the free ``x_{1:T}``."""
        pb = self.problem
        mats = [te.blocks.to_sparse(pb.extended_size, pb.first_free) for te in self.of_kind(kind)]
        if not mats:
            return sp.csr_matrix((0, pb.N))
        return sp.vstack(mats, format="csr")

    def transpose_product(self, residuals: Sequence[Array | None]) -> Array:
        """``Σ_t J_tᵀ r_t`` over the free variables, ``(N,)``.

        Args:
            residuals: one ``(nt, dim)`` array per term in the problem's order (``None``: skip).
        """
        pb = self.problem
        g = np.zeros(pb.extended_size)
        for te, r in zip(self.terms, residuals, strict=True):
            if r is not None:
                g += te.blocks.rmatvec(r, pb.extended_size)
        return g[pb.first_free :]

    def gauss_newton_matrix(self, weights: Sequence[Array]) -> Array:
        """``Σ_t J_tᵀ diag(w_t) J_t`` over the free variables in lower banded storage.

        Args:
            weights: one ``(nt, dim)`` array of row weights per term, in the problem's order.

        Returns:
            ``(b + 1, N)`` with ``ab[i − j, j] = H[i, j]`` (LAPACK lower banded storage).
        """
        pb = self.problem
        ab = pb.layout().accumulator.assemble([te.blocks for te in self.terms], weights)
        return ab[:, pb.first_free :]

    # ------------------------------------------------------------------ cost
    def cost_terms(self, theta: Theta = None) -> dict[str, float]:
        """Cost ``Σ w φ²`` of each cost term for θ (default all ones)."""
        w = self.problem.cost_weights(theta)
        return {
            te.term.name: float(np.sum(wt * te.value**2))
            for te, wt in zip(self.of_kind("cost"), w, strict=True)
        }

    def cost(self, theta: Theta = None) -> float:
        """Total cost ``Σ w φ²`` for θ (default all ones)."""
        w = self.problem.weights(theta)
        phi = self.values("cost")
        return float(np.dot(w, phi * phi))

    def cost_gradient_matrix(self) -> Array:
        """``M = Jᵀ diag(Φ) A`` (``(N, p)``): ``∇f = 2Mθ``; column j is ``Jᵀ(Φ ∘ A[:, j])``."""
        pb = self.problem
        names = pb.parameters
        M = np.zeros((pb.N, len(names)))
        for te in self.of_kind("cost"):
            for pname, weighted in te.term.weighted_values(te.value):  # per (basis) param
                col = te.blocks.rmatvec(weighted, pb.extended_size)
                M[:, names.index(pname)] += col[pb.first_free :]
        return M

    def cost_gradient(self, theta: Theta = None) -> Array:
        """``∇f = 2 Jᵀ diag(w) Φ`` over the free variables, ``(N,)``."""
        return self._gradients(self.problem.theta_vector(theta), {}, costs_only=True)[0]

    # ------------------------------------------------------------------ constraints
    def violations(self) -> dict[str, float]:
        """Largest violation per constraint term: ``max |h|`` or ``max(max g, 0)``."""
        per: dict[str, float] = {}
        for te in self.terms:
            if te.term.kind == "eq":
                per[te.term.name] = float(np.abs(te.value).max())
            elif te.term.kind == "ineq":
                per[te.term.name] = float(max(np.max(te.value), 0.0))
        return per

    def max_violation(self) -> float:
        """Largest violation over all constraint rows (0 without constraints)."""
        return max(self.violations().values(), default=0.0)

    def constraint_report(self, active_tol: float = 1e-4) -> list[TermViolation]:
        """Per constraint term: the largest violation, where it is, and the active rows."""
        out = []
        for te in self.terms:
            kind = te.term.kind
            if kind == "cost":
                continue
            v = te.value
            viol = np.abs(v) if kind == "eq" else np.maximum(v, 0.0)
            i, r = divmod(int(viol.argmax()), viol.shape[1])
            active = v.size if kind == "eq" else int(np.count_nonzero(v >= -active_tol))
            out.append(
                TermViolation(
                    te.term.name, kind, float(viol[i, r]), int(te.term.times[i]), int(r), active
                )
            )
        return out

    def active_rows(self, tol: float) -> ActiveSet:
        """The active rows (equalities; inequalities with ``g ≥ −tol``), sorted by time."""
        pb = self.problem
        parts = []
        for i, te in enumerate(self.terms):  # the problem's order: i indexes problem.terms
            kind = te.term.kind
            if kind == "cost":
                continue
            step, row = np.nonzero(
                np.ones(te.value.shape, bool) if kind == "eq" else te.value >= -tol
            )
            if step.size:
                parts.append((i, te, step, row))
        a = sum(step.size for _, _, step, _ in parts)
        if a == 0:
            e = np.zeros(0, dtype=np.intp)
            return ActiveSet(sp.csr_matrix((0, pb.N)), e, e, e, np.zeros(0, bool), np.zeros(0))
        # every active row's block, zero-padded to the widest, with its columns and keys
        width = max(te.blocks.width for _, te, _, _ in parts)
        jac = np.zeros((a, width))
        cols = np.zeros((a, width), dtype=np.intp)
        where = np.empty((3, a), dtype=np.intp)  # time, step, row
        term = np.empty(a, dtype=np.intp)
        ineq = np.empty(a, dtype=bool)
        values = np.empty(a)
        off = 0
        for i, te, step, row in parts:
            rows, w = slice(off, off + step.size), te.blocks.width
            jac[rows, :w] = te.blocks.jac[step, row]
            cols[rows, :w] = te.blocks.columns()[step]
            where[0, rows], where[1, rows], where[2, rows] = te.term.times[step], step, row
            term[rows] = i
            ineq[rows] = te.term.kind == "ineq"
            values[rows] = te.value[step, row]
            off += step.size
        order = np.lexsort((where[2], term, where[0]))  # by time, term, row
        jac, where = jac.take(order, axis=0), where.take(order, axis=1)
        cols = cols.take(order, axis=0) - pb.first_free
        keep = (cols >= 0) & (jac != 0.0)  # row-major: each row's columns stay sorted
        jc = SparseRows.from_counts(jac[keep], cols[keep], np.count_nonzero(keep, axis=1), pb.N)
        return ActiveSet(
            jc, term.take(order), where[1], where[2], ineq.take(order), values.take(order)
        )

    # ------------------------------------------------------------------ Lagrangian
    def lagrangian_gradient(self, theta: Theta, multipliers: Mapping[str, ArrayLike]) -> Array:
        """``∇ₓL = ∇f + Σ_c J_cᵀλ_c`` over the free variables, ``(N,)``.

        Args:
            theta: cost parameters.
            multipliers: ``(nt, dim)`` multipliers per constraint term name; terms not given
                count as 0.
        """
        theta_vec = self.problem.theta_vector(theta)
        gf, gc, _ = self._gradients(theta_vec, multipliers)
        return gf + gc

    def stationarity(self, theta: Theta, multipliers: Mapping[str, ArrayLike]) -> Stationarity:
        """``‖∇ₓL‖∞`` and its relative size (see :class:`Stationarity`).

        Args:
            theta: cost parameters.
            multipliers: ``(nt, dim)`` multipliers per constraint term name (as
                :attr:`ikkt.Solution.multipliers`); terms not given count as 0.

        Raises:
            InvalidInputError: ``multipliers`` is not a mapping, names a term that is not a
                constraint term of the problem, or holds an array of another size.
        """
        theta_vec = self.problem.theta_vector(theta)
        gf, gc, largest = self._gradients(theta_vec, multipliers)
        kkt = float(np.abs(gf + gc).max(initial=0.0))
        gfn = float(np.abs(gf).max(initial=0.0))
        if gfn == 0.0:
            # no cost gradient (no cost, θ = 0, or x at the cost's minimum): the exact
            # multipliers are 0, so the residual itself is the measure
            return Stationarity(kkt, kkt, gfn, 1.0, absolute=True)
        denom = max(largest, gfn)
        return Stationarity(kkt, kkt / denom, gfn, denom)

    def _gradients(
        self,
        theta_vec: Array,
        multipliers: Mapping[str, ArrayLike],
        costs_only: bool = False,
    ) -> tuple[Array, Array, float]:
        """Cost gradient, constraint part ``Σ J_cᵀλ`` and the largest per-term gradient."""
        pb = self.problem
        if not costs_only:
            check_multiplier_names(pb, multipliers)
        size, first = pb.extended_size, pb.first_free
        gf = np.zeros(size)
        gc = np.zeros(size)
        largest = 0.0
        weights = iter(pb.cost_weights(theta_vec))
        for te in self.terms:
            t = te.term
            if t.kind == "cost":
                gt = te.blocks.rmatvec(2.0 * next(weights) * te.value, size)
                gf += gt
            elif costs_only or t.name not in multipliers:
                continue
            else:
                lam = _multiplier_values(t.name, multipliers[t.name], te.value.shape)
                gt = te.blocks.rmatvec(lam, size)
                gc += gt
            largest = max(
                largest, float(np.maximum.reduce(np.abs(gt[first:]), axis=None, initial=0.0))
            )
        return gf[first:], gc[first:], largest


def check_multiplier_names(problem: MotionProblem, multipliers: object) -> Mapping[str, object]:
    """``multipliers`` as :func:`ikkt.optimize` and :meth:`Evaluation.stationarity` take them:
    a mapping from constraint term names to ``(nt, dim)`` multipliers (``None``: none).

    Raises:
        InvalidInputError: not a mapping, or a name that is not a constraint term of the
            problem (a misspelled name would otherwise count as 0 without a word).
    """
    if multipliers is None:
        return {}
    if not isinstance(multipliers, Mapping):
        raise InvalidInputError(
            "multipliers must map constraint term names to (nt, dim) arrays (as "
            f"Solution.multipliers), got {type(multipliers).__name__}"
        )
    for name in multipliers:
        term = next((t for t in problem.terms if t.name == name), None)
        if term is None or term.kind == "cost":
            names = [t.name for t in problem.terms if t.kind != "cost"]
            raise InvalidInputError(
                f"multipliers given for {name!r}, which is not a constraint term of the problem; "
                f"its constraint terms are {names}"
            )
    return multipliers


def _multiplier_values(name: str, value: object, shape: tuple[int, ...]) -> Array:
    """One term's multipliers as an array of ``shape`` (NaN passes: the solver reports it)."""
    try:
        lam = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"multipliers[{name!r}] must be numeric, got {type(value).__name__}"
        ) from None
    if lam.size != int(np.prod(shape)):
        raise InvalidInputError(f"multipliers[{name!r}] must have shape {shape}, got {lam.shape}")
    return lam.reshape(shape)
