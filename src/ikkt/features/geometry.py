"""Geometric features: planes and spheres, for contacts and collision avoidance.

Sign convention: the *inequality* features (:class:`HalfSpace`, :class:`SphereDistance`) are
written as ``g ≤ 0`` when the geometric condition holds (above the plane, spheres apart), ready
for the ``ineq`` constraint kind. :class:`PlaneDistance` is the signed distance itself, zero at
contact, for ``eq`` constraints (touch the plane) or costs.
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
    nonnegative,
    optional_point,
    parse_spheres,
    point_hessian,
    point_kinematics,
    point_position,
    scalar_target,
    unit_vector,
)
from .base import Array, Context, Feature, Target

_MIN_DISTANCE = 1e-9  # below this centre distance the direction is undefined; see SphereDistance


class PlaneDistance(Feature):
    """Signed distance of a frame point to the plane ``n·p = d``, ``dim`` 1, order 0.

    ``φ = n·p − d`` [m]: positive on the side the normal points to, zero on the plane. Use it as
    an equality for contacts (touch the table) or as a cost; for "stay above" use
    :class:`HalfSpace`.

    Args:
        robot: the robot.
        frame: name of the robot frame.
        normal: ``(3,)`` world plane normal (normalised here).
        offset: ``d`` [m], a float or the name of a ``(1,)`` environment value.
        offset_point: ``(3,)`` point in frame coordinates [m] (default: the frame origin).
        name: label for reports.
    """

    order = 0
    dim = 1

    def __init__(
        self,
        robot: Robot,
        frame: str,
        *,
        normal: ArrayLike,
        offset: str | float = 0.0,
        offset_point: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        cls = type(self).__name__
        self.frame = str(frame)
        self.use_frames(self.frame)
        self.normal = unit_vector(normal, f"{cls} normal")
        self.offset = scalar_target(offset, f"{cls} offset")
        self.offset_point = optional_point(offset_point, f"{cls} offset_point")
        self.name = name or f"{cls.lower()}[{self.frame}]"

    def _signed_distance(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        p, jp = point_kinematics(ctx, self.frame, rows, self.offset_point)
        d = float(np.asarray(self.offset.resolve(ctx)).reshape(-1)[0])
        return (p @ self.normal - d)[:, None], np.einsum("i,tin->tn", self.normal, jp)[:, None]

    def _offset(self, ctx: Context) -> float:
        return float(np.asarray(self.offset.resolve(ctx)).reshape(-1)[0])

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        p = point_position(ctx, self.frame, rows, self.offset_point)
        return (p @ self.normal - self._offset(ctx))[:, None]

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        val, jac = self._signed_distance(ctx, rows)
        return val, jac[:, :, None, :]

    def curvature(self, ctx: Context, rows: NDArray[np.intp], weights: Array) -> Array | None:
        p = point_position(ctx, self.frame, rows, self.offset_point)
        return point_hessian(ctx, self.frame, rows, p, weights[:, :1] * self.normal)


class HalfSpace(PlaneDistance):
    """Keep a frame point above the plane ``n·p = d``, as an inequality ``g ≤ 0``.

    ``g = (d + margin) − n·p`` [m]: ``g ≤ 0`` exactly when the point is at least ``margin`` on
    the normal's side of the plane. (``g = 0`` at ``margin = 0`` is contact; for a contact
    equality prefer :class:`PlaneDistance`, whose value is the signed distance ``n·p − d``.)

    Args:
        robot: the robot.
        frame: name of the robot frame.
        normal: ``(3,)`` world plane normal pointing into the allowed side (normalised here).
        offset: ``d`` [m], a float or the name of a ``(1,)`` environment value.
        margin: clearance [m] required above the plane.
        offset_point: ``(3,)`` point in frame coordinates [m] (default: the frame origin).
        name: label for reports.
    """

    def __init__(
        self,
        robot: Robot,
        frame: str,
        *,
        normal: ArrayLike,
        offset: str | float = 0.0,
        margin: float = 0.0,
        offset_point: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(
            robot, frame, normal=normal, offset=offset, offset_point=offset_point, name=name
        )
        self.margin = float(as_float_array(margin, "HalfSpace margin", ()))

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        return self.margin - super().values(ctx, rows)

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        val, jac = self._signed_distance(ctx, rows)
        return self.margin - val, -jac[:, :, None, :]

    def curvature(self, ctx: Context, rows: NDArray[np.intp], weights: Array) -> Array | None:
        return super().curvature(ctx, rows, -weights)


class SphereDistance(Feature):
    """Sphere–sphere collision avoidance as inequalities ``g ≤ 0``, order 0.

    Robot spheres ``i`` (:class:`~ikkt.features.Sphere`: a frame, a radius and a centre offset in
    that frame) have world centres ``c_i``; the other sphere is attached to a robot frame
    (``other``, centre its origin plus ``R·offset_b``) or fixed at a world point / environment
    value (``center``). For every robot sphere

        ``g_i = (r_i + r_b + margin) − ‖c_i − c_b‖``  [m],

    so ``g_i ≤ 0`` means the spheres are at least ``margin`` apart. ``dim`` is the number of
    robot spheres. When two centres coincide (``‖c_i − c_b‖ < 1e-9`` m) the gradient direction
    is undefined; the Jacobian then uses the world x axis, so values and Jacobians stay finite.

    Args:
        robot: the robot.
        spheres: the robot spheres: a :class:`Sphere`, a ``(frame, radius[, offset])`` tuple,
            or a list of them.
        center: ``(3,)`` world centre [m] or the name of a ``(3,)`` environment value (give
            exactly one of ``center`` and ``other``).
        other: robot frame carrying the other sphere.
        radius_b: radius [m] of the other sphere.
        offset_b: ``(3,)`` centre of the other sphere in ``other``'s coordinates [m].
        margin: required clearance [m].
        name: label for reports.
    """

    order = 0

    def __init__(
        self,
        robot: Robot,
        spheres: SphereSpec | Sequence[SphereSpec],
        *,
        center: str | ArrayLike | None = None,
        other: str | None = None,
        radius_b: float = 0.0,
        offset_b: ArrayLike | None = None,
        margin: float = 0.0,
        name: str | None = None,
    ) -> None:
        self.spheres = parse_spheres(spheres, "SphereDistance")
        if (other is None) == (center is None):
            raise InvalidInputError(
                "SphereDistance: give exactly one of other (a robot frame) or center "
                "(a world point or environment name)"
            )
        if offset_b is not None and other is None:
            raise InvalidInputError("SphereDistance offset_b needs other (a robot frame)")
        self.other = None if other is None else str(other)
        self.use_frames(*(s.frame for s in self.spheres), *(() if other is None else (other,)))
        self.center = None if center is None else Target(center, 3, "SphereDistance center")
        self.offset_b = optional_point(offset_b, "SphereDistance offset_b")
        self.radius_b = nonnegative(radius_b, "SphereDistance radius_b")
        self.margin = float(as_float_array(margin, "SphereDistance margin", ()))
        self.dim = len(self.spheres)
        what = self.other if self.other is not None else "point"
        frames = ",".join(s.frame for s in self.spheres)
        self.name = name or f"sphere_distance[{frames}-{what}]"

    def _other(
        self, ctx: Context, rows: NDArray[np.intp], jacobian: bool
    ) -> tuple[Array, Array | None]:
        """The other sphere's centre — ``(3,)`` when fixed, ``(nt, 3)`` on a robot frame — and,
        with ``jacobian`` on a robot frame, its ``(nt, 3, n)`` Jacobian (else ``None``: zero
        or not asked for)."""
        if self.other is None:
            assert self.center is not None
            return self.center.resolve(ctx), None
        if not jacobian:
            return point_position(ctx, self.other, rows, self.offset_b), None
        return point_kinematics(ctx, self.other, rows, self.offset_b)

    def _radii(self) -> Array:
        """``(S,)`` the summed radii and margin (read-only; rebuilt when they change)."""
        key = (tuple(sph.radius for sph in self.spheres), self.radius_b, self.margin)
        hit = self.__dict__.get("_radii_cache")
        if hit is None or hit[0] != key:
            radii = np.array(key[0]) + self.radius_b + self.margin
            radii.flags.writeable = False
            hit = self.__dict__["_radii_cache"] = (key, radii)
        out: Array = hit[1]
        return out

    def _centres(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        """``(nt, S, 3)`` world centres of the robot spheres."""
        ca = np.empty((rows.size, len(self.spheres), 3))
        for k, sph in enumerate(self.spheres):
            ca[:, k] = point_position(ctx, sph.frame, rows, sph.offset, copy=False)
        return ca

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        cb, _ = self._other(ctx, rows, jacobian=False)
        ca = self._centres(ctx, rows)
        diff = ca - (cb if cb.ndim == 1 else cb[:, None, :])  # (nt, S, 3)
        dist = _norms(diff)
        ctx.memo[id(self)] = (rows, ca, diff, dist)  # for compute in the same context
        return self._radii() - dist

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        nt, n = rows.size, ctx.x.shape[1]
        cb, jb = self._other(ctx, rows, jacobian=True)
        memo = ctx.memo.get(id(self))
        if memo is not None and memo[0] is rows:  # values() ran on these rows: reuse
            ca, diff, dist = memo[1:]
        else:
            ca = self._centres(ctx, rows)
            diff = ca - (cb if cb.ndim == 1 else cb[:, None, :])  # (nt, S, 3)
            dist = _norms(diff)
        u = np.zeros_like(diff)
        u[..., 0] = 1.0  # fallback direction at coincident centres
        np.divide(diff, dist[..., None], out=u, where=(dist >= _MIN_DISTANCE)[..., None])
        jac = np.empty((nt, len(self.spheres), 1, n))
        for k, sph in enumerate(self.spheres):
            if sph.offset is None:
                ja = ctx.frame_linear_jacobian(sph.frame, rows)
            else:
                ja = ctx.point_jacobian(sph.frame, rows, ca[:, k])
            if jb is not None:
                ja = ja - jb
            jac[:, k, 0] = np.einsum("ti,tin->tn", u[:, k], ja)
        np.negative(jac, out=jac)
        return self._radii() - dist, jac

    def curvature(self, ctx: Context, rows: NDArray[np.intp], weights: Array) -> Array | None:
        """``∇²g = −J_dᵀ (I − uuᵀ)/‖d‖ J_d − Σ_c u_c ∇²d_c`` for ``d = c_a − c_b``, weighted."""
        nt, n = rows.size, ctx.x.shape[1]
        cb, jb = self._other(ctx, rows, jacobian=True)
        out = np.zeros((nt, n, n))
        for k, sph in enumerate(self.spheres):
            w = weights[:, k]
            if not np.any(w):
                continue
            ca, ja = point_kinematics(ctx, sph.frame, rows, sph.offset)
            diff = ca - cb
            dist = np.maximum(np.linalg.norm(diff, axis=1), _MIN_DISTANCE)
            u = diff / dist[:, None]
            jd = ja if jb is None else ja - jb
            proj = (np.eye(3) - u[:, :, None] * u[:, None, :]) * (w / dist)[:, None, None]
            out -= np.einsum("tcn,tcd,tdm->tnm", jd, proj, jd)
            ha = point_hessian(ctx, sph.frame, rows, ca, w[:, None] * u)
            if ha is None:
                return None
            out -= ha
            if self.other is not None:
                hb = point_hessian(ctx, self.other, rows, cb, w[:, None] * u)
                if hb is None:
                    return None
                out += hb
        return out


def _norms(diff: Array) -> Array:
    """``‖diff‖`` over the last axis (length 3): the sum of squares of
    :func:`numpy.linalg.norm` in the same order, without its reduction over a short axis."""
    sq = diff * diff
    total = sq[..., 0] + sq[..., 1]
    total += sq[..., 2]
    return np.sqrt(total)
