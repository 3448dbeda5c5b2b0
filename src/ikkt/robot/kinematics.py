"""Forward kinematics and frame Jacobians of a :class:`~ikkt.robot.Robot`, vectorised over time.

Pinocchio computes one configuration per call; a trajectory needs hundreds, and the Python loop
around pinocchio dominated the solver's time. :class:`ChainKinematics` evaluates the same
recursion with batched numpy products over all configurations (agreement with pinocchio is
tested to 1e-12); :func:`pinocchio_frame_kinematics` is the one-configuration-at-a-time
reference, used for models the vectorised chain does not cover (e.g. helical joints).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .._spatial import log3_jacobians, skew
from ..linalg.banded import upper_mask

if TYPE_CHECKING:
    from .model import Robot


@dataclass(frozen=True)
class FrameKinematics:
    """Poses and Jacobians of some frames at several configurations.

    Attributes:
        frames: frame names, in the order of the second axis below.
        position: ``(K, F, 3)`` world positions [m].
        rotation: ``(K, F, 3, 3)`` world rotation matrices.
        jacobian: ``(K, F, 6, n)``: rows 0–2 linear, 3–5 angular velocity Jacobian, both
            expressed in the world frame at the frame origin (pinocchio LOCAL_WORLD_ALIGNED).
        hessians: position Hessians can be derived from the Jacobians (a chain of one-degree-
            of-freedom revolute and prismatic joints whose coordinates follow the joint order,
            as :class:`ChainKinematics` has; not the pinocchio fallback).

    The accessors (``positions`` … ``point_hessians``) are those of
    :class:`~ikkt.robot.trajectory.TrajectoryKinematics`, the lazy form the solver uses.
    """

    frames: tuple[str, ...]
    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    hessians: bool = False

    def positions(self, col: int, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """``(nt, 3)`` world positions of frame ``col`` at ``rows`` [m]."""
        return self.position[rows, col]

    def rotations(self, col: int, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """``(nt, 3, 3)`` world rotations of frame ``col`` at ``rows``."""
        return self.rotation[rows, col]

    def linear_jacobians(self, col: int, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """``(nt, 3, n)`` linear Jacobians (world-aligned, at the frame origin)."""
        return self.jacobian[rows, col, :3]

    def angular_jacobians(self, col: int, rows: NDArray[np.intp]) -> NDArray[np.float64]:
        """``(nt, 3, n)`` angular Jacobians (world frame)."""
        return self.jacobian[rows, col, 3:]

    def point_jacobians(
        self, col: int, rows: NDArray[np.intp], points: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """``(nt, 3, n)`` linear Jacobians of world ``points`` ``(nt, 3)`` fixed in the frame:
        ``J_lin − [p − p_frame]× J_ang``."""
        r = points - self.position[rows, col]
        jac = self.jacobian[rows, col]
        out: NDArray[np.float64] = jac[:, :3] - np.einsum("tij,tjn->tin", skew(r), jac[:, 3:])
        return out

    def point_hessians(
        self,
        col: int,
        rows: NDArray[np.intp],
        points: NDArray[np.float64],
        weights: NDArray[np.float64],
    ) -> NDArray[np.float64] | None:
        """``(nt, n, n)`` Hessians of ``Σ_c weights[:, c] · p_c`` (:func:`point_hessians`), or
        ``None`` when :attr:`hessians` is False."""
        if not self.hessians:
            return None
        u = self.point_jacobians(col, rows, points)
        return point_hessians(u, self.angular_jacobians(col, rows), weights)


def point_hessians(
    u: NDArray[np.float64], w: NDArray[np.float64], weights: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Hessians of ``v · p(x)`` for a point ``p`` fixed in a link of a joint chain.

    For joints ``i ≤ j`` that both move the point (``i`` is then ``j`` or an ancestor of it),
    ``∂²p/∂x_i∂x_j = w_i × u_j``, where ``w_i`` is the angular Jacobian column of joint ``i``
    (its world axis; zero for a prismatic joint) and ``u_j`` the point's linear Jacobian column
    of joint ``j``. So ``H_ij = (v × w_i) · u_j`` for ``i ≤ j``, mirrored below the diagonal.

    Args:
        u: ``(nt, 3, n)`` linear Jacobians of the point.
        w: ``(nt, 3, n)`` angular Jacobians of its frame.
        weights: ``(nt, 3)`` the vectors ``v``.

    Returns:
        ``(nt, n, n)`` symmetric Hessians.
    """
    v = weights[:, :, None]
    a = np.stack(
        [
            v[:, 1] * w[:, 2] - v[:, 2] * w[:, 1],
            v[:, 2] * w[:, 0] - v[:, 0] * w[:, 2],
            v[:, 0] * w[:, 1] - v[:, 1] * w[:, 0],
        ],
        axis=1,
    )  # (nt, 3, n): v × w_i
    m = np.einsum("tci,tcj->tij", a, u)
    # the upper triangle (with the diagonal) mirrored: triu(m) + triu(m, 1)ᵀ with one mask
    # (np.triu builds its mask on every call); "+ 0.0" as in that sum (−0.0 becomes +0.0)
    out: NDArray[np.float64] = (
        np.where(upper_mask(m.shape[1], m.shape[1]), m, m.swapaxes(1, 2)) + 0.0
    )
    return out


