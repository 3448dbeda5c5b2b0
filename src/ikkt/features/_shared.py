"""Spatial helpers shared by the feature families: points on frames, rotations, spheres."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._spatial import rotation_defect
from ..checks import as_float_array
from ..errors import InvalidInputError
from .base import Array, Context, Target

_ROTATION_TOL = 1e-6


def point_position(
    ctx: Context, frame: str, rows: NDArray[np.intp], offset: Array | None, copy: bool = True
) -> Array:
    """``(nt, 3)`` world positions [m] of a point fixed in ``frame`` (``offset`` in frame
    coordinates, ``None`` for the origin) — the values half of :func:`point_kinematics`.
    ``copy=False``: the frame origin may be returned as the kinematics' own array (to be
    read, not modified)."""
    p = ctx.frame_position(frame, rows)
    if offset is None:
        return p.copy() if copy else p
    return p + np.einsum("tij,j->ti", ctx.frame_rotation(frame, rows), offset)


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
    p = point_position(ctx, frame, rows, offset)
    if offset is None:
        return p, ctx.frame_linear_jacobian(frame, rows).copy()
    return p, ctx.point_jacobian(frame, rows, p)


def point_hessian(
    ctx: Context, frame: str, rows: NDArray[np.intp], point: Array, weights: Array
) -> Array | None:
    """``(nt, n, n)`` Hessians of ``Σ_c weights[:, c]·p_c`` for the world points ``point``
    ``(nt, 3)`` fixed in ``frame``, or ``None`` when the kinematics cannot give them."""
    return ctx.point_hessian(frame, rows, point, weights)


def check_rotation(value: ArrayLike, what: str) -> Array:
    """``value`` as a ``(3, 3)`` rotation matrix, or :class:`InvalidInputError`."""
    rot = as_float_array(value, what, (3, 3))
    why = rotation_defect(rot, _ROTATION_TOL)
    if why is not None:
        raise InvalidInputError(f"{what} must be a rotation matrix (orthonormal, det +1); {why}")
    return rot


def unit_vector(value: ArrayLike, what: str) -> Array:
    """``value`` as a ``(3,)`` unit vector, or :class:`InvalidInputError` when it is zero."""
    v = as_float_array(value, what, (3,))
    norm = float(np.linalg.norm(v))
    if norm < 1e-12:
        raise InvalidInputError(f"{what} must be a non-zero 3-vector, got {v.tolist()}")
    return v / norm


def rotation_target(value: str | ArrayLike, what: str) -> Target:
    """A ``(3, 3)`` rotation target (checked when given and when read from ``y``)."""
    return Target(value, (3, 3), what, check_rotation)


def direction_target(value: str | ArrayLike, what: str) -> Target:
    """A ``(3,)`` direction target, normalised (when given and when read from ``y``)."""
    return Target(value, 3, what, unit_vector)


def scalar_target(value: str | float, what: str) -> Target:
    """A scalar target (a float or the name of a ``(1,)`` environment value)."""
    if isinstance(value, str):
        return Target(value, 1, what)
    return Target(as_float_array(value, what, ()).reshape(1), 1, what)


def optional_point(value: ArrayLike | None, what: str) -> Array | None:
    """A ``(3,)`` point [m] or ``None``."""
    return None if value is None else as_float_array(value, what, (3,))


def nonnegative(value: float, what: str) -> float:
    """A finite float ≥ 0, or :class:`InvalidInputError`."""
    v = float(as_float_array(value, what, ()))
    if v < 0:
        raise InvalidInputError(f"{what} must be ≥ 0, got {v}")
    return v


@dataclass(frozen=True)
class Sphere:
    """A sphere fixed to a robot frame, for collision and clearance features.

    Attributes:
        frame: the robot frame carrying the sphere.
        radius: radius [m] (≥ 0).
        offset: ``(3,)`` centre in frame coordinates [m], or ``None`` for the frame origin.
    """

    frame: str
    radius: float
    offset: Array | None = None

    def describe(self) -> list[object]:
        """``[frame, radius, offset or None]`` (the tuple form the constructors accept)."""
        return [self.frame, self.radius, None if self.offset is None else self.offset.tolist()]


SphereSpec = Sphere | tuple[str, float] | tuple[str, float, ArrayLike | None]


def parse_spheres(spheres: SphereSpec | Sequence[SphereSpec], what: str) -> list[Sphere]:
    """Spheres from a :class:`Sphere`, a ``(frame, radius[, offset])`` tuple, or a list of them.

    Raises:
        InvalidInputError: no sphere, a malformed entry, or a negative radius.
    """
    if isinstance(spheres, Sphere) or (
        isinstance(spheres, tuple) and spheres and isinstance(spheres[0], str)
    ):
        items: list[object] = [spheres]
    else:
        try:
            items = list(spheres)  # type: ignore[arg-type]
        except TypeError:
            raise InvalidInputError(
                f"{what}: spheres must be (frame, radius[, offset]) tuples, got {spheres!r}"
            ) from None
    if not items:
        raise InvalidInputError(f"{what} needs at least one robot sphere")
    out = []
    for k, spec in enumerate(items):
        if isinstance(spec, Sphere):
            spec = (spec.frame, spec.radius, spec.offset)
        if not isinstance(spec, (tuple, list)) or len(spec) not in (2, 3):
            raise InvalidInputError(
                f"{what} sphere {k} must be (frame, radius) or (frame, radius, offset), "
                f"got {spec!r}"
            )
        if not isinstance(spec[0], str):
            raise InvalidInputError(f"{what} sphere {k}: the frame must be a name, got {spec[0]!r}")
        offset = spec[2] if len(spec) == 3 else None
        out.append(
            Sphere(
                spec[0],
                nonnegative(spec[1], f"{what} radius of sphere {k}"),
                optional_point(offset, f"{what} offset of sphere {k}"),
            )
        )
    return out
