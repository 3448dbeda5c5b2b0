"""Environment shapes for the viewer: a small vocabulary of plain dicts (positions in metres).

Every shape is a dict with a ``"kind"`` and kind-specific keys; all kinds accept ``"color"`` (a
name such as ``"tab:green"``/``"peru"``, a grey level string ``"0.5"``, ``"#rrggbb"``, or an
RGB tuple of floats in [0, 1] or ints in 0..255), ``"alpha"`` (opacity in [0, 1]) and
``"label"`` (the name shown in the viewer's scene tree). The kinds are those of
:mod:`ikkt.experiments.plots`, so the experiments' scene functions feed both:

=========  =================================================================================
kind       keys
=========  =================================================================================
box        ``center`` (3,), ``rotation`` (3, 3) (default identity; its columns are the box
           axes), ``size`` (3,) side lengths
sphere     ``center`` (3,), ``radius``
square     ``center`` (3,), ``rotation`` (3, 3), ``size`` (2,): a rectangle in the rotation's
           x–y plane, drawn as an outline with a faint fill (a target on a table)
plane      ``center`` (3,), ``rotation`` (3, 3), ``size`` (2,): a thin slab (2 cm) whose top is
           the rotation's x–y plane through ``center``
table      ``z``, ``extent`` ((x0, x1), (y0, y1)): a horizontal plane (table top at ``z``)
line       ``points`` (k, 3): a polyline (alias ``polyline``)
=========  =================================================================================

A box, sphere, square or plane may carry ``"centers"``, ``(K, 3)``: its centre at each frame of
the motion it is attached to (:meth:`ikkt.viewer.Scene.add_motion` with ``shapes=``), e.g. a box
that the robot pushes.

:func:`shapes_from_problem` maps a problem's environment values to shapes where the meaning is
generic: ``SphereDistance`` obstacles with a ``center`` → spheres, ``BoxClearance`` boxes →
boxes, ``FramePosition`` targets → small target spheres.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ikkt.errors import InvalidInputError

Array = NDArray[np.float64]
Shape = dict[str, Any]

KINDS = ("box", "sphere", "square", "plane", "table", "line")
_ALIASES = {"polyline": "line"}
_DEFAULT_COLOR = {
    "box": (150, 150, 150),
    "sphere": (214, 39, 40),
    "square": (44, 160, 44),
    "plane": (205, 195, 180),
    "table": (205, 195, 180),
    "line": (60, 60, 60),
}
#: named colours (matplotlib's tab10, single letters and the CSS names the experiments use)
COLOR_NAMES: dict[str, tuple[int, int, int]] = {
    "tab:blue": (31, 119, 180),
    "tab:orange": (255, 127, 14),
    "tab:green": (44, 160, 44),
    "tab:red": (214, 39, 40),
    "tab:purple": (148, 103, 189),
    "tab:brown": (140, 86, 75),
    "tab:pink": (227, 119, 194),
    "tab:gray": (127, 127, 127),
    "tab:grey": (127, 127, 127),
    "tab:olive": (188, 189, 34),
    "tab:cyan": (23, 190, 207),
    "k": (0, 0, 0),
    "w": (255, 255, 255),
    "r": (255, 0, 0),
    "g": (0, 128, 0),
    "b": (0, 0, 255),
    "c": (0, 191, 191),
    "m": (191, 0, 191),
    "y": (191, 191, 0),
    "black": (0, 0, 0),
    "white": (255, 255, 255),
    "gray": (128, 128, 128),
    "grey": (128, 128, 128),
    "red": (255, 0, 0),
    "green": (0, 128, 0),
    "blue": (0, 0, 255),
    "orange": (255, 165, 0),
    "burlywood": (222, 184, 135),
    "peru": (205, 133, 63),
    "saddlebrown": (139, 69, 19),
    "tan": (210, 180, 140),
    "wheat": (245, 222, 179),
    "lightgray": (211, 211, 211),
    "darkgray": (169, 169, 169),
}


def parse_color(color: object, what: str = "color") -> tuple[int, int, int]:
    """An RGB triple of ints in 0..255 from any accepted colour spelling (module docstring).

    Raises:
        InvalidInputError: unknown name or malformed value (the message names ``what``).
    """
    if isinstance(color, str):
        c = color.strip().lower()
        if c in COLOR_NAMES:
            return COLOR_NAMES[c]
        if c.startswith("#") and len(c) == 7:
            try:
                return (int(c[1:3], 16), int(c[3:5], 16), int(c[5:7], 16))
            except ValueError:
                pass
        try:
            level = float(c)
        except ValueError:
            level = -1.0
        if 0.0 <= level <= 1.0:
            g = int(round(255 * level))
            return (g, g, g)
        raise InvalidInputError(
            f"{what}: unknown colour {color!r}; use '#rrggbb', a grey level '0'..'1', an RGB "
            f"tuple or one of: {', '.join(sorted(COLOR_NAMES))}"
        )
    arr = np.asarray(color, dtype=np.float64).reshape(-1)
    if arr.size not in (3, 4) or not np.all(np.isfinite(arr)) or arr.min() < 0:
        raise InvalidInputError(f"{what}: an RGB colour needs 3 values ≥ 0, got {color!r}")
    rgb = arr[:3]
    if rgb.max() <= 1.0 and np.issubdtype(np.asarray(color).dtype, np.floating):
        rgb = rgb * 255.0
    if rgb.max() > 255:
        raise InvalidInputError(f"{what}: RGB values must be ≤ 255 (or floats ≤ 1), got {color!r}")
    return (int(round(rgb[0])), int(round(rgb[1])), int(round(rgb[2])))


def _vec(shape: Mapping[str, Any], key: str, n: int, what: str, default: Any = None) -> Array:
    value = shape.get(key, default)
    if value is None:
        raise InvalidInputError(f"{what}: missing {key!r}")
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{what}: {key!r} must be {n} finite numbers, got {value!r}")
    return arr


def _rotation(shape: Mapping[str, Any], what: str) -> Array:
    r = np.asarray(shape.get("rotation", np.eye(3)), dtype=np.float64)
    if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-6):
        raise InvalidInputError(f"{what}: 'rotation' must be a (3, 3) rotation matrix")
    return r


def normalize_shape(shape: Mapping[str, Any], index: int = 0) -> Shape:
    """Check one shape dict and return it with numpy arrays, an RGB colour and defaults.

    The result always has ``kind``, ``color`` (RGB ints), ``alpha`` and ``label``; boxes,
    squares and planes get ``center``, ``rotation`` and ``size``, spheres ``center`` and
    ``radius``, lines ``points``. A table becomes a ``plane``.

    Raises:
        InvalidInputError: unknown kind, missing or malformed key (named with the index).
    """
    if not isinstance(shape, Mapping):
        raise InvalidInputError(f"shape {index} must be a dict, got {type(shape).__name__}")
    raw_kind = str(shape.get("kind", ""))
    kind = _ALIASES.get(raw_kind, raw_kind)
    what = f"shape {index} ({raw_kind or 'no kind'})"
    if kind not in KINDS:
        raise InvalidInputError(f"{what}: 'kind' must be one of {', '.join(KINDS)}")
    out: Shape = {
        "kind": kind,
        "color": parse_color(shape.get("color", _DEFAULT_COLOR[kind]), f"{what} color"),
        "alpha": float(np.clip(float(shape.get("alpha", 1.0)), 0.0, 1.0)),
        "label": str(shape.get("label", f"{kind}_{index}")),
    }
    if kind == "table":
        (x0, x1), (y0, y1) = np.asarray(shape.get("extent", ((-0.5, 0.5), (-0.5, 0.5))), float)
        z = float(shape.get("z", 0.0))
        out.update(
            kind="plane",
            center=np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), z]),
            rotation=np.eye(3),
            size=np.array([abs(x1 - x0), abs(y1 - y0)]),
        )
    elif kind == "line":
        pts = np.asarray(shape.get("points"), dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2 or not np.isfinite(pts).all():
            raise InvalidInputError(f"{what}: 'points' must be (k, 3) finite with k ≥ 2")
        out["points"] = pts
    else:
        out["center"] = _vec(shape, "center", 3, what)
        if kind == "sphere":
            out["radius"] = float(_vec(shape, "radius", 1, what)[0])
            if out["radius"] <= 0:
                raise InvalidInputError(f"{what}: 'radius' must be > 0 [m]")
        else:
            out["rotation"] = _rotation(shape, what)
            out["size"] = _vec(shape, "size", 3 if kind == "box" else 2, what)
            if np.any(out["size"] <= 0):
                raise InvalidInputError(f"{what}: 'size' must be > 0 [m]")
    if "centers" in shape and kind != "line":
        c = np.asarray(shape["centers"], dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != 3 or not np.isfinite(c).all():
            raise InvalidInputError(f"{what}: 'centers' must be (K, 3) finite [m]")
        out["centers"] = c
    return out


def normalize_shapes(shapes: Iterable[Mapping[str, Any]]) -> list[Shape]:
    """:func:`normalize_shape` on each shape."""
    return [normalize_shape(s, i) for i, s in enumerate(shapes)]


def shape_points(shape: Mapping[str, Any]) -> Array:
    """``(k, 3)`` points that bound a normalised shape (for camera framing)."""
    if shape["kind"] == "line":
        return np.asarray(shape["points"])
    centers = np.atleast_2d(shape.get("centers", shape["center"]))
    if shape["kind"] == "sphere":
        r = shape["radius"]
        return np.concatenate([centers - r, centers + r])
    half = np.zeros(3)
    half[: len(shape["size"])] = 0.5 * np.asarray(shape["size"])
    ext = np.abs(shape["rotation"]) @ half
    return np.concatenate([centers - ext, centers + ext])


# ------------------------------------------------------------------ problem → shapes
# Reads features through their public describe() dicts (type names and keys); re-point here if
# the feature classes change.
def shapes_from_problem(problem: Any, y: Mapping[str, ArrayLike] | None = None) -> list[Shape]:
    """Shapes for the environment values of a :class:`ikkt.MotionProblem`.

    ``SphereDistance`` terms with a fixed or named ``center`` → red spheres of radius
    ``radius_b``; ``BoxClearance`` → grey boxes (size twice the half extents);
    ``FramePosition`` targets of equality and cost terms → small green target spheres. Values
    named but missing from ``y`` are skipped.

    Args:
        problem: the problem (its ``terms``).
        y: environment values by name.
    """
    env = {str(k): np.asarray(v, dtype=np.float64) for k, v in (y or {}).items()}

    def value(ref: object, shape: tuple[int, ...]) -> Array | None:
        arr = env.get(ref) if isinstance(ref, str) else np.asarray(ref, dtype=np.float64)
        if arr is None or arr.size != int(np.prod(shape)):
            return None
        return arr.reshape(shape)

    shapes: list[Shape] = []
    seen: set[tuple[str, str]] = set()
    for term in problem.terms:
        d = term.feature.describe()
        kind = d.get("type")
        key = (str(kind), str(d.get("center", d.get("target"))))
        if key in seen:
            continue
        if kind == "SphereDistance" and d.get("other") is None and d.get("center") is not None:
            c = value(d["center"], (3,))
            r = float(d.get("radius_b") or 0.0)
            if c is not None:
                label = d["center"] if isinstance(d["center"], str) else term.name
                shapes.append(
                    {"kind": "sphere", "center": c, "radius": max(r, 0.01), "label": label}
                )
        elif kind == "BoxClearance":
            c, rot = value(d.get("center"), (3,)), value(d.get("rotation"), (3, 3))
            if c is not None and rot is not None:
                shapes.append(
                    {
                        "kind": "box",
                        "center": c,
                        "rotation": rot,
                        "size": 2.0 * np.asarray(d["half_extents"], dtype=np.float64),
                        "alpha": 0.5,
                        "label": d["center"] if isinstance(d["center"], str) else term.name,
                    }
                )
        elif kind == "FramePosition" and term.kind in ("eq", "cost") and d.get("target"):
            c = value(d["target"], (3,))
            if c is not None and isinstance(d["target"], str):
                shapes.append(
                    {
                        "kind": "sphere",
                        "center": c,
                        "radius": 0.015,
                        "color": "tab:green",
                        "label": d["target"],
                    }
                )
        else:
            continue
        seen.add(key)
    return normalize_shapes(shapes)
