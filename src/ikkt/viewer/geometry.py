"""The robot's visual geometry (URDF meshes) and its placements along a motion.

The meshes come from pinocchio: ``buildGeomFromUrdf(model, urdf, VISUAL, package_dirs)`` on the
robot's *reduced* model (locked joints are fused into their parent bodies), so every visual part
hangs off a moving joint of the reduced model (or off the world, index 0) with a fixed local
placement. Pinocchio reads STL, DAE and OBJ through assimp; no extra mesh library is needed.
Loaded parts are cached per URDF source (file, kept joints, locked values, package folders).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ikkt.errors import RobotModelError
from ikkt.robot import Robot

log = logging.getLogger(__name__)
Array = NDArray[np.float64]


@dataclass(frozen=True)
class VisualPart:
    """One visual mesh of a robot.

    Attributes:
        name: pinocchio geometry name (unique in the robot).
        joint: index of the reduced model's joint that carries it (0: the world, static).
        placement: ``(4, 4)`` pose of the mesh in the joint frame [m].
        vertices: ``(V, 3)`` float32 vertex positions in the mesh frame, scale applied [m].
        faces: ``(F, 3)`` uint32 vertex indices of the triangles.
    """

    name: str
    joint: int
    placement: Array
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]


def package_dirs_of(robot: Robot) -> list[str]:
    """Folders that ``package://`` URIs of ``robot``'s URDF resolve against.

    ``robot.source["package_dirs"]`` when the robot keeps them; for the bundled robots the
    example-robot-data share folders; otherwise the URDF's folder and its three parents.
    """
    src = robot.source
    kept = src.get("package_dirs")
    if isinstance(kept, (list, tuple)) and kept:
        return [str(p) for p in kept]
    urdf = Path(str(src.get("urdf", "")))
    dirs = [str(p) for p in list(urdf.resolve().parents)[:4]]
    # ---- bundled robots (until Robot keeps package_dirs): example-robot-data's share folders
    try:
        from ikkt.robots import robots_dir

        base = robots_dir()
        if base.resolve() in urdf.resolve().parents:
            dirs = [str(base.parent), str(base.parent.parent), *dirs]
    except Exception:  # noqa: BLE001 - example-robot-data missing: keep the URDF's folders
        pass
    return dirs


def visual_parts(
    robot: Robot, package_dirs: Sequence[str | Path] | None = None
) -> list[VisualPart]:
    """The visual meshes of ``robot`` (cached per URDF source).

    Args:
        robot: a robot built by :meth:`ikkt.Robot.from_urdf` (its ``source`` names the URDF).
        package_dirs: folders for ``package://`` URIs (default :func:`package_dirs_of`).

    Raises:
        RobotModelError: the robot has no URDF source, or pinocchio cannot load its meshes.
    """
    urdf = robot.source.get("urdf")
    if not urdf:
        raise RobotModelError(
            f"robot {robot.name!r} has no URDF source; build it with Robot.from_urdf to view it"
        )
    dirs = tuple(str(d) for d in (package_dirs or package_dirs_of(robot)))
    dirs += tuple(d for d in installed_package_dirs(str(urdf)) if d not in dirs)
    joints = tuple(str(j) for j in robot.joint_names)
    locked = robot.source.get("locked") or {}
    locked_t = tuple(sorted((str(k), float(v)) for k, v in dict(locked).items()))  # type: ignore[call-overload]
    key = (str(urdf), joints, locked_t, dirs)  # the reduced model depends on joints and locks
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _load_parts(str(urdf), dirs, robot.model)
    return list(_CACHE[key])


_CACHE_SIZE = 8
_CACHE: dict[tuple[object, ...], tuple[VisualPart, ...]] = {}


#: ``package://`` names that the installed example-robot-data provides
_ROBOT_DATA = "example-robot-data"


def installed_package_dirs(urdf: str) -> list[str]:
    """Folders of installed packages that ``urdf``'s ``package://`` URIs name.

    A URDF copied out of example-robot-data (the tutorial's UR5) still names its meshes
    ``package://example-robot-data/robots/...``: that package resolves against the installed
    example-robot-data's share folder (the parent of its ``example-robot-data`` folder).
    """
    try:
        text = Path(urdf).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return []
    if f"package://{_ROBOT_DATA}/" not in text:
        return []
    try:
        from ikkt.robots import robots_dir

        share = robots_dir().parent.parent
    except Exception:  # noqa: BLE001 - example-robot-data missing: nothing to add
        return []
    return [str(share)] if (share / _ROBOT_DATA).is_dir() else []


def _load_parts(urdf: str, dirs: tuple[str, ...], model: pin.Model) -> tuple[VisualPart, ...]:
    try:
        gm = pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.VISUAL, package_dirs=list(dirs))
    except Exception as exc:  # pinocchio raises plain ValueError/RuntimeError
        found = re.search(r"package://([^/\s]+)/", str(exc))
        holds = f"a folder named {found.group(1)!r}" if found else "the packages' folders"
        raise RobotModelError(
            f"cannot load the visual meshes of {urdf!r} (package folders {list(dirs)}): {exc} "
            f"Give the folder that holds {holds} with --package-dir DIR "
            "(package_dirs= in Python)"
        ) from exc
    parts = []
    for go in gm.geometryObjects:
        mesh = _triangles(go)
        if mesh is None:
            log.warning("skipping visual %r of %s: unsupported geometry", go.name, urdf)
            continue
        parts.append(
            VisualPart(go.name, int(go.parentJoint), np.array(go.placement.homogeneous), *mesh)
        )
    log.info("loaded %d visual parts of %s", len(parts), urdf)
    return tuple(parts)


def _triangles(go: pin.GeometryObject) -> tuple[NDArray[np.float32], NDArray[np.uint32]] | None:
    """Vertices and faces of a pinocchio geometry object (meshes and primitive boxes/spheres)."""
    import coal  # shipped with pinocchio

    g = go.geometry
    if isinstance(g, coal.BVHModelBase):
        v = np.asarray(g.vertices(), dtype=np.float64) * np.asarray(go.meshScale)
        tris = (g.tri_indices(i) for i in range(g.num_tris))
        f = np.array([[t[0], t[1], t[2]] for t in tris], dtype=np.uint32).reshape(-1, 3)
        return v.astype(np.float32), f
    if isinstance(g, coal.Box):
        return _box_mesh(2.0 * np.asarray(g.halfSide))
    if isinstance(g, coal.Sphere):
        return _sphere_mesh(float(g.radius))
    if isinstance(g, coal.Cylinder):
        return _cylinder_mesh(float(g.radius), 2.0 * float(g.halfLength))
    return None


def _box_mesh(size: ArrayLike) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    s = 0.5 * np.asarray(size, dtype=np.float64)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * s
    faces = [
        (0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
        (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3),
    ]  # fmt: skip
    return corners.astype(np.float32), np.array(faces, dtype=np.uint32)


def _sphere_mesh(radius: float, n: int = 12) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1), np.linspace(0, 2 * np.pi, 2 * n + 1))
    v = radius * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return v.reshape(-1, 3).astype(np.float32), _grid_faces(2 * n + 1, n + 1)


def _cylinder_mesh(
    radius: float, length: float, n: int = 24
) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    ph, z = np.meshgrid(np.linspace(0, 2 * np.pi, n + 1), [-0.5 * length, 0.5 * length])
    v = np.stack([radius * np.cos(ph), radius * np.sin(ph), z], -1).transpose(1, 0, 2)
    return v.reshape(-1, 3).astype(np.float32), _grid_faces(n + 1, 2)


def _grid_faces(rows: int, cols: int) -> NDArray[np.uint32]:
    f = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = i * cols + j, i * cols + j + 1, (i + 1) * cols + j, (i + 1) * cols + j + 1
            f += [(a, c, b), (b, c, d)]
    return np.array(f, dtype=np.uint32)


def joint_poses(robot: Robot, xs: ArrayLike) -> Array:
    """World poses of every joint frame of the reduced model along a motion.

    Args:
        robot: the robot.
        xs: ``(K, n)`` configurations [rad or m].

    Returns:
        ``(K, njoints, 4, 4)`` homogeneous poses; index 0 is the world (identity).
    """
    xs_arr = np.atleast_2d(np.asarray(xs, dtype=np.float64))
    model, data = robot.model, robot.model.createData()
    out = np.empty((xs_arr.shape[0], model.njoints, 4, 4))
    for k, x in enumerate(xs_arr):
        pin.forwardKinematics(model, data, robot.configuration(x))
        for j in range(model.njoints):
            out[k, j] = data.oMi[j].homogeneous
    return out


def wxyz_position(pose: Array) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Quaternion ``(w, x, y, z)`` and translation of a ``(4, 4)`` pose."""
    q = pin.Quaternion(np.ascontiguousarray(pose[:3, :3])).coeffs()  # x, y, z, w
    return np.array([q[3], q[0], q[1], q[2]]), np.array(pose[:3, 3])
