"""Robot models: a pinocchio model reduced to the joints that the optimizer moves.

The optimizer works on plain joint coordinates ``x ∈ R^n`` (radians for revolute and continuous
joints, metres for prismatic ones). Pinocchio represents a continuous joint (unbounded revolute,
e.g. the PR2 forearm and wrist roll) by ``(cos θ, sin θ)`` with ``nq = 2`` but ``nv = 1``;
:meth:`Robot.configuration` maps ``x`` to pinocchio's ``q`` and, since every kept joint has one
velocity coordinate, the tangent-space Jacobians that pinocchio returns are exactly the
derivatives with respect to ``x``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ._validate import as_float_array
from .errors import InvalidInputError, RobotModelError, UnknownFrameError, UnknownJointError

log = logging.getLogger(__name__)

_ONE_DOF = ("JointModelR", "JointModelP")  # revolute / prismatic families (incl. unaligned)
_CONTINUOUS = "JointModelRUB"  # unbounded revolute (nq=2, nv=1)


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


class Robot:
    """A kinematic/dynamic robot model with ``n`` moving one-dof joints.

    Build one with :meth:`from_urdf` (or :func:`ikkt.robots.panda`,
    :func:`ikkt.robots.pr2_right_arm`). Joints that are not moved are locked at reference values.

    Attributes:
        name: a label for messages and files.
        model: the reduced pinocchio model.
        joint_names: moving joints, in the order of the coordinates of ``x``.
        n: number of coordinates.
        lower, upper: ``(n,)`` joint limits (``∓inf`` for continuous joints).
        continuous: ``(n,)`` True where the joint is continuous (unbounded).
        home: ``(n,)`` a default configuration inside the limits.
    """

    def __init__(
        self,
        model: pin.Model,
        name: str = "robot",
        home: ArrayLike | None = None,
        source: Mapping[str, object] | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.name = name
        self.source: dict[str, object] = dict(source or {})
        names: list[str] = []
        lin_q: list[int] = []
        lin_x: list[int] = []
        cont_q: list[int] = []
        cont_x: list[int] = []
        lower: list[float] = []
        upper: list[float] = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            short = jm.shortname()
            if jm.nv != 1 or not short.startswith(_ONE_DOF):
                raise RobotModelError(
                    f"joint {model.names[j]!r} of type {short} has {jm.nv} velocity coordinates; "
                    "ikkt supports revolute, prismatic and continuous joints only: lock it"
                )
            i = len(names)
            names.append(model.names[j])
            if short.startswith(_CONTINUOUS):
                cont_q.append(jm.idx_q)
                cont_x.append(i)
                lower.append(-np.inf)
                upper.append(np.inf)
            else:
                lin_q.append(jm.idx_q)
                lin_x.append(i)
                lower.append(float(model.lowerPositionLimit[jm.idx_q]))
                upper.append(float(model.upperPositionLimit[jm.idx_q]))
        self.joint_names: tuple[str, ...] = tuple(names)
        self.n = len(names)
        if self.n == 0:
            raise RobotModelError(f"robot {name!r} has no moving joints")
        self._lin_q = np.array(lin_q, dtype=int)
        self._lin_x = np.array(lin_x, dtype=int)
        self._cont_q = np.array(cont_q, dtype=int)
        self._cont_x = np.array(cont_x, dtype=int)
        lo = np.array(lower)
        hi = np.array(upper)
        # URDFs without limits give pinocchio's huge defaults; call those unbounded.
        lo[lo < -1e10] = -np.inf
        hi[hi > 1e10] = np.inf
        self.lower: NDArray[np.float64] = lo
        self.upper: NDArray[np.float64] = hi
        self.continuous = np.zeros(self.n, dtype=bool)
        self.continuous[self._cont_x] = True
        if home is None:
            mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
            home = np.clip(np.zeros(self.n), lo, hi) if np.all(lo <= 0) and np.all(hi >= 0) else mid
        self.home = self.check_configuration(home, "home")
        self._frame_ids: dict[str, int] = {}
        for fid, frame in enumerate(model.frames):
            self._frame_ids.setdefault(frame.name, fid)
        self._chain = _VectorKinematics.build(self)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        urdf: str | Path,
        joints: Sequence[str] | None = None,
        locked: Mapping[str, float] | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        name: str | None = None,
        home: ArrayLike | None = None,
    ) -> Robot:
        """Load a URDF and keep only ``joints`` moving.

        Args:
            urdf: path of the URDF file.
            joints: names of the joints to move, in kinematic-tree (URDF model) order. ``None``
                keeps all one-dof joints.
            locked: values [rad or m] of locked joints; unlisted locked joints use 0
                (clipped into their limits).
            package_dirs: folders that ``package://`` URIs resolve against (only meshes use
                them; kinematics does not need them).
            name: label of the robot (default: the URDF file's stem).
            home: default configuration of the moving joints.

        Raises:
            RobotModelError: the file cannot be parsed.
            UnknownJointError: a name in ``joints`` or ``locked`` is not a joint of the model.
        """
        path = Path(urdf)
        if not path.is_file():
            raise RobotModelError(f"URDF file {str(path)!r} does not exist")
        try:
            full = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # pinocchio raises plain RuntimeError/ValueError
            raise RobotModelError(f"cannot parse URDF {str(path)!r}: {exc}") from exc
        all_names = [full.names[j] for j in range(1, full.njoints)]
        locked = dict(locked or {})
        for jn in list(locked) + list(joints or []):
            if jn not in all_names:
                raise UnknownJointError(
                    f"joint {jn!r} is not in {path.name}; its joints are: {', '.join(all_names)}"
                )
        if joints is None:
            keep = [
                jn
                for jn in all_names
                if full.joints[full.getJointId(jn)].nv == 1 and jn not in locked
            ]
        else:
            keep = list(joints)
            if len(set(keep)) != len(keep):
                raise InvalidInputError(f"joints lists a joint twice: {keep}")
            order = sorted(keep, key=full.getJointId)
            if order != keep:
                raise InvalidInputError(
                    "give joints in kinematic-tree order (the order of x): " + ", ".join(order)
                )
        q_ref = pin.neutral(full)
        for j in range(1, full.njoints):
            jn = full.names[j]
            if jn in keep:
                continue
            jm = full.joints[j]
            value = float(locked.get(jn, 0.0))
            if jm.nq == 1:
                lo, hi = full.lowerPositionLimit[jm.idx_q], full.upperPositionLimit[jm.idx_q]
                if jn not in locked and lo <= hi:
                    value = float(np.clip(value, lo, hi))
                q_ref[jm.idx_q] = value
            elif jm.shortname().startswith(_CONTINUOUS):
                q_ref[jm.idx_q : jm.idx_q + 2] = (np.cos(value), np.sin(value))
            elif jn in locked:
                raise RobotModelError(f"cannot lock multi-dof joint {jn!r} at a scalar value")
        lock_ids = [full.getJointId(jn) for jn in all_names if jn not in keep]
        model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
        source = {
            "urdf": str(path),
            "joints": keep,
            "locked": {k: float(v) for k, v in locked.items()},
        }
        return cls(model, name=name or path.stem, home=home, source=source)

    # ------------------------------------------------------------------ checks and names
    def check_configuration(self, x: ArrayLike, name: str = "x") -> NDArray[np.float64]:
        """Return ``x`` as a finite ``(n,)`` float array or raise :class:`InvalidInputError`."""
        return as_float_array(x, name, (self.n,))

    def frame_id(self, frame: str) -> int:
        """Index of the frame called ``frame`` in the model.

        Raises:
            UnknownFrameError: no such frame; the message lists close matches.
        """
        try:
            return self._frame_ids[frame]
        except (KeyError, TypeError):
            import difflib

            close = difflib.get_close_matches(str(frame), self._frame_ids, n=5)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UnknownFrameError(f"robot {self.name!r} has no frame {frame!r}{hint}") from None

    @property
    def frame_names(self) -> tuple[str, ...]:
        """All frame names of the model."""
        return tuple(self._frame_ids)

    def joint_index(self, joint: str) -> int:
        """Coordinate index of a moving joint in ``x``."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise UnknownJointError(
                f"{joint!r} is not a moving joint of {self.name!r}; moving joints: "
                + ", ".join(self.joint_names)
            ) from None

    # ------------------------------------------------------------------ kinematics
    def configuration(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pinocchio configuration ``q`` (``nq``) of plain coordinates ``x`` (``n``)."""
        q = np.empty(self.model.nq)
        q[self._lin_q] = x[self._lin_x]
        if self._cont_q.size:
            ang = x[self._cont_x]
            q[self._cont_q] = np.cos(ang)
            q[self._cont_q + 1] = np.sin(ang)
        return q

    def frame_kinematics(self, xs: ArrayLike, frames: Sequence[str]) -> FrameKinematics:
        """Poses and Jacobians of ``frames`` at every configuration of ``xs`` (``(K, n)``)."""
        xs_arr = as_float_array(xs, "xs", (None, self.n))
        ids = [self.frame_id(f) for f in frames]
        return self._frame_kinematics(xs_arr, ids, tuple(frames))

    def _frame_kinematics(
        self, xs: NDArray[np.float64], ids: Sequence[int], frames: tuple[str, ...]
    ) -> FrameKinematics:
        if self._chain is not None:
            pos, rot, jac = self._chain.frames(xs, ids)
            return FrameKinematics(frames, pos, rot, jac)
        return self._frame_kinematics_pinocchio(xs, ids, frames)

    def _frame_kinematics_pinocchio(
        self, xs: NDArray[np.float64], ids: Sequence[int], frames: tuple[str, ...]
    ) -> FrameKinematics:
        """Reference implementation: pinocchio, one configuration at a time."""
        model, data = self.model, self.data
        K, F = xs.shape[0], len(ids)
        pos = np.empty((K, F, 3))
        rot = np.empty((K, F, 3, 3))
        jac = np.empty((K, F, 6, self.n))
        lwa = pin.LOCAL_WORLD_ALIGNED
        for i in range(K):
            pin.computeJointJacobians(model, data, self.configuration(xs[i]))
            for f, fid in enumerate(ids):
                oMf = pin.updateFramePlacement(model, data, fid)
                pos[i, f] = oMf.translation
                rot[i, f] = oMf.rotation
                jac[i, f] = pin.getFrameJacobian(model, data, fid, lwa)
        return FrameKinematics(frames, pos, rot, jac)

    def frame_pose(
        self, x: ArrayLike, frame: str
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World position ``(3,)`` and rotation ``(3, 3)`` of ``frame`` at configuration ``x``."""
        kin = self.frame_kinematics(np.atleast_2d(self.check_configuration(x)), [frame])
        return kin.position[0, 0], kin.rotation[0, 0]

    def frame_jacobian(self, x: ArrayLike, frame: str) -> NDArray[np.float64]:
        """``(6, n)`` world-aligned Jacobian (linear rows first) of ``frame`` at ``x``."""
        kin = self.frame_kinematics(np.atleast_2d(self.check_configuration(x)), [frame])
        return kin.jacobian[0, 0]

    # ------------------------------------------------------------------ dynamics
    def inverse_dynamics(self, x: ArrayLike, v: ArrayLike, a: ArrayLike) -> NDArray[np.float64]:
        """Joint torques ``τ = M(x) a + C(x, v) v + g(x)`` (RNEA), ``(n,)`` [N·m or N]."""
        xa = self.check_configuration(x)
        va = as_float_array(v, "v", (self.n,))
        aa = as_float_array(a, "a", (self.n,))
        return np.array(pin.rnea(self.model, self.data, self.configuration(xa), va, aa))

    def inverse_dynamics_derivatives(
        self, x: NDArray[np.float64], v: NDArray[np.float64], a: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Torques and their ``(n, n)`` derivatives w.r.t. ``x``, ``v`` and ``a``."""
        model, data = self.model, self.data
        q = self.configuration(x)
        dq, dv, da = pin.computeRNEADerivatives(model, data, q, v, a)
        tau = np.array(data.tau)
        da = np.array(da)
        da = np.triu(da) + np.triu(da, 1).T  # pinocchio fills only the upper triangle of M
        return tau, np.array(dq), np.array(dv), da

    # ------------------------------------------------------------------ misc
    def random_configuration(
        self, rng: np.random.Generator, margin: float = 0.05
    ) -> NDArray[np.float64]:
        """A random configuration inside the limits (continuous joints in ``[-π, π]``)."""
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        span = hi - lo
        return lo + margin * span + (1 - 2 * margin) * span * rng.random(self.n)

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.n}, joints={list(self.joint_names)})"


def _skew(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _cross3(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cross product over the last axis of ``(..., 3)`` arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _rmul(R: NDArray[np.float64], M: NDArray[np.float64]) -> NDArray[np.float64]:
    """``R_k @ M`` for stacked ``R`` (``(K, 3, 3)``) and one ``M`` (``(3, 3)`` or ``(3,)``)."""
    K = R.shape[0]
    out: NDArray[np.float64] = (R.reshape(3 * K, 3) @ M).reshape(
        (K, 3, 3) if M.ndim == 2 else (K, 3)
    )
    return out


class _VectorKinematics:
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
    def build(cls, robot: Robot) -> _VectorKinematics | None:
        model = robot.model
        data = model.createData()
        q0 = robot.configuration(np.zeros(robot.n))
        pin.computeJointJacobians(model, data, q0)
        self = cls()
        for j in range(1, model.njoints):
            jm = model.joints[j]
            S = np.array(pin.getJointJacobian(model, data, j, pin.LOCAL))[:, jm.idx_v]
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
                k = _skew(a)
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
