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

from .._validate import as_float_array
from ..errors import InvalidInputError
from .base import Array, Context, Feature, Target
from .frame import point_kinematics, unique_frames, unit_vector

_MIN_DISTANCE = 1e-9  # below this centre distance the direction is undefined; see SphereDistance


def _scalar_target(value: str | float, what: str) -> Target:
    """A scalar target (a float or the name of a ``(1,)`` environment value)."""
    if isinstance(value, str):
        return Target(value, 1, what)
    return Target(as_float_array(value, what, ()).reshape(1), 1, what)


class PlaneDistance(Feature):
    """Signed distance of a frame point to the plane ``n·p = d``, ``dim`` 1, order 0.

    ``φ = n·p − d`` [m]: positive on the side the normal points to, zero on the plane. Use it as
    an equality for contacts (touch the table) or as a cost; for "stay above" use
    :class:`HalfSpace`.

    Args:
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
        frame: str,
        normal: ArrayLike,
        offset: str | float = 0.0,
        offset_point: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        cls = type(self).__name__
        self.frame = str(frame)
        self.normal = unit_vector(normal, f"{cls} normal")
        self.offset = _scalar_target(offset, f"{cls} offset")
        self.offset_point = (
            None
            if offset_point is None
            else as_float_array(offset_point, f"{cls} offset_point", (3,))
        )
        self.name = name or f"{cls.lower()}[{self.frame}]"

    def frames(self) -> tuple[str, ...]:
        return (self.frame,)

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.offset.env_spec()

    def _signed_distance(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        p, jp = point_kinematics(ctx, self.frame, rows, self.offset_point)
        d = float(np.asarray(self.offset.resolve(ctx)).reshape(-1)[0])
        return (p @ self.normal - d)[:, None], np.einsum("i,tin->tn", self.normal, jp)[:, None]

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        val, jac = self._signed_distance(ctx, rows)
        return val, jac[:, :, None, :]

    def describe(self) -> dict[str, object]:
        return {
            "type": type(self).__name__,
            "name": self.name,
            "frame": self.frame,
            "normal": self.normal.tolist(),
            "offset": self.offset.describe(),
            "offset_point": None if self.offset_point is None else self.offset_point.tolist(),
        }


class HalfSpace(PlaneDistance):
    """Keep a frame point above the plane ``n·p = d``, as an inequality ``g ≤ 0``.

    ``g = (d + margin) − n·p`` [m]: ``g ≤ 0`` exactly when the point is at least ``margin`` on
    the normal's side of the plane. (``g = 0`` at ``margin = 0`` is contact; for a contact
    equality prefer :class:`PlaneDistance`, whose value is the signed distance ``n·p − d``.)

    Args:
        frame: name of the robot frame.
        normal: ``(3,)`` world plane normal pointing into the allowed side (normalised here).
        offset: ``d`` [m], a float or the name of a ``(1,)`` environment value.
        margin: clearance [m] required above the plane.
        offset_point: ``(3,)`` point in frame coordinates [m] (default: the frame origin).
        name: label for reports.
    """

    def __init__(
        self,
        frame: str,
        normal: ArrayLike,
        offset: str | float = 0.0,
        margin: float = 0.0,
        offset_point: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(frame, normal, offset, offset_point, name)
        self.margin = float(as_float_array(margin, "HalfSpace margin", ()))

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        val, jac = self._signed_distance(ctx, rows)
        return self.margin - val, -jac[:, :, None, :]

    def describe(self) -> dict[str, object]:
        return {**super().describe(), "margin": self.margin}


class SphereDistance(Feature):
    """Sphere–sphere collision avoidance as inequalities ``g ≤ 0``, order 0.

    Robot spheres ``i`` have centres ``c_i = p_{frame_i} + R_{frame_i} · offset_i``; the other
    sphere is attached to a robot frame (``other``, centre its origin plus ``R·offset_b``) or
    fixed at a world point / environment value (``center``). For every robot sphere

        ``g_i = (r_i + r_b + margin) − ‖c_i − c_b‖``  [m],

    so ``g_i ≤ 0`` means the spheres are at least ``margin`` apart. ``dim`` is the number of
    robot spheres. When two centres coincide (``‖c_i − c_b‖ < 1e-9`` m) the gradient direction
    is undefined; the Jacobian then uses the world x axis, so values and Jacobians stay finite.

    Args:
        frame_a: the robot frame carrying the sphere, or a list of ``(frame, radius)`` or
            ``(frame, radius, offset)`` tuples for several robot spheres (then leave
            ``radius_a`` and ``offset_a`` at ``None``).
        radius_a: radius [m] of the robot sphere (single-sphere form).
        other: robot frame carrying the other sphere, or ``None`` to use ``center``.
        radius_b: radius [m] of the other sphere.
        center: ``(3,)`` world centre [m] or the name of a ``(3,)`` environment value (only
            when ``other`` is ``None``).
        margin: required clearance [m].
        offset_a: ``(3,)`` centre of the robot sphere in ``frame_a`` coordinates [m].
        offset_b: ``(3,)`` centre of the other sphere in ``other``'s coordinates [m].
        name: label for reports.
    """

    order = 0

    def __init__(
        self,
        frame_a: str | Sequence[tuple[str, float] | tuple[str, float, ArrayLike | None]],
        radius_a: float | None = None,
        other: str | None = None,
        radius_b: float = 0.0,
        center: str | ArrayLike | None = None,
        margin: float = 0.0,
        offset_a: ArrayLike | None = None,
        offset_b: ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        if isinstance(frame_a, str):
            if radius_a is None:
                raise InvalidInputError("SphereDistance needs radius_a for the sphere on frame_a")
            specs: list[tuple] = [(frame_a, radius_a, offset_a)]
        else:
            if radius_a is not None or offset_a is not None:
                raise InvalidInputError(
                    "SphereDistance: with a list of robot spheres give each radius and offset in "
                    "the list, not radius_a/offset_a"
                )
            specs = [tuple(s) for s in frame_a]
            if not specs:
                raise InvalidInputError("SphereDistance needs at least one robot sphere")
        self.sphere_frames: list[str] = []
        radii: list[float] = []
        self.sphere_offsets: list[Array | None] = []
        for k, spec in enumerate(specs):
            if len(spec) not in (2, 3) or not isinstance(spec[0], str):
                raise InvalidInputError(
                    f"SphereDistance sphere {k} must be (frame, radius) or (frame, radius, offset),"
                    f" got {spec!r}"
                )
            off = spec[2] if len(spec) == 3 else None
            self.sphere_frames.append(spec[0])
            radii.append(self._radius(spec[1], f"SphereDistance radius of sphere {k}"))
            self.sphere_offsets.append(
                None if off is None else as_float_array(off, f"SphereDistance offset {k}", (3,))
            )
        self.radii = np.array(radii)
        if (other is None) == (center is None):
            raise InvalidInputError(
                "SphereDistance: give exactly one of other (a robot frame) or center "
                "(a world point or environment name)"
            )
        self.other = None if other is None else str(other)
        self.center = None if center is None else Target(center, 3, "SphereDistance center")
        if offset_b is not None and other is None:
            raise InvalidInputError("SphereDistance offset_b needs other (a robot frame)")
        self.offset_b = (
            None if offset_b is None else as_float_array(offset_b, "SphereDistance offset_b", (3,))
        )
        self.radius_b = self._radius(radius_b, "SphereDistance radius_b")
        self.margin = float(as_float_array(margin, "SphereDistance margin", ()))
        self.dim = len(self.sphere_frames)
        what = self.other if self.other is not None else "point"
        self.name = name or f"sphere_distance[{','.join(self.sphere_frames)}-{what}]"

    @staticmethod
    def _radius(value: float, what: str) -> float:
        r = float(as_float_array(value, what, ()))
        if r < 0:
            raise InvalidInputError(f"{what} must be ≥ 0, got {r}")
        return r

    def frames(self) -> tuple[str, ...]:
        return unique_frames(*self.sphere_frames, *(() if self.other is None else (self.other,)))

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.center.env_spec() if self.center is not None else {}

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        nt, n = rows.size, ctx.x.shape[1]
        if self.other is not None:
            cb, jb = point_kinematics(ctx, self.other, rows, self.offset_b)
        else:
            assert self.center is not None
            cb, jb = np.broadcast_to(self.center.resolve(ctx), (nt, 3)), np.zeros((nt, 3, n))
        val = np.empty((nt, self.dim))
        jac = np.empty((nt, self.dim, 1, n))
        for k, (frame, off) in enumerate(zip(self.sphere_frames, self.sphere_offsets, strict=True)):
            ca, ja = point_kinematics(ctx, frame, rows, off)
            diff = ca - cb
            dist = np.linalg.norm(diff, axis=1)
            safe = dist >= _MIN_DISTANCE
            u = np.zeros((nt, 3))
            u[:, 0] = 1.0  # fallback direction at coincident centres
            u[safe] = diff[safe] / dist[safe, None]
            val[:, k] = self.radii[k] + self.radius_b + self.margin - dist
            jac[:, k, 0] = -np.einsum("ti,tin->tn", u, ja - jb)
        return val, jac

    def describe(self) -> dict[str, object]:
        return {
            "type": "SphereDistance",
            "name": self.name,
            "spheres": [
                [f, float(r), None if o is None else o.tolist()]
                for f, r, o in zip(self.sphere_frames, self.radii, self.sphere_offsets, strict=True)
            ],
            "other": self.other,
            "radius_b": self.radius_b,
            "center": None if self.center is None else self.center.describe(),
            "offset_b": None if self.offset_b is None else self.offset_b.tolist(),
            "margin": self.margin,
        }
