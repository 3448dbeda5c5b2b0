"""Task-space features of robot frames: position, orientation, axis alignment, velocity.

All quantities are in the world frame unless stated otherwise; positions in metres, angles in
radians. Jacobians are built from the frame Jacobians in the :class:`~ikkt.features.base.Context`
(pinocchio LOCAL_WORLD_ALIGNED: linear rows 0–2 at the frame origin, angular rows 3–5), so a
feature never calls pinocchio's kinematics itself.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array
from ..errors import InvalidInputError
from .base import Array, Context, Feature, Target, difference_coefficients

_ROTATION_TOL = 1e-6


def skew(v: Array) -> Array:
    """``(..., 3, 3)`` cross-product matrices of ``(..., 3)`` vectors: ``[v]× w = v × w``."""
    s = np.zeros((*v.shape[:-1], 3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


def point_kinematics(
    ctx: Context, frame: str, rows: NDArray[np.intp], offset: Array | None
) -> tuple[Array, Array]:
    """World position and linear Jacobian of a point fixed in ``frame``.

    Args:
        ctx: the evaluation context.
        frame: the frame the point is attached to.
        rows: ``(nt,)`` rows of ``ctx.x``.
        offset: ``(3,)`` point in frame coordinates [m], or ``None`` for the frame origin.

    Returns:
        ``p`` ``(nt, 3)`` [m] and ``J`` ``(nt, 3, n)`` with ``dp = J dx``.
    """
    p = ctx.frame_position(frame, rows)
    jac = ctx.frame_jacobian(frame, rows)
    if offset is None:
        return p.copy(), jac[:, :3].copy()
    r = np.einsum("tij,j->ti", ctx.frame_rotation(frame, rows), offset)
    # d(R o) = ω × (R o) = −[R o]× ω
    return p + r, jac[:, :3] - np.einsum("tij,tjn->tin", skew(r), jac[:, 3:])


def check_rotation(value: ArrayLike, what: str) -> Array:
    """``value`` as a ``(3, 3)`` rotation matrix, or :class:`InvalidInputError`."""
    rot = as_float_array(value, what, (3, 3))
    err = float(np.abs(rot.T @ rot - np.eye(3)).max())
    if err > _ROTATION_TOL or np.linalg.det(rot) <= 0:
        raise InvalidInputError(
            f"{what} must be a rotation matrix (orthonormal, det +1); "
            f"RᵀR deviates from I by {err:.2g}"
        )
    return rot


def unit_vector(value: ArrayLike, what: str) -> Array:
    """``value`` as a ``(3,)`` unit vector, or :class:`InvalidInputError` when it is zero."""
    v = as_float_array(value, what, (3,))
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise InvalidInputError(f"{what} must be a non-zero 3-vector, got {v.tolist()}")
    return v / norm


def _optional_offset(offset: ArrayLike | None, what: str) -> Array | None:
    return None if offset is None else as_float_array(offset, what, (3,))


def unique_frames(*frames: str) -> tuple[str, ...]:
    """The frame names in order, duplicates removed."""
    return tuple(dict.fromkeys(frames))


class RotationTarget:
    """A ``(3, 3)`` rotation-matrix target: a constant, or the name of an environment value."""

    def __init__(self, value: str | ArrayLike, what: str) -> None:
        self.what = what
        self.name: str | None = value if isinstance(value, str) else None
        self.const: Array | None = None if self.name is not None else check_rotation(value, what)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return {self.name: (3, 3)} if self.name is not None else {}

    def resolve(self, ctx: Context) -> Array:
        if self.name is not None:
            return check_rotation(ctx.env_value(self.name), f"{self.what} (y[{self.name!r}])")
        assert self.const is not None
        return self.const

    def describe(self) -> object:
        if self.name is not None:
            return self.name
        return None if self.const is None else self.const.tolist()


class FramePosition(Feature):
    """World position of a frame (or of a point fixed in it) minus a target, ``dim`` 3, order 0.

    ``φ = p_frame + R_frame · offset − target`` [m].

    Args:
        frame: name of the robot frame.
        target: ``(3,)`` world point [m], the name of a ``(3,)`` environment value, or ``None``
            (the origin, so ``φ`` is the position itself).
        offset: ``(3,)`` point in frame coordinates [m]; ``None`` is the frame origin.
        name: label for reports.
    """

    order = 0
    dim = 3

    def __init__(
        self,
        frame: str,
        target: str | ArrayLike | None = None,
        offset: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        self.frame = str(frame)
        self.target = Target(target, 3, "FramePosition target")
        self.offset = _optional_offset(offset, "FramePosition offset")
        self.name = name or f"position[{self.frame}]"

    def frames(self) -> tuple[str, ...]:
        return (self.frame,)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.target.env_spec()

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        p, jp = point_kinematics(ctx, self.frame, rows, self.offset)
        return p - self.target.resolve(ctx), jp[:, :, None, :]

    def describe(self) -> dict[str, object]:
        return {
            "type": "FramePosition",
            "name": self.name,
            "frame": self.frame,
            "target": self.target.describe(),
            "offset": None if self.offset is None else self.offset.tolist(),
        }


class FrameOrientation(Feature):
    """Orientation error of a frame w.r.t. a target rotation, ``dim`` 3, order 0.

    ``φ = log3(R_targetᵀ R)`` [rad]: the rotation vector taking the target to the frame,
    expressed in the target frame; zero exactly at the target. The Jacobian is
    ``Jlog3(R_err) Rᵀ J_ω``. Near a rotation error of π the log is not smooth; keep targets
    within reach or start near them.

    Args:
        frame: name of the robot frame.
        target: ``(3, 3)`` world rotation matrix, or the name of a ``(3, 3)`` environment value.
        name: label for reports.
    """

    order = 0
    dim = 3

    def __init__(self, frame: str, target: str | ArrayLike, name: str | None = None) -> None:
        self.frame = str(frame)
        self.target = RotationTarget(target, "FrameOrientation target")
        self.name = name or f"orientation[{self.frame}]"

    def frames(self) -> tuple[str, ...]:
        return (self.frame,)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.target.env_spec()

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        rot = ctx.frame_rotation(self.frame, rows)
        j_ang = ctx.frame_jacobian(self.frame, rows)[:, 3:]
        r_err = np.einsum("ji,tjk->tik", self.target.resolve(ctx), rot)
        nt = rows.size
        val = np.empty((nt, 3))
        jlog = np.empty((nt, 3, 3))
        for i in range(nt):  # pinocchio's log3/Jlog3 handle the small- and π-angle cases
            val[i] = pin.log3(r_err[i])
            jlog[i] = pin.Jlog3(r_err[i])
        # dR_err = R_err [Rᵀ ω]×, so d log3 = Jlog3(R_err) Rᵀ ω
        jac = np.einsum("tab,tcb,tcn->tan", jlog, rot, j_ang)
        return val, jac[:, :, None, :]

    def describe(self) -> dict[str, object]:
        return {
            "type": "FrameOrientation",
            "name": self.name,
            "frame": self.frame,
            "target": self.target.describe(),
        }


class FrameVectorAlignment(Feature):
    """Align an axis fixed in a frame with a world direction, order 0.

    Vector form (``dim`` 3): ``φ = R·axis − target``; scalar form (``dim`` 1, ``scalar=True``):
    ``φ = 1 − (R·axis)·target`` ∈ [0, 2]. Both are zero exactly when aligned. ``axis`` and
    ``target`` are normalised (an environment target when it is read).

    Args:
        frame: name of the robot frame.
        axis: ``(3,)`` direction in frame coordinates.
        target: ``(3,)`` world direction, or the name of a ``(3,)`` environment value.
        scalar: use the scalar form.
        name: label for reports.
    """

    order = 0

    def __init__(
        self,
        frame: str,
        axis: ArrayLike,
        target: str | ArrayLike,
        scalar: bool = False,
        name: str | None = None,
    ) -> None:
        self.frame = str(frame)
        self.axis = unit_vector(axis, "FrameVectorAlignment axis")
        if isinstance(target, str):
            self.target = Target(target, 3, "FrameVectorAlignment target")
        else:
            self.target = Target(unit_vector(target, "FrameVectorAlignment target"), 3, "")
        self.scalar = bool(scalar)
        self.dim = 1 if self.scalar else 3
        self.name = name or f"alignment[{self.frame}]"

    def frames(self) -> tuple[str, ...]:
        return (self.frame,)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.target.env_spec()

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        what = f"{self.name} target" + (f" (y[{self.target.name!r}])" if self.target.name else "")
        tgt = unit_vector(self.target.resolve(ctx), what)
        v = np.einsum("tij,j->ti", ctx.frame_rotation(self.frame, rows), self.axis)
        j_ang = ctx.frame_jacobian(self.frame, rows)[:, 3:]
        dv = -np.einsum("tij,tjn->tin", skew(v), j_ang)  # dv = ω × v
        if self.scalar:
            return (1.0 - v @ tgt)[:, None], -np.einsum("i,tin->tn", tgt, dv)[:, None, None, :]
        return v - tgt, dv[:, :, None, :]

    def describe(self) -> dict[str, object]:
        return {
            "type": "FrameVectorAlignment",
            "name": self.name,
            "frame": self.frame,
            "axis": self.axis.tolist(),
            "target": self.target.describe(),
            "scalar": self.scalar,
        }


class FrameLinearVelocity(Feature):
    """Finite-difference linear velocity of a frame origin minus a target, ``dim`` 3.

    ``order`` 1: ``φ = (p_t − p_{t−1})/τ − target`` [m/s]; ``order`` 2 gives the linear
    acceleration ``(p_t − 2p_{t−1} + p_{t−2})/τ² − target`` [m/s²].

    Args:
        frame: name of the robot frame.
        target: ``(3,)`` world vector, the name of a ``(3,)`` environment value, or ``None`` (0).
        order: 1 (velocity) or 2 (acceleration).
        name: label for reports.
    """

    dim = 3

    def __init__(
        self,
        frame: str,
        target: str | ArrayLike | None = None,
        order: int = 1,
        name: str | None = None,
    ) -> None:
        if order not in (1, 2):
            raise InvalidInputError(f"FrameLinearVelocity order must be 1 or 2, got {order}")
        self.frame = str(frame)
        self.order = order
        self.target = Target(target, 3, "FrameLinearVelocity target")
        kind = "velocity" if order == 1 else "acceleration"
        self.name = name or f"linear_{kind}[{self.frame}]"

    def frames(self) -> tuple[str, ...]:
        return (self.frame,)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.target.env_spec()

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        o = self.order
        c = difference_coefficients(o, ctx.tau)
        n = ctx.x.shape[1]
        val = -np.broadcast_to(self.target.resolve(ctx), (rows.size, 3)).copy()
        jac = np.empty((rows.size, 3, o + 1, n))
        for j in range(o + 1):
            r = rows - o + j
            val += c[j] * ctx.frame_position(self.frame, r)
            jac[:, :, j] = c[j] * ctx.frame_jacobian(self.frame, r)[:, :3]
        return val, jac

    def describe(self) -> dict[str, object]:
        return {
            "type": "FrameLinearVelocity",
            "name": self.name,
            "frame": self.frame,
            "order": self.order,
            "target": self.target.describe(),
        }


class RelativePosition(Feature):
    """Position of ``frame_a`` relative to ``frame_b`` minus a target, ``dim`` 3, order 0.

    ``φ = p_a − p_b − target`` (world coordinates) or, with ``in_frame_b``,
    ``φ = R_bᵀ (p_a − p_b) − target`` (coordinates of frame ``b``) [m].

    Args:
        frame_a: the frame whose position is measured.
        frame_b: the reference frame.
        target: ``(3,)`` vector [m], the name of a ``(3,)`` environment value, or ``None`` (0).
        in_frame_b: express the difference in frame ``b``'s coordinates.
        name: label for reports.
    """

    order = 0
    dim = 3

    def __init__(
        self,
        frame_a: str,
        frame_b: str,
        target: str | ArrayLike | None = None,
        in_frame_b: bool = False,
        name: str | None = None,
    ) -> None:
        self.frame_a = str(frame_a)
        self.frame_b = str(frame_b)
        self.target = Target(target, 3, "RelativePosition target")
        self.in_frame_b = bool(in_frame_b)
        self.name = name or f"relative_position[{self.frame_a}-{self.frame_b}]"

    def frames(self) -> tuple[str, ...]:
        return unique_frames(self.frame_a, self.frame_b)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.target.env_spec()

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        ja = ctx.frame_jacobian(self.frame_a, rows)
        jb = ctx.frame_jacobian(self.frame_b, rows)
        d = ctx.frame_position(self.frame_a, rows) - ctx.frame_position(self.frame_b, rows)
        jd = ja[:, :3] - jb[:, :3]
        if self.in_frame_b:
            rb = ctx.frame_rotation(self.frame_b, rows)
            # d(R_bᵀ d) = R_bᵀ dd − R_bᵀ (ω_b × d) = R_bᵀ (dd + [d]× ω_b)
            jd = np.einsum("tji,tjn->tin", rb, jd + np.einsum("tij,tjn->tin", skew(d), jb[:, 3:]))
            d = np.einsum("tji,tj->ti", rb, d)
        return d - self.target.resolve(ctx), jd[:, :, None, :]

    def describe(self) -> dict[str, object]:
        return {
            "type": "RelativePosition",
            "name": self.name,
            "frame_a": self.frame_a,
            "frame_b": self.frame_b,
            "target": self.target.describe(),
            "in_frame_b": self.in_frame_b,
        }
