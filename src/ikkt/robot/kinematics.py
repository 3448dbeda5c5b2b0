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

from .._spatial import skew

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
    """

    frames: tuple[str, ...]
    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    jacobian: NDArray[np.float64]


def _rmul(R: NDArray[np.float64], M: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R_k @ M`` for stacked ``R`` (``(K, 3, 3)``) and one ``M`` (``(3, 3)`` or ``(3,)``)."""
    K = R.shape[0]
    out: NDArray[np.float64] = (R.reshape(3 * K, 3) @ M).reshape(
        (K, 3, 3) if M.ndim == 2 else (K, 3)
    )
    return out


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
            jac[i, f] = np.asarray(pin.getFrameJacobian(model, data, fid, lwa)).reshape(6, -1)
    return FrameKinematics(frames, pos, rot, jac)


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

    @classmethod
    def build(cls, robot: Robot) -> ChainKinematics | None:
        model = robot.model
        data = model.createData()
        q0 = robot.configuration(np.zeros(robot.n))
        pin.computeJointJacobians(model, data, q0)
        self = cls()
        for j in range(1, model.njoints):
            jm = model.joints[j]
            jac6 = np.array(pin.getJointJacobian(model, data, j, pin.LOCAL)).reshape(6, model.nv)
            S = jac6[:, jm.idx_v]  # (pinocchio returns a 1-D array when nv = 1)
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