def vector_hessians(
    v: NDArray[np.float64], w: NDArray[np.float64], weights: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Hessians of ``c · v(x)`` for a world vector ``v`` fixed in a link (it rotates with the
    link and does not translate): ``∂v/∂x_j = w_j × v``, so these are :func:`point_hessians`
    with ``u_j = w_j × v``.

    Args:
        v: ``(nt, 3)`` the vectors; w: ``(nt, 3, n)`` angular Jacobians of their frame;
        weights: ``(nt, 3)`` the vectors ``c``.
    """
    u = np.cross(w, v[:, :, None], axis=1)
    return point_hessians(u, w, weights)


def log3_hessians(
    e: NDArray[np.float64],
    rot: NDArray[np.float64],
    w: NDArray[np.float64],
    weights: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Hessians of ``c · e(x)``, ``e = log3(R_0ᵀ R(x))``, for a frame rotation ``R`` (any
    constant ``R_0``).

    With the body angular Jacobian ``B = Rᵀ W`` (columns ``b_j``) and ``J = Jlog3`` (see
    :func:`~ikkt._spatial.log3_jacobians`), ``∂e/∂x_j = J b_j`` and, for joints ``i, j`` that
    both rotate the frame, ``∂b_j/∂x_i = b_j × b_i`` when ``i > j`` (``i`` a descendant of
    ``j``) and 0 otherwise, so::

        ∂²(c·e)/∂x_i∂x_j = (J b_i)ᵀ A b_j + [i > j] b_iᵀ [Jᵀc]× b_j,
        A = −½[c]× + γ e (cᵀ[e]×²) + β ((c·e) I − e cᵀ − [c × e]×),

    ``A`` the bilinear form of ``cᵀ (∂J/∂e · δ) b`` (``J = I + ½[e]× + β(|e|)[e]×²``).

    Args:
        e: ``(nt, 3)`` rotation vectors (angles below π); rot: ``(nt, 3, 3)`` the rotations
            ``R``; w: ``(nt, 3, n)`` their angular Jacobians (world frame);
            weights: ``(nt, 3)`` the vectors ``c``.

    Returns:
        ``(nt, n, n)`` symmetric Hessians.
    """
    jl, beta, gamma = log3_jacobians(e)
    c = weights
    b = np.einsum("tcb,tcn->tbn", rot, w)
    de = np.einsum("tab,tbn->tan", jl, b)
    se = skew(e)
    ce = np.einsum("ta,ta->t", c, e)
    cee = np.einsum("ta,tab->tb", c, se @ se)  # cᵀ[e]×²
    a = -0.5 * skew(c) + gamma[:, None, None] * np.einsum("ta,tb->tab", e, cee)
    a += beta[:, None, None] * (
        ce[:, None, None] * np.eye(3) - np.einsum("ta,tb->tab", e, c) - skew(np.cross(c, e))
    )
    h = np.einsum("tai,tab,tbj->tij", de, a, b)
    d = np.einsum("tab,ta->tb", jl, c)
    h += np.tril(np.einsum("tai,tab,tbj->tij", b, skew(d), b), -1)
    out: NDArray[np.float64] = 0.5 * (h + np.swapaxes(h, 1, 2))  # symmetric to rounding
    return out


def _rmul(R: NDArray[np.float64], M: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R_k @ M`` for stacked ``R`` (``(K, 3, 3)``) and one ``M`` (``(3, 3)`` or ``(3,)``)."""
    K = R.shape[0]
    out: NDArray[np.float64] = (R.reshape(3 * K, 3) @ M).reshape(
        (K, 3, 3) if M.ndim == 2 else (K, 3)
    )
    return out


def pinocchio_matrix(value: object, rows: int, cols: int) -> NDArray[np.float64]:
    """A pinocchio result as a ``(rows, cols)`` float array.

    Pinocchio's Python bindings squeeze single columns: with one velocity coordinate a
    Jacobian comes back as ``(6,)`` and an ``nv × nv`` derivative as ``(1,)`` or a scalar. Every
    matrix read from pinocchio goes through here, so a one-joint robot works like any other.
    """
    return np.asarray(value, dtype=np.float64).reshape(rows, cols)


def pinocchio_frame_kinematics(
    robot: Robot, xs: NDArray[np.float64], ids: Sequence[int], frames: tuple[str, ...]
) -> FrameKinematics:
    """Reference implementation: pinocchio, one configuration at a time.

    Args:
        robot: the robot.
        xs: ``(K, n)`` configurations.
        ids: frame indices.
        frames: their names.
    """
    model, data = robot.model, robot.data
    K, F = xs.shape[0], len(ids)
    pos = np.empty((K, F, 3))
    rot = np.empty((K, F, 3, 3))
    jac = np.empty((K, F, 6, robot.n))
    lwa = pin.LOCAL_WORLD_ALIGNED
    for i in range(K):
        pin.computeJointJacobians(model, data, robot.configuration(xs[i]))
        for f, fid in enumerate(ids):
            oMf = pin.updateFramePlacement(model, data, fid)
            pos[i, f] = oMf.translation
            rot[i, f] = oMf.rotation
            jac[i, f] = pinocchio_matrix(pin.getFrameJacobian(model, data, fid, lwa), 6, robot.n)
    return FrameKinematics(frames, pos, rot, jac)


@dataclass(frozen=True)
class FusedChain:
    """Constants of the fused chain recursion (:class:`ChainKinematics.fused`).

    Joint ``j`` (0-based, coordinate ``j``) has the local transform ``(A0 + sin x·A1 +
    (1 − cos x)·A2, place_p + x·slide)``: ``A0`` is the joint placement's rotation, ``A1 =
    A0·[a]×`` and ``A2 = A0·[a]×²`` for a revolute axis ``a`` (zero otherwise), ``slide =
    A0·a`` for a prismatic joint (zero otherwise).

    Attributes:
        n_joints: ``J``.
        parent: pinocchio index of each joint's parent (0 = the world).
        A0, A1, A2: ``(J, 3, 3)``.
        place_p, slide, axis: ``(J, 3)``.
        revolute, prismatic: ``(J,)`` 1.0 where the joint is of that kind, else 0.0.
        revolute_mask: ``(J,)`` booleans; ``all_revolute`` when all are True.
        support: ``(J + 1, J)`` row ``i``: 1.0 for the joints that move pinocchio joint ``i``.
        frame_parent, frame_R, frame_p: per frame index, its joint and placement.
        local: ``(J, 4, 16)``: row ``m`` of joint ``j`` is the flattened homogeneous matrix
            multiplying ``[1, sin x, 1 − cos x, x][m]`` in the local transform.
        frame_point: per frame index, ``(4,)`` its origin in its joint's homogeneous
            coordinates.
        axis_column, axis_sign: when every joint axis is ``±`` a coordinate axis of its joint
            frame, which column and sign (the world axis is then that column of the joint's
            rotation); ``None`` otherwise.
    """

    n_joints: int
    parent: tuple[int, ...]
    A0: NDArray[np.float64]
    A1: NDArray[np.float64]
    A2: NDArray[np.float64]
    place_p: NDArray[np.float64]
    slide: NDArray[np.float64]
    axis: NDArray[np.float64]
    revolute: NDArray[np.float64]
    prismatic: NDArray[np.float64]
    revolute_mask: NDArray[np.bool_]
    all_revolute: bool
    support: NDArray[np.float64]
    frame_parent: dict[int, int]
    frame_R: dict[int, NDArray[np.float64]]
    frame_p: dict[int, NDArray[np.float64]]
    local: NDArray[np.float64]
    frame_point: dict[int, NDArray[np.float64]]
    axis_column: NDArray[np.intp] | None
    axis_sign: NDArray[np.float64]


class ChainKinematics:
    """Forward kinematics and frame Jacobians vectorised over many configurations.

    Pinocchio computes one configuration per call; a trajectory needs hundreds, and the Python
    loop around pinocchio dominated the solver's time. Every moving joint of a :class:`Robot`
    has one coordinate, so ``oMi_j = oMi_parent · placement_j · exp(S_j x_j)`` with a constant
    motion subspace ``S_j`` (a rotation axis or a translation direction, read from pinocchio
    once). This evaluates that recursion with batched numpy products over all configurations.
    Agreement with pinocchio is tested to 1e-12 (tests/test_robot.py).
    """

    def __init__(self) -> None:
        self.parent: list[int] = []
        self.place_R: list[NDArray[np.float64]] = []
        self.place_p: list[NDArray[np.float64]] = []
        self.axis: list[NDArray[np.float64]] = []
        self.revolute: list[bool] = []
        self.coord: list[int] = []
        self.support: list[list[int]] = []
        self.frame_parent: dict[int, int] = {}
        self.frame_R: dict[int, NDArray[np.float64]] = {}
        self.frame_p: dict[int, NDArray[np.float64]] = {}
        self.support_mask: list[NDArray[np.float64]] = []
        self.revolute_arr: NDArray[np.bool_] = np.zeros(0, dtype=bool)
        self._fused: FusedChain | None = None

    def fused(self) -> FusedChain:
        """The constants of the fused recursion (built once)."""
        if self._fused is None:
            J = len(self.parent)
            A0 = np.array(self.place_R).reshape(J, 3, 3)
            axis = np.array(self.axis).reshape(J, 3)
            rev = self.revolute_arr
            K = skew(axis) * rev[:, None, None]
            A1 = A0 @ K
            support = np.zeros((J + 1, J))
            for j in range(J):
                support[j + 1] = self.support_mask[j]
            A2 = A1 @ K
            place_p = np.array(self.place_p).reshape(J, 3)
            slide = np.einsum("jab,jb->ja", A0, axis) * (~rev)[:, None]
            big = np.argmax(np.abs(axis), axis=1)
            sign = np.sign(axis[np.arange(J), big])
            unit = np.allclose(np.abs(axis[np.arange(J), big]), 1.0, rtol=0, atol=1e-15)
            column = big.astype(np.intp) if unit else None
            local = np.zeros((J, 4, 4, 4))
            local[:, 0, :3, :3], local[:, 0, :3, 3], local[:, 0, 3, 3] = A0, place_p, 1.0
            local[:, 1, :3, :3], local[:, 2, :3, :3], local[:, 3, :3, 3] = A1, A2, slide
            self._fused = FusedChain(
                n_joints=J,
                parent=tuple(self.parent),
                A0=A0,
                A1=A1,
                A2=A2,
                place_p=place_p,
                slide=slide,
                axis=axis,
                revolute=rev.astype(np.float64),
                prismatic=(~rev).astype(np.float64),
                revolute_mask=rev.copy(),
                all_revolute=bool(np.all(rev)),
                support=support,
                frame_parent=self.frame_parent,
                frame_R=self.frame_R,
                frame_p=self.frame_p,
                local=local.reshape(J, 4, 16),
                frame_point={f: np.append(p, 1.0) for f, p in self.frame_p.items()},
                axis_column=column,
                axis_sign=sign,
            )
        return self._fused

    @classmethod
    def build(cls, robot: Robot) -> ChainKinematics | None:
        model = robot.model
        data = model.createData()
        q0 = robot.configuration(np.zeros(robot.n))
        pin.computeJointJacobians(model, data, q0)
        self = cls()
        for j in range(1, model.njoints):
            jm = model.joints[j]
            S = pinocchio_matrix(pin.getJointJacobian(model, data, j, pin.LOCAL), 6, model.nv)
            S = S[:, jm.idx_v]
            lin, ang = S[:3], S[3:]
            if np.linalg.norm(ang) > 0.5 and np.linalg.norm(lin) < 1e-12:
                self.revolute.append(True)
                self.axis.append(ang / np.linalg.norm(ang))
            elif np.linalg.norm(ang) < 1e-12 and np.linalg.norm(lin) > 0.5:
                self.revolute.append(False)
                self.axis.append(lin / np.linalg.norm(lin))
            else:  # helical or something else: use pinocchio
                return None
            M = model.jointPlacements[j]
            self.parent.append(int(model.parents[j]))
            self.place_R.append(np.array(M.rotation))
            self.place_p.append(np.array(M.translation))
            self.coord.append(j - 1)
            self.support.append([int(i) for i in model.supports[j] if i > 0])
        J = len(self.parent)
        if self.coord != list(range(J)):
            return None
        self.support_mask = [
            np.isin(np.arange(1, J + 1), sup).astype(np.float64) for sup in self.support
        ]
        self.revolute_arr = np.array(self.revolute, dtype=bool)
        for fid, fr in enumerate(model.frames):
            self.frame_parent[fid] = int(fr.parentJoint)
            self.frame_R[fid] = np.array(fr.placement.rotation)
            self.frame_p[fid] = np.array(fr.placement.translation)
        return self

    def frames(
        self, xs: NDArray[np.float64], ids: Sequence[int]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        K, n = xs.shape
        Rs = [np.ascontiguousarray(np.broadcast_to(np.eye(3), (K, 3, 3)))]
        ps = [np.zeros((K, 3))]
        for j in range(len(self.parent)):
            Rp, pp = Rs[self.parent[j]], ps[self.parent[j]]
            Rj = _rmul(Rp, self.place_R[j])
            pj = pp + _rmul(Rp, self.place_p[j])
            xj = xs[:, self.coord[j]]
            a = self.axis[j]
            if self.revolute[j]:
                k = skew(a)
                # R · (I + sin θ [a]× + (1 − cos θ) [a]×²)
                Rj = (
                    Rj
                    + np.sin(xj)[:, None, None] * _rmul(Rj, k)
                    + (1.0 - np.cos(xj))[:, None, None] * _rmul(Rj, k @ k)
                )
            else:
                pj = pj + _rmul(Rj, a) * xj[:, None]
            Rs.append(Rj)
            ps.append(pj)
        F = len(ids)
        pos = np.empty((K, F, 3))
        rot = np.empty((K, F, 3, 3))
        jac = np.zeros((K, F, 6, n))
        # world joint axes and origins, component-major (3, K, J) so each product is contiguous
        J = len(self.parent)
        W = np.ascontiguousarray(
            np.stack([_rmul(Rs[j + 1], self.axis[j]) for j in range(J)], axis=1).transpose(2, 0, 1)
        )
        P = np.ascontiguousarray(np.stack(ps[1:], axis=1).transpose(2, 0, 1))
        rev = self.revolute_arr[None, :]
        for f, fid in enumerate(ids):
            j = self.frame_parent[fid]
            Rj, pj = Rs[j], ps[j]
            rot[:, f] = _rmul(Rj, self.frame_R[fid])
            pf = pj + _rmul(Rj, self.frame_p[fid])
            pos[:, f] = pf
            if j == 0:
                continue
            mask = self.support_mask[j - 1][None, :]  # (1, J) joints that move this frame
            d = pf.T[:, :, None] - P  # (3, K, J)
            jf = jac[:, f]  # (K, 6, n); coordinate c of joint j is j - 1
            for comp in range(3):
                ib, ic = (comp + 1) % 3, (comp + 2) % 3
                cross = W[ib] * d[ic] - W[ic] * d[ib]
                jf[:, comp, :] = np.where(rev, cross, W[comp]) * mask
                jf[:, 3 + comp, :] = np.where(rev, W[comp], 0.0) * mask
        return pos, rot, jac
