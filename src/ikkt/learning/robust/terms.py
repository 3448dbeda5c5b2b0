"""The θ-independent KKT data of one evaluation: constraint rows, their windows and Hessians,
and the per-parameter Hessians and costs (used by :func:`ikkt.learning.robust.demo.linearise`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ...problem import MotionProblem
from . import _adapter as ad
from .kkt import RowBlocks

if TYPE_CHECKING:
    from .demo import DemoData

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


def parameter_costs_of(p: int, terms: list[tuple[list[tuple[int, Array]], Array]]) -> Array:
    """``f_j = Σ_t A_tj·|φ_t|²`` over parameter ``j``'s cost rows (the cost is ``θ·f``) from
    the cost terms' ``(parameter columns, values)``."""
    out = np.zeros(p)
    for columns, value in terms:
        for j, w in columns:
            if np.all(w == w[0]):  # one weight for the term (no time basis)
                out[j] += w[0] * float(np.sum(value * value))
            else:
                out[j] += float(np.sum(w[:, None] * value * value))
    return out


def l1_violation(values: Array, inequality: BoolArray) -> Array:
    """Per row ``|h|`` of the equality rows and ``max(g, 0)`` of the inequality rows."""
    return np.where(inequality, np.maximum(values, 0.0), np.abs(values))


def merit_parts(problem: MotionProblem, ev: ad.Evaluation) -> tuple[Array, float]:
    """:func:`parameter_costs_of` and ``Σ|h| + Σ max(g, 0)`` of an evaluation's values (no
    Jacobians needed: a line-search trial), as :func:`~.demo.linearise` computes them."""
    names = problem.parameters
    costs = parameter_costs_of(
        len(names), [(ad.parameter_columns(te.term, names), te.value) for te in ev.terms]
    )
    cons = [te for te in ev.terms if te.term.kind != "cost"]
    if not cons:
        return costs, 0.0
    values = np.concatenate([te.value.ravel() for te in cons])
    ineq = np.concatenate([np.full(te.value.size, te.term.kind == "ineq") for te in cons])
    return costs, float(np.sum(l1_violation(values, ineq)))


@dataclass
class ConstraintTable:
    """Every constraint row in (term, step, row) order: value, kind, noise std (of the
    inequality rows: 0 for equalities, which are always working rows), indices."""

    values: Array
    inequality: BoolArray
    noise: Array
    term: IntArray
    step: IntArray
    row: IntArray


def constraint_table(
    problem: MotionProblem, blocks: list[ad.TermBlocks], demo: DemoData
) -> ConstraintTable:
    L = np.linalg.inv(demo.whiten)  # Σ = LLᵀ per configuration
    diag = np.diag(L).copy()
    diagonal = not np.any(L - np.diag(diag))  # per-joint σ: J·L is a column scaling
    n, first = problem.n, problem.prefix_len * problem.n
    vals, ineq, noise, term, step, row = [], [], [], [], [], []
    for i, b in enumerate(blocks):
        if b.kind == "cost":
            continue
        nt, dim = b.value.shape
        vals.append(b.value.ravel())
        ineq.append(np.full(nt * dim, b.kind == "ineq"))
        if b.kind == "eq":
            noise.append(np.zeros(nt * dim))
        else:
            jac = b.jac.reshape(nt, dim, b.order + 1, n)
            free = (b.col0[:, None] + n * np.arange(b.order + 1)[None, :]) >= first  # (nt, o+1)
            jl = jac * diag if diagonal else np.einsum("tdqj,jk->tdqk", jac, L)
            jl = jl * free[:, None, :, None]
            noise.append(np.sqrt(np.sum(jl * jl, axis=(2, 3))).ravel())
        term.append(np.full(nt * dim, i))
        step.append(np.repeat(np.arange(nt), dim))  # row-major (step, row) pairs
        row.append(np.tile(np.arange(dim), nt))
    if not vals:
        e = np.zeros(0, dtype=np.intp)
        return ConstraintTable(np.zeros(0), np.zeros(0, dtype=bool), np.zeros(0), e, e, e)
    cat = np.concatenate
    return ConstraintTable(
        cat(vals), cat(ineq), cat(noise), cat(term).astype(np.intp), cat(step), cat(row)
    )


