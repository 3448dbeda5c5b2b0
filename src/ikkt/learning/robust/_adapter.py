"""ADAPTER: the only place where robust learning touches ikkt internals.

Robust learning (:mod:`ikkt.learning.robust`) needs per-term values and Jacobian blocks of an
:class:`ikkt.evaluation.Evaluation`, its cost-gradient matrix ``M``, the banded storage
pattern (:mod:`ikkt.linalg.banded`), the redundancy test of active rows
(:class:`ikkt.learning.kkt.ConstraintProjector`) and the exact simplex QP
(:func:`ikkt.learning.qp.simplex_qp`). Everything is delegated to those owners; nothing here
re-derives them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...evaluation import Evaluation
from ...features.base import Context, checked_curvature
from ...features.frame import FrameLinearVelocity
from ...layout import evaluation_context
from ...linalg.banded import (
    band_indices,
    cholesky_banded_or_none,
    independent_rows_banded,
    lower_triangle,
)
from ...problem import MotionProblem, Term
from ..qp import simplex_qp

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

__all__ = [
    "Evaluation",
    "TermBlocks",
    "band_flat_indices",
    "evaluate",
    "gradient_matrix",
    "independent_rows",
    "is_linear",
    "parameter_columns",
    "row_curvatures",
    "separable_in_time",
    "simplex_least_squares",
    "term_blocks",
    "term_jacobians",
]


@dataclass
class TermBlocks:
    """Values and Jacobian blocks of one term (see :class:`ikkt.linalg.banded.BlockRows`).

    Attributes:
        kind: ``"cost"``, ``"eq"`` or ``"ineq"``.
        name: term name.
        columns: per cost parameter of the term (one, or one per time-basis function): its
            index in ``problem.parameters`` and the ``(nt,)`` A entry of its rows at each step
            (``Term.param_columns``); empty for constraints.
        order: the feature's order ``o``.
        value: ``(nt, dim)`` values.
        jac: ``(nt, dim, W)`` Jacobian blocks, ``W = (o+1)·n``.
        col0: ``(nt,)`` first column of each block in the extended variable vector.
    """

    kind: str
    name: str
    columns: list[tuple[int, Array]]
    order: int
    value: Array
    jac: Array
    col0: IntArray


def evaluate(
    problem: MotionProblem,
    x: Array,
    env: Mapping[str, Array],
    prefix: Array,
    jacobians: bool = True,
) -> Evaluation:
    """All terms at ``x`` (``(T, n)``) with a validated environment and prefix (values only
    without ``jacobians``: :meth:`Evaluation.complete` adds them)."""
    return problem.evaluate(x, env, env_checked=True, prefix=prefix, jacobians=jacobians)


def term_blocks(problem: MotionProblem, ev: Evaluation) -> list[TermBlocks]:
    """The evaluation's terms as :class:`TermBlocks`, in ``problem.terms`` order."""
    names = problem.parameters
    out = []
    for te in ev.terms:
        t = te.term
        out.append(
            TermBlocks(
                kind=t.kind,
                name=t.name,
                columns=parameter_columns(t, names),
                order=int(t.feature.order),
                value=te.value,
                jac=te.blocks.jac,
                col0=te.blocks.col0,
            )
        )
    return out


def parameter_columns(term: Term, names: Sequence[str]) -> list[tuple[int, Array]]:
    """A cost term's ``(parameter index, per-step weight)`` columns (``[]`` for constraints)."""
    if term.kind != "cost":
        return []
    return [(names.index(nm), np.asarray(w, dtype=float)) for nm, w in term.param_columns()]


def row_curvatures(problem: MotionProblem, i: int, ctx: Context) -> Array | None:
    """``(nt, dim, W, W)`` Hessians of every row of term ``i`` from its feature's analytic
    :meth:`~ikkt.features.Feature.curvature`, or ``None`` when the feature does not provide
    it. One call: every step's row repeated ``dim`` times, with unit weights on component
    ``r`` in its ``r``-th copy (curvature is row-wise, so this equals ``dim`` calls)."""
    f = problem.terms[i].feature
    rows = problem.layout().rows[i]
    w = np.tile(np.eye(f.dim), (rows.size, 1))
    h = checked_curvature(f, ctx, np.repeat(rows, f.dim), w)
    if h is None:
        return None
    return h.reshape(rows.size, f.dim, *h.shape[1:])


def term_jacobians(
    problem: MotionProblem,
    terms: list[int],
    x: Array,
    env: Mapping[str, Array],
    prefix: Array,
) -> dict[int, Array]:
    """``(nt, dim, W)`` Jacobian blocks of the terms ``terms`` only, at ``x`` (``(T, n)``):
    the partial evaluation of finite differences (no other term, no checks; the point is a
    small perturbation of an evaluated one)."""
    lay = problem.layout()
    ctx = evaluation_context(problem, lay, problem.extended(x, prefix), env)
    out = {}
    for i in terms:
        f, rows = problem.terms[i].feature, lay.rows[i]
        _, jac = f.compute(ctx, rows)
        out[i] = jac.reshape(rows.size, f.dim, -1)
    return out


def is_linear(problem: MotionProblem) -> list[bool]:
    """Per term: True when its feature is affine in ``x`` (``Feature.linear``: zero curvature)."""
    return [bool(t.feature.linear) for t in problem.terms]


def separable_in_time(problem: MotionProblem) -> bool:
    """True when every nonlinear term of order > 0 is a finite difference of frame positions
    (``FrameLinearVelocity``): its Hessian is block diagonal in time, so its row Hessians need
    ``n`` evaluations instead of ``(order + 1)·n``."""
    linear = is_linear(problem)
    return all(
        lin or t.feature.order == 0 or isinstance(t.feature, FrameLinearVelocity)
        for t, lin in zip(problem.terms, linear, strict=True)
    )


def gradient_matrix(problem: MotionProblem, ev: Evaluation) -> Array:
    """``M = Jᵀ diag(Φ) A`` (``(N, p)``): ``∇f = 2Mθ`` (:meth:`Evaluation.cost_gradient_matrix`)."""
    return ev.cost_gradient_matrix()


def independent_rows(gram: Array, rank_tol: float = 1e-10) -> NDArray[np.bool_]:
    """Mask of the rows kept by the redundancy test of active rows, given their Gram matrix
    ``J_c J_cᵀ`` in lower banded storage: the rank-revealing banded Cholesky of
    :class:`~ikkt.learning.kkt.ConstraintProjector` (all rows when it needs no pivot skipped)."""
    if cholesky_banded_or_none(gram, rank_tol) is not None:
        return np.ones(gram.shape[1], dtype=bool)
    return independent_rows_banded(gram, rank_tol)


def band_flat_indices(col0: IntArray, width: int, size: int) -> tuple[IntArray, IntArray, IntArray]:
    """Flat indices into ``(b+1, size)`` lower banded storage of ``width×width`` blocks at
    ``col0`` (``(nt, width(width+1)/2)``), and the block-local lower-triangle indices."""
    a, b = lower_triangle(width)
    return band_indices(col0, width, size), a, b


def simplex_least_squares(R: Array) -> Array:
    """``argmin ‖Rθ‖²`` over ``θ ≥ 0, Σθ = 1`` (exact active set, :func:`simplex_qp`)."""
    return simplex_qp(R)
