"""Contact geometry features: clearance from a box, coordinates relative to an axis.

These describe objects that live in the environment ``y`` (their poses change from one problem
instance to the next), so every pose is read from ``y`` by name or given as a constant:

* :class:`BoxClearance` keeps robot points out of an oriented box (inequality ``g ≤ 0``), e.g.
  the hand before it touches the box it will push.
* :class:`AxisCoordinates` expresses a robot point in the coordinates of a line (origin and
  direction from ``y``), e.g. the hand's progress along a drawer's axis and its deviation from
  that axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..checks import as_float_array
from ..errors import InvalidInputError
from ..robot import Robot
from ._shared import (
    SphereSpec,
    optional_point,
    parse_spheres,
    point_hessian,
    point_kinematics,
    point_position,
    rotation_target,
    unit_vector,
)
from .base import Array, Context, Feature, Target

AXIS_COMPONENTS = ("along", "side", "up")


def axis_frame(axis: ArrayLike) -> Array:
    """``(3, 3)`` orthonormal columns ``[a, s, u]`` of the frame of a line direction.

    ``a`` is the normalised axis, ``s = normalize(ẑ × a)`` is horizontal and orthogonal to it
    ("side"), and ``u = a × s`` completes the right-handed frame ("up"; it is the world z axis
    when ``a`` is horizontal). For a vertical axis ``s`` is the world x axis.

    Args:
        axis: ``(3,)`` non-zero direction.

    Raises:
        InvalidInputError: a zero axis.
    """
    a = unit_vector(axis, "axis")
    s = np.cross([0.0, 0.0, 1.0], a)
    ns = float(np.linalg.norm(s))
    s = s / ns if ns >= 1e-9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(a, s)
    return np.column_stack([a, s, u])


class AxisCoordinates(Feature):
    """Coordinates of a frame point in the frame of a line, minus a target, order 0.

    With the line's origin ``o`` and frame ``[a, s, u] =`` :func:`axis_frame` ``(axis)``,
    ``φ = [a, s, u][:, components]ᵀ (p − o) − target`` [m]: ``"along"`` is the progress along
    the axis, ``"side"`` and ``"up"`` the two deviations from the line (horizontal and
    vertical when the axis is horizontal). Used for the drawer: contact features keep the hand on
    the drawer's axis, and the progress along it measures how far the drawer was pushed.

    Args:
        robot: the robot.
        frame: name of the robot frame.
        origin: ``(3,)`` world point [m] on the line, or the name of a ``(3,)`` environment value.
        axis: ``(3,)`` world direction, or the name of a ``(3,)`` environment value.
        components: which of ``"along"``, ``"side"``, ``"up"`` to return, in that order of
            the output rows.
        target: ``(len(components),)`` values [m], the name of an environment value, or
            ``None`` (0).
        offset_point: ``(3,)`` point in frame coordinates [m] (default: the frame origin).
        name: label for reports.
    """

    order = 0

    def __init__(
        self,
        robot: Robot,
        frame: str,
        *,
        origin: str | ArrayLike,
        axis: str | ArrayLike,
        components: Sequence[str] | str = AXIS_COMPONENTS,
        target: str | ArrayLike | None = None,
        offset_point: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        comps = [components] if isinstance(components, str) else list(components)
        if (
            not comps
            or any(c not in AXIS_COMPONENTS for c in comps)
            or len(set(comps)) < len(comps)
        ):
            raise InvalidInputError(
                f"AxisCoordinates components must be distinct names from {AXIS_COMPONENTS}, "
                f"got {components!r}"
            )
        self.frame = str(frame)
        self.use_frames(self.frame)
        self.components = tuple(comps)
        self._idx = [AXIS_COMPONENTS.index(c) for c in comps]
        self.dim = len(comps)
        self.origin = Target(origin, 3, "AxisCoordinates origin")
        # a constant axis is normalised once here; an environment axis by axis_frame()
        self.axis = Target(
            axis if isinstance(axis, str) else unit_vector(axis, "AxisCoordinates axis"),
            3,
            "AxisCoordinates axis",
        )
        self.target = Target(target, self.dim, "AxisCoordinates target")
        self.offset_point = optional_point(offset_point, "AxisCoordinates offset_point")
        self.name = name or f"axis_coordinates[{self.frame}]"

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        basis = axis_frame(self.axis.resolve(ctx))[:, self._idx]  # (3, dim)
        p = point_position(ctx, self.frame, rows, self.offset_point)
        return (p - self.origin.resolve(ctx)) @ basis - self.target.resolve(ctx)

    def curvature(self, ctx: Context, rows: NDArray[np.intp], weights: Array) -> Array | None:
        basis = axis_frame(self.axis.resolve(ctx))[:, self._idx]  # (3, dim)
        p = point_position(ctx, self.frame, rows, self.offset_point)
        return point_hessian(ctx, self.frame, rows, p, weights @ basis.T)

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        basis = axis_frame(self.axis.resolve(ctx))[:, self._idx]  # (3, dim)
        p, jp = point_kinematics(ctx, self.frame, rows, self.offset_point)
        val = (p - self.origin.resolve(ctx)) @ basis - self.target.resolve(ctx)
        jac = np.einsum("ic,tin->tcn", basis, jp)
        return val, jac[:, :, None, :]


class BoxClearance(Feature):
    """Keep spheres on the robot out of an oriented box, as inequalities ``g ≤ 0``, order 0.

    The box has centre ``c``, rotation ``R`` (its axes in world coordinates) and half extents
    ``e``. For every robot sphere ``i`` (centre ``p_i`` = a point fixed in a robot frame, radius
    ``r_i``), with the signed distance ``sd`` of ``p_i`` to the box (negative inside)::

        g_i = (r_i + margin) − sd(p_i)   [m],

    so ``g_i ≤ 0`` means the sphere is at least ``margin`` away from the box. Outside the box
    ``sd`` is the Euclidean distance to the box (continuously differentiable); inside it is minus
    the distance to the nearest face, whose normal gives the gradient.

    Args:
        robot: the robot.
        spheres: the robot spheres: a :class:`~ikkt.features.Sphere`, a
            ``(frame, radius[, offset])`` tuple, or a list of them.
        center: ``(3,)`` box centre [m] or the name of a ``(3,)`` environment value.
        rotation: ``(3, 3)`` box rotation or the name of a ``(3, 3)`` environment value.
        half_extents: ``(3,)`` half side lengths [m] along the box axes (all > 0).
        margin: required clearance [m].
        name: label for reports.
    """

    order = 0

    def __init__(
        self,
        robot: Robot,
        spheres: SphereSpec | Sequence[SphereSpec],
        *,
        center: str | ArrayLike,
        rotation: str | ArrayLike,
        half_extents: ArrayLike,
        margin: float = 0.0,
        name: str | None = None,
    ) -> None:
        self.spheres = parse_spheres(spheres, "BoxClearance")
        self.use_frames(*(s.frame for s in self.spheres))
        self.center = Target(center, 3, "BoxClearance center")
        self.rotation = rotation_target(rotation, "BoxClearance rotation")
        self.half_extents = as_float_array(half_extents, "BoxClearance half_extents", (3,))
        if np.any(self.half_extents <= 0):
            raise InvalidInputError(
                f"BoxClearance half_extents must be > 0, got {self.half_extents.tolist()}"
            )
        self.margin = float(as_float_array(margin, "BoxClearance margin", ()))
        self.dim = len(self.spheres)
        self.name = name or f"box_clearance[{','.join(s.frame for s in self.spheres)}]"

    def signed_distance(self, q: Array) -> tuple[Array, Array]:
        """Signed distance of points ``q`` ``(nt, 3)`` in box coordinates, and its gradient.

        Returns:
            ``sd`` ``(nt,)`` [m] and ``grad`` ``(nt, 3)`` (box coordinates, unit length).
        """
        e = self.half_extents
        u = np.abs(q) - e
        outside = np.maximum(u, 0.0)
        dist_out = np.linalg.norm(outside, axis=1)
        sgn = np.where(q >= 0, 1.0, -1.0)
        grad = np.zeros_like(q)
        is_out = dist_out > 0
        grad[is_out] = sgn[is_out] * outside[is_out] / dist_out[is_out, None]
        inside = ~is_out
        k = np.argmax(u, axis=1)
        ii = np.nonzero(inside)[0]
        grad[ii, k[ii]] = sgn[ii, k[ii]]
        sd = np.where(is_out, dist_out, np.max(u, axis=1))
        return sd, grad

    def distance_hessian(self, q: Array, distance: tuple[Array, Array] | None = None) -> Array:
        """``(nt, 3, 3)`` Hessians of :meth:`signed_distance` at points ``q`` (box
        coordinates): ``(D − ĝĝᵀ)/sd`` outside (``D`` selects the axes beyond the faces, ``ĝ``
        the gradient), 0 inside (minus the distance to the nearest face is linear there).
        ``distance``: :meth:`signed_distance` at ``q`` when the caller has it already."""
        sd, grad = self.signed_distance(q) if distance is None else distance
        out = np.zeros((q.shape[0], 3, 3))
        beyond = np.abs(q) > self.half_extents
        ii = np.flatnonzero(sd > 0)
        d = np.zeros((ii.size, 3, 3))
        d[:, [0, 1, 2], [0, 1, 2]] = beyond[ii]
        g = grad[ii]
        out[ii] = (d - g[:, :, None] * g[:, None, :]) / sd[ii, None, None]
        return out

    def curvature(self, ctx: Context, rows: NDArray[np.intp], weights: Array) -> Array | None:
        c = self.center.resolve(ctx)
        rot = self.rotation.resolve(ctx)
        out = None
        for k, sph in enumerate(self.spheres):
            p, jp = point_kinematics(ctx, sph.frame, rows, sph.offset)
            q = (p - c) @ rot
            distance = self.signed_distance(q)
            w = weights[:, k]
            h = ctx.point_hessian(sph.frame, rows, p, -w[:, None] * (distance[1] @ rot.T))
            if h is None:
                return None
            hw = rot @ self.distance_hessian(q, distance) @ rot.T  # world coordinates
            h = h - w[:, None, None] * (np.swapaxes(jp, 1, 2) @ (hw @ jp))
            out = h if out is None else out + h
        return out

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        c = self.center.resolve(ctx)
        rot = self.rotation.resolve(ctx)
        val = np.empty((rows.size, self.dim))
        for k, sph in enumerate(self.spheres):
            p = point_position(ctx, sph.frame, rows, sph.offset)
            val[:, k] = sph.radius + self.margin - self.signed_distance((p - c) @ rot)[0]
        return val

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        nt, n = rows.size, ctx.x.shape[1]
        c = self.center.resolve(ctx)
        rot = self.rotation.resolve(ctx)
        val = np.empty((nt, self.dim))
        jac = np.empty((nt, self.dim, 1, n))
        for k, sph in enumerate(self.spheres):
            p, jp = point_kinematics(ctx, sph.frame, rows, sph.offset)
            sd, grad = self.signed_distance((p - c) @ rot)
            val[:, k] = sph.radius + self.margin - sd
            jac[:, k, 0] = -np.einsum("ti,tin->tn", grad @ rot.T, jp)
        return val, jac
