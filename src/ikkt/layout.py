"""The cached structure of a :class:`~ikkt.MotionProblem` and the evaluation of its terms.

:class:`Layout` is built once per problem (and rebuilt when a term is added): the rows and
column offsets of every term, the frames the features read, the banded accumulator of the
Gauss–Newton matrix, the parameter matrix ``A``, and the constant Jacobians of linear
features. :meth:`Layout.term_evaluations` evaluates every term at one trajectory — values
only, or values and Jacobians.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from . import speedups
from .errors import InvalidInputError
from .evaluation import TermEvaluation
from .features.base import Context, Feature
from .linalg.banded import BandedAccumulator, BlockRows
from .robot import FrameKinematics, Robot
from .robot.trajectory import TrajectoryKinematics

if TYPE_CHECKING:
    from .problem import MotionProblem, Term

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]


class Layout:
    """Cached structure of a problem: rows of each term, column offsets, banded patterns.

    Attributes:
        rows: per term, ``(nt,)`` rows of its time steps in the extended trajectory.
        col0: per term, ``(nt,)`` first column of each window in the extended vector.
        frames: the frames any feature reads; ``frame_ids`` their indices.
        accumulator: the banded accumulator of ``Σ Jᵀ W J``.
        A: ``(m, p)`` sparse parameter matrix of the cost rows (``w = A θ``).
    """

    def __init__(self, pb: MotionProblem) -> None:
        k, n = pb.order, pb.n
        self.rows: list[IntArray] = []
        self.col0: list[IntArray] = []
        #: per term, ``(nt, W)`` the columns of its Jacobian blocks (:attr:`BlockRows.window`)
        self.windows: list[IntArray] = []
        frames: list[str] = []
        for term in pb.terms:
            r = term.times + k - 1  # row of x_t in the extended trajectory
            self.rows.append(r)
            self.col0.append(((r - term.feature.order) * n).astype(np.intp))
            width = (term.feature.order + 1) * n
            self.windows.append(self.col0[-1][:, None] + np.arange(width, dtype=np.intp))
            for fr in term.feature.frames():
                if fr not in frames:
                    frames.append(fr)
        self.frames = tuple(frames)
        self.frame_ids = [pb.robot.frame_id(f) for f in frames]
        self.accumulator = BandedAccumulator(
            [(c, (t.feature.order + 1) * n) for c, t in zip(self.col0, pb.terms, strict=True)],
            pb.extended_size,
            pb.bandwidth,
        )
        self.A = _parameter_matrix(pb)
        #: the problem's environment specification, once computed (``MotionProblem.env_spec``)
        self.env_spec: dict[str, tuple[int, ...]] | None = None
        self._constant: dict[int, tuple[tuple[object, ...], BlockRows]] = {}

    def kinematics(self, robot: Robot, xe: Array) -> FrameKinematics | TrajectoryKinematics | None:
        """The kinematics of the declared frames at every row of ``xe`` (lazy when the
        ``lean_kinematics`` speed-up is on)."""
        if not self.frames:
            return None
        if speedups.current().lean_kinematics:
            return robot.trajectory_kinematics(xe, self.frame_ids, self.frames)
        return robot.compute_kinematics(xe, self.frame_ids, self.frames)

    def term_evaluations(
        self,
        terms: Sequence[Term],
        ctx: Context,
        jacobians: bool,
        values: Sequence[Array] | None = None,
        steps: Sequence[IntArray | None] | None = None,
        done: Sequence[TermEvaluation | None] | None = None,
    ) -> list[TermEvaluation]:
        """Every term's values (and, with ``jacobians``, its block Jacobian) in ``ctx``.

        Args:
            terms: the problem's terms.
            ctx: the evaluation context.
            jacobians: also compute the Jacobians.
            values: the values, when already known (completing a values-only evaluation).
            steps: with ``values``, per term the time steps whose Jacobian rows are needed
                (``None``: all; :meth:`Evaluation.complete`); a linear feature's cached
                Jacobian is always whole.
            done: per term, an evaluation with all its Jacobian rows to keep (``None``:
                compute).

        Raises:
            InvalidInputError: a feature returned wrong shapes, NaN or inf.
        """
        out = []
        cache = speedups.current().cached_bands
        for i, (term, rows, col0) in enumerate(zip(terms, self.rows, self.col0, strict=True)):
            kept = None if done is None else done[i]
            if kept is not None:
                out.append(kept)
                continue
            f = term.feature
            val = None if values is None else values[i]
            blocks = None
            some = None if steps is None or val is None or not jacobians else steps[i]
            if not jacobians:
                val = f.values(ctx, rows)
            elif f.linear and cache:
                val = f.values(ctx, rows) if val is None else val
                blocks = self._constant_blocks(i, term, ctx)
                some = None
            elif some is not None:
                blocks = self._some_blocks(i, term, ctx, some)
            else:
                v, jac = _compute(term, ctx, rows)
                blocks = _check_jacobian(term, rows, jac, col0, self.windows[i])
                val = v if val is None else val
            assert val is not None
            if values is None:
                _check_values(term, rows, val)
            out.append(TermEvaluation(term, val, blocks, some))
        return out

    def _some_blocks(self, i: int, term: Term, ctx: Context, steps: IntArray) -> BlockRows:
        """The Jacobian blocks of term ``i`` at its time steps ``steps``, zero at the others."""
        rows = self.rows[i]
        f = term.feature
        jac = np.zeros((rows.size, f.dim, (f.order + 1) * f.robot.n))
        if steps.size:
            sub = rows.take(steps)
            _, part = _compute(term, ctx, sub)
            blk = _check_jacobian(term, sub, part, self.col0[i][steps], self.windows[i][steps])
            jac[steps] = blk.jac
        return BlockRows(jac, self.col0[i], window=self.windows[i])

    def _constant_blocks(self, i: int, term: Term, ctx: Context) -> BlockRows:
        """The Jacobian of linear term ``i``: computed once per environment, then reused."""
        f = term.feature
        key = tuple((name, np.asarray(ctx.env[name]).tobytes()) for name in sorted(f.env_spec()))
        hit = self._constant.get(i)
        if hit is not None and hit[0] == key:
            return hit[1]
        _, jac = _compute(term, ctx, self.rows[i])
        blocks = _check_jacobian(term, self.rows[i], jac, self.col0[i], self.windows[i])
        blocks.constant = True
        self._constant[i] = (key, blocks)
        return blocks


def evaluation_context(
    pb: MotionProblem, layout: Layout, xe: Array, env: Mapping[str, Array]
) -> Context:
    """The context of one evaluation: the extended trajectory and its kinematics."""
    return Context(pb.robot, xe, pb.order, pb.tau, env, layout.kinematics(pb.robot, xe))


def _compute(term: Term, ctx: Context, rows: IntArray) -> tuple[Array, Array]:
    """``term.feature.compute(ctx, rows)``, checked to be a pair (values, Jacobian)."""
    out = term.feature.compute(ctx, rows)
    if not (isinstance(out, tuple) and len(out) == 2):
        raise InvalidInputError(
            f"feature {term.feature.name!r} of term {term.name!r}: compute() returned "
            f"{type(out).__name__}; it must return (values, jacobian), two numpy arrays"
        )
    return out


def _not_array(term: Term, what: str, out: object, shape: tuple[int, ...]) -> None:
    if not isinstance(out, np.ndarray):
        raise InvalidInputError(
            f"feature {term.feature.name!r} of term {term.name!r} returned {what} as "
            f"{type(out).__name__}; expected a numpy array of shape {shape}"
        )


def _check_values(term: Term, rows: IntArray, val: Array) -> None:
    f: Feature = term.feature
    _not_array(term, "values", val, (rows.size, f.dim))
    if val.shape != (rows.size, f.dim):
        raise InvalidInputError(
            f"feature {f.name!r} of term {term.name!r} returned values of shape {val.shape}; "
            f"expected {(rows.size, f.dim)}"
        )
    if not np.logical_and.reduce(np.isfinite(val), axis=None):  # ndarray.all, unwrapped
        raise InvalidInputError(
            f"term {term.name!r} evaluated to NaN or inf; check its inputs and y"
        )


def _check_jacobian(
    term: Term, rows: IntArray, jac: Array, col0: IntArray, window: IntArray
) -> BlockRows:
    f = term.feature
    nt, o, n = rows.size, f.order, f.robot.n
    _not_array(term, "a Jacobian", jac, (nt, f.dim, o + 1, n))
    if jac.shape != (nt, f.dim, o + 1, n):
        raise InvalidInputError(
            f"feature {f.name!r} of term {term.name!r} returned a Jacobian of shape "
            f"{jac.shape}; expected {(nt, f.dim, o + 1, n)}"
        )
    if not np.isfinite(np.add.reduce(jac, axis=None)):  # ndarray.sum, unwrapped
        raise InvalidInputError(
            f"term {term.name!r} evaluated to NaN or inf; check its inputs and y"
        )
    return BlockRows(jac.reshape(nt, f.dim, -1), col0, window=window)


def _parameter_matrix(pb: MotionProblem) -> sp.csr_matrix:
    """``A``: cost rows → parameters, entry ``weight · normaliser`` of each row's term (times
    ``b_j(t)`` for a term with a time basis; zero entries are dropped)."""
    names = pb.parameters
    ri, ci, vals = [], [], []
    off = 0
    for term in pb.terms:
        if term.kind != "cost":
            continue
        m, dim = term.rows, term.feature.dim
        for pname, per_step in term.param_columns():  # one column per (basis) parameter
            ri.append(np.arange(off, off + m))
            ci.append(np.full(m, names.index(pname)))
            vals.append(np.repeat(per_step, dim))
        off += m
    if not off:
        return sp.csr_matrix((0, len(names)))
    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(ri), np.concatenate(ci))),
        shape=(off, len(names)),
    )
    A.eliminate_zeros()
    return A