def row_blocks(
    problem: MotionProblem,
    blocks: list[ad.TermBlocks],
    term: IntArray,
    step: IntArray,
    row: IntArray,
) -> RowBlocks:
    """The selected constraint rows as :class:`RowBlocks` over the free variables."""
    W = problem.bandwidth + 1
    first = problem.prefix_len * problem.n
    a = term.size
    vals = np.zeros((a, W))
    cols = np.zeros((a, W), dtype=np.intp)
    for i in np.unique(term):
        sel = np.flatnonzero(term == i)
        b = blocks[i]
        w = b.jac.shape[2]
        c = b.col0[step[sel]][:, None] + np.arange(w)[None, :] - first
        v = b.jac[step[sel], row[sel]]
        ok = c >= 0
        vals[sel, :w] = np.where(ok, v, 0.0)
        cols[sel, :w] = np.where(ok, c, 0)
    return RowBlocks(vals, cols, problem.N)


def constraint_hessians(
    problem: MotionProblem,
    blocks: list[ad.TermBlocks],
    curv: Mapping[int, Array],
    term: IntArray,
    step: IntArray,
    row: IntArray,
) -> tuple[IntArray, Array, IntArray]:
    """The candidate constraint rows' Hessians as (flat band index, value, candidate position)."""
    size = problem.extended_size
    flat, vals, pos_all = [], [], []
    for i, h in curv.items():
        if blocks[i].kind == "cost":
            continue
        pos = np.flatnonzero(term == i)
        if not pos.size:
            continue
        st_, rw = step[pos], row[pos]
        hsel = h[st_, rw]  # (a_i, W, W)
        idx, a, b = ad.band_flat_indices(blocks[i].col0[st_], hsel.shape[1], size)
        v = hsel[:, a, b]
        keep = v != 0.0
        flat.append(idx[keep])
        vals.append(v[keep])
        pos_all.append(np.broadcast_to(pos[:, None], v.shape)[keep])
    if not flat:
        return np.zeros(0, dtype=np.intp), np.zeros(0), np.zeros(0, dtype=np.intp)
    return np.concatenate(flat), np.concatenate(vals), np.concatenate(pos_all)


def parameter_hessians(
    problem: MotionProblem,
    blocks: list[ad.TermBlocks],
    curv: Mapping[int, Array],
    only_linear: bool,
) -> Array:
    """``H_j = ∂H/∂θ_j``: ``Σ_t 2A_tj·(JᵀJ + φ∇²φ)_t`` of parameter ``j``'s cost rows, banded
    (``A_tj`` the term's weight, times ``b_j(t)`` with a time basis).

    ``only_linear``: the affine terms only (their part never changes, so it is computed once);
    else the other terms only. Returns a view (strided: the caller's sum makes the array).
    """
    p = len(problem.parameters)
    size = problem.extended_size
    b1 = problem.bandwidth + 1
    linear = ad.is_linear(problem)
    flat, weights = [], []  # every parameter's entries, summed by one bincount
    for i, b in enumerate(blocks):
        if b.kind != "cost" or linear[i] != only_linear:
            continue
        jtj = np.matmul(b.jac.transpose(0, 2, 1), b.jac)  # (nt, W, W)
        idx, ta, tb = ad.band_flat_indices(b.col0, jtj.shape[1], size)
        for j, w in b.columns:
            w2 = 2.0 * w
            g = w2[:, None, None] * jtj
            if i in curv:
                g = g + np.einsum("tr,trab->tab", w2[:, None] * b.value, curv[i])
            flat.append(idx.ravel() + j * b1 * size)
            weights.append(g[:, ta, tb].ravel())
    first = problem.prefix_len * problem.n
    if not flat:
        return np.zeros((p, b1, size - first))
    sums = np.bincount(np.concatenate(flat), np.concatenate(weights), minlength=p * b1 * size)
    out: Array = np.asarray(sums, dtype=np.float64).reshape(p, b1, size)  # float: no copy
    return out[:, :, first:]
