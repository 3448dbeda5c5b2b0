"""Comparing analytic Jacobian rows with finite differences (shared by the public check
:func:`ikkt.check_jacobians` and :class:`~ikkt.features.CustomFeature`'s ``check=True``).

Each Jacobian row is compared as a whole: its largest entry error divided by the row's size
(its largest entry, analytic or numeric, but at least :data:`FLOOR` times the largest entry of
the whole term, so that rows that are zero up to rounding are not judged on their noise). A row
whose forward and backward differences disagree by more than :data:`KINK` of that size sits on a
kink (a ``max``, ``abs`` or a switching closest point): central differences there are no
reference, so the row is reported as non-smooth instead of being judged.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: default relative tolerance of a Jacobian row
TOL = 1e-4
#: default finite-difference step, relative to ``max(1, |x|)`` [rad or m]
STEP = 1e-6
#: a row whose one-sided differences differ by more than this fraction of its size is non-smooth
KINK = 0.1
#: a row's size is at least this fraction of its term's largest entry
FLOOR = 1e-3


@dataclass(frozen=True)
class RowErrors:
    """Per Jacobian row: the comparison with finite differences.

    Attributes:
        absolute: ``(R,)`` largest ``|J − J_fd|`` of each row.
        relative: ``(R,)`` ``absolute`` divided by the row's size.
        non_smooth: ``(R,)`` the one-sided differences disagree (a kink): not judged.
        column: ``(R,)`` the entry of the largest error in each row.
    """

    absolute: Array
    relative: Array
    non_smooth: NDArray[np.bool_]
    column: NDArray[np.intp]

    def failing(self, tol: float) -> NDArray[np.bool_]:
        """Rows off by more than ``tol`` (relative) that are smooth here."""
        return (self.relative > tol) & ~self.non_smooth


def compare_rows(analytic: Array, central: Array, forward: Array, backward: Array) -> RowErrors:
    """Compare ``(R, W)`` analytic Jacobian rows with central, forward and backward
    differences of the same shape (see the module docstring)."""
    size = np.abs(analytic).max(axis=1, initial=0.0)
    for fd in (central, forward, backward):
        size = np.maximum(size, np.abs(fd).max(axis=1, initial=0.0))
    denom = np.maximum(size, FLOOR * float(size.max(initial=0.0)))
    safe = np.where(denom > 0.0, denom, 1.0)
    diff = np.abs(analytic - central)
    absolute = diff.max(axis=1, initial=0.0)
    jump = np.abs(forward - backward).max(axis=1, initial=0.0)
    relative = np.where(denom > 0.0, absolute / safe, 0.0)
    non_smooth = (denom > 0.0) & (jump / safe > KINK)
    column = diff.argmax(axis=1) if diff.shape[1] else np.zeros(diff.shape[0], dtype=np.intp)
    return RowErrors(absolute, relative, non_smooth, column.astype(np.intp))


def window_differences(
    value: Callable[[Array], Array], window: Array, center: Array, step: float
) -> tuple[Array, Array, Array]:
    """Central, forward and backward differences of ``value`` over every entry of ``window``.

    Args:
        value: ``window → (dim,)``.
        window: ``(o + 1, n)`` the configurations.
        center: ``value(window)``.
        step: the step, relative to ``max(1, |entry|)``.

    Returns:
        three ``(dim, (o + 1)·n)`` arrays.
    """
    flat = window.reshape(-1)
    out = np.zeros((3, center.size, flat.size))
    for c in range(flat.size):
        w = flat.copy()
        w[c] = flat[c] + step * max(1.0, abs(flat[c]))
        plus, hp = value(w.reshape(window.shape)), w[c] - flat[c]
        w[c] = flat[c] - step * max(1.0, abs(flat[c]))
        minus, hm = value(w.reshape(window.shape)), flat[c] - w[c]
        out[0, :, c] = (plus - minus) / (hp + hm)
        out[1, :, c] = (plus - center) / hp
        out[2, :, c] = (center - minus) / hm
    return out[0], out[1], out[2]


def strided_differences(
    fn: Callable[[Array], Sequence[Array]],
    xe: Array,
    rows: Sequence[NDArray[np.intp]],
    stride: int,
    step: float,
    center: Sequence[Array],
) -> list[Array]:
    """Central, forward and backward differences of ``fn`` by every entry of the trajectory
    ``xe`` (``(K, n)``, the prefix included), for outputs that read a window of ``stride``
    configurations: configurations ``stride`` apart are perturbed together (never two in one
    window), so ``2·stride·n`` evaluations of ``fn`` give them all.

    Args:
        fn: ``x → `` per row set its ``(len(rows[i]), d_i)`` outputs at ``x``.
        xe: the configurations.
        rows: per row set the rows of ``xe`` its outputs are at (each reads that row and the
            ``stride − 1`` before it).
        stride: the window's length.
        step: the step, relative to ``max(1, |entry|)``.
        center: ``fn(xe)``.

    Returns:
        per row set ``(3, nt, d, stride, n)``: central, forward and backward differences by
        the window's configurations (oldest first) and joints.
    """
    k, n = stride - 1, xe.shape[1]
    out = [np.zeros((3, r.size, stride, n, c.shape[1])) for r, c in zip(rows, center, strict=True)]
    every = np.arange(xe.shape[0])
    h = step * np.maximum(1.0, np.abs(xe))
    for color in range(stride):
        sel = every[every % stride == color]  # rows `stride` apart: never in one window
        for q in range(n):
            xp, xm = xe.copy(), xe.copy()
            xp[sel, q] += h[sel, q]
            xm[sel, q] -= h[sel, q]
            hp, hm = xp[:, q] - xe[:, q], xe[:, q] - xm[:, q]
            plus, minus = fn(xp), fn(xm)
            for i, r in enumerate(rows):
                back = (r - color) % stride  # the perturbed row is r − back
                m, at, idx = r - back, k - back, np.arange(r.size)
                vp, v0, vm = plus[i], center[i], minus[i]
                out[i][0, idx, at, q] = (vp - vm) / (hp[m] + hm[m])[:, None]
                out[i][1, idx, at, q] = (vp - v0) / hp[m][:, None]
                out[i][2, idx, at, q] = (v0 - vm) / hm[m][:, None]
    return [o.transpose(0, 1, 4, 2, 3) for o in out]
