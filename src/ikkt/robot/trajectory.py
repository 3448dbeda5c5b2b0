"""Lazy kinematics of a whole trajectory: what the features ask for, computed once.

:class:`TrajectoryKinematics` evaluates the joint chain of :class:`ChainKinematics` for all
configurations of a trajectory at once, with fused products (every joint's local transform in
one expression, then one batched 4×4 product per joint), and keeps the joint poses. Frame
positions are computed with it; everything else — frame rotations, linear and angular frame
Jacobians, Jacobians of points fixed in a frame, and position Hessians — is computed on first
request and cached. A feature that reads only positions and linear Jacobians (a sphere, a
target point) never pays for rotations or angular Jacobians, and an evaluation that needs only
values (a line-search trial) never pays for any Jacobian.

The accessors have the same signatures as those of :class:`~ikkt.robot.FrameKinematics`
(the eager form), so :class:`~ikkt.features.Context` reads either.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .kinematics import point_hessians

if TYPE_CHECKING:
    from .kinematics import ChainKinematics

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
_EYE4 = np.eye(4)
_EYE4.flags.writeable = False


class TrajectoryKinematics:
    """Poses, Jacobians and position Hessians of some frames along a trajectory, on demand.

    Joint poses are stored joint-major (``(J + 1, K, 4, 4)``, index 0 the world) so that each
    step of the recursion is one contiguous batched product; frame quantities frame-major.

    Args:
        chain: the robot's vectorised chain.
        xs: ``(K, n)`` configurations.
        ids: frame indices.
        frames: their names (the column order of the accessors).
    """

    hessians = True

    def __init__(
        self, chain: ChainKinematics, xs: Array, ids: Sequence[int], frames: tuple[str, ...]
    ) -> None:
        c = chain.fused()
        self.frames = frames
        self._c = c
        K, J = xs.shape[0], c.n_joints
        # local joint transforms, all joints at once: [1, sin x, 1 − cos x, x] @ constants
        xt = xs.T
        coef = np.empty((J, K, 4))
        coef[..., 0] = 1.0
        np.sin(xt, out=coef[..., 1])
        np.subtract(1.0, np.cos(xt), out=coef[..., 2])
        coef[..., 3] = xt
        loc = np.matmul(coef, c.local).reshape(J, K, 4, 4)
        T = np.empty((J + 1, K, 4, 4))
        T[0] = _EYE4
        for j in range(J):
            if c.parent[j] == 0:
                T[j + 1] = loc[j]
            else:
                np.matmul(T[c.parent[j]], loc[j], out=T[j + 1])
        self._T = T
        par = np.array([c.frame_parent[f] for f in ids], dtype=np.intp)
        self._par = par
        self._pos = np.empty((len(ids), K, 3))  # (F, K, 3)
        for f, (fid, j) in enumerate(zip(ids, par, strict=True)):
            # one matrix-vector product over all rows of the joint's stacked poses (a batched
            # (K, 3, 4) @ (4,) product is K small products: several times slower)
            hom = T[j].reshape(4 * K, 4) @ c.frame_point[fid]
            self._pos[f] = hom.reshape(K, 4)[:, :3]
        self._ids = ids
        self._support: Array | None = None
        self._rotation: Array | None = None
        self._axes: Array | None = None
        self._origins: Array | None = None
        self._lin: Array | None = None
        self._few_lin: tuple[IntArray, Array] | None = None
        self._ang: Array | None = None

    @property
    def position(self) -> Array:
        """``(K, F, 3)`` world positions of the frames [m]."""
        return self._pos.transpose(1, 0, 2)

    @property
    def rotation(self) -> Array:
        """``(K, F, 3, 3)`` world rotations of the frames."""
        return self._rotations_all().transpose(1, 0, 2, 3)

    # ------------------------------------------------------------------ cached quantities
    def _frame_support(self) -> Array:
        """``(F, J)`` 1.0 for the joints that move each frame."""
        if self._support is None:
            self._support = self._c.support[self._par]
        return self._support

    def _rotations_all(self) -> Array:
        if self._rotation is None:
            fR = np.array([self._c.frame_R[f] for f in self._ids]).reshape(len(self._ids), 1, 3, 3)
            self._rotation = np.matmul(self._T[self._par, :, :3, :3], fR)
        return self._rotation

    def _joint_frames(self) -> tuple[Array, Array]:
        """World joint axes and origins, component-major ``(3, K, J)`` each."""
        if self._axes is None or self._origins is None:
            c = self._c
            T = self._T[1:]
            if c.axis_column is not None:  # every axis is ± a coordinate axis of its joint
                W = T[np.arange(c.n_joints), :, :3, c.axis_column] * c.axis_sign[:, None, None]
            else:
                W = np.matmul(T[:, :, :3, :3], c.axis[:, None, :, None])[..., 0]
            self._axes = np.ascontiguousarray(W.transpose(2, 1, 0))
            self._origins = np.ascontiguousarray(T[:, :, :3, 3].transpose(2, 1, 0))
        return self._axes, self._origins

    def _joint_frames_at(self, rows: IntArray) -> tuple[Array, Array]:
        """World joint axes and origins at ``rows`` only, component-major ``(3, nt, J)``: taken
        from :meth:`_joint_frames` once computed, else gathered for these rows alone (a few
        rows of a long trajectory: the Jacobians of the active rows, or of a final time).

        Only for axes along coordinate axes: the general axes' matrix product may round
        differently for another number of rows (BLAS kernels by size), and the few rows must
        get the same bits as all rows."""
        c = self._c
        cached = self._axes is not None and self._origins is not None
        if cached or c.axis_column is None or not self._few(rows):
            W, P = self._joint_frames()
            return W.take(rows, axis=1), P.take(rows, axis=1)
        T = self._T[1:].take(rows, axis=1)  # (J, nt, 4, 4)
        Wr = T[np.arange(c.n_joints), :, :3, c.axis_column] * c.axis_sign[:, None, None]
        # contiguous as the taken rows of all rows are: the products downstream (einsum) then
        # see the same memory layout and round the same way
        W = np.ascontiguousarray(Wr.transpose(2, 1, 0))
        return W, np.ascontiguousarray(T[:, :, :3, 3].transpose(2, 1, 0))

    def _few(self, rows: IntArray) -> bool:
        """Whether ``rows`` are few enough (at most a quarter of the trajectory) that their
        Jacobians are computed for them alone instead of for all rows and cached."""
        return 4 * rows.size <= self._pos.shape[1]

    def _columns(self, W: Array, d: Array, mask: Array) -> Array:
        """Linear Jacobian columns ``w × d`` (revolute) or ``w`` (prismatic), masked.

        ``W`` and ``d`` are component-major ``(3, …, J)``; so is the result."""
        out = np.empty(np.broadcast_shapes(W.shape, d.shape))
        for comp in range(3):
            b, e = (comp + 1) % 3, (comp + 2) % 3
            np.multiply(W[b], d[e], out=out[comp])
            out[comp] -= W[e] * d[b]
        c = self._c
        if not c.all_revolute:
            out = np.where(c.revolute_mask, out, W)
        out *= mask
        return out

    def _linear_all(self) -> Array:
        """``(3, F, K, J)`` linear Jacobians of the frame origins."""
        if self._lin is None:
            W, P = self._joint_frames()
            pos = self._pos.transpose(2, 0, 1)[..., None]  # (3, F, K, 1)
            self._lin = self._columns(
                W[:, None], pos - P[:, None], self._frame_support()[:, None, :]
            )
        return self._lin

    def _angular_all(self) -> Array:
        """``(3, F, K, J)`` angular Jacobians of the frames."""
        if self._ang is None:
            W, _ = self._joint_frames()
            self._ang = W[:, None] * (self._frame_support() * self._c.revolute)[:, None, :]
        return self._ang

    # ------------------------------------------------------------------ accessors
    def positions(self, col: int, rows: IntArray) -> Array:
        """``(nt, 3)`` world positions of frame ``col`` at ``rows`` [m]."""
        out: Array = self._pos[col].take(rows, axis=0)  # the fast form of [col, rows]
        return out

    def rotations(self, col: int, rows: IntArray) -> Array:
        """``(nt, 3, 3)`` world rotations of frame ``col`` at ``rows``."""
        out: Array = self._rotations_all()[col].take(rows, axis=0)
        return out

    def linear_jacobians(self, col: int, rows: IntArray) -> Array:
        """``(nt, 3, n)`` linear Jacobians (world-aligned, at the frame origin); for a few
        rows (:meth:`_few`) computed for those alone, the same products."""
        if self._lin is None and self._few(rows):
            # contiguous per frame, as the rows taken from all rows are (the same layout)
            few: Array = np.ascontiguousarray(self._linear_at(rows)[:, col]).transpose(1, 0, 2)
            return few
        out: Array = self._linear_all()[:, col].take(rows, axis=1).transpose(1, 0, 2)
        return out

    def _linear_at(self, rows: IntArray) -> Array:
        """``(3, F, nt, J)`` linear Jacobians of the frame origins at ``rows`` alone, kept for
        the next request with the same ``rows`` array (every frame of a feature at its active
        rows: one computation instead of one per frame)."""
        hit = self._few_lin
        if hit is not None and hit[0] is rows:
            return hit[1]
        W, P = self._joint_frames_at(rows)
        pos = self._pos.take(rows, axis=1).transpose(2, 0, 1)[..., None]  # (3, F, nt, 1)
        lin = self._columns(W[:, None], pos - P[:, None], self._frame_support()[:, None, :])
        self._few_lin = (rows, lin)
        return lin

    def angular_jacobians(self, col: int, rows: IntArray) -> Array:
        """``(nt, 3, n)`` angular Jacobians (world frame); for a few rows computed for those
        alone."""
        if self._ang is None and self._few(rows):
            W, _ = self._joint_frames_at(rows)
            mask = self._frame_support()[col] * self._c.revolute
            few: Array = (W * mask).transpose(1, 0, 2)
            return few
        out: Array = self._angular_all()[:, col].take(rows, axis=1).transpose(1, 0, 2)
        return out

    def point_jacobians(self, col: int, rows: IntArray, points: Array) -> Array:
        """``(nt, 3, n)`` linear Jacobians of world ``points`` ``(nt, 3)`` fixed in the frame."""
        W, P = self._joint_frames_at(rows)
        d = points.T[:, :, None] - P
        out: Array = self._columns(W, d, self._frame_support()[col]).transpose(1, 0, 2)
        return out

    def point_hessians(self, col: int, rows: IntArray, points: Array, weights: Array) -> Array:
        """``(nt, n, n)`` Hessians of ``Σ_c weights[:, c] · p_c`` for world ``points`` fixed in
        frame ``col`` (:func:`~ikkt.robot.kinematics.point_hessians`)."""
        u = self.point_jacobians(col, rows, points)
        return point_hessians(u, self.angular_jacobians(col, rows), weights)
