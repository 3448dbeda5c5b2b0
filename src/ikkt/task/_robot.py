"""The ``[robot]`` table: a bundled robot by name, or a URDF file with its options.

``bundled = "panda"`` (+ ``options`` as the loader's keyword arguments), or ``urdf = "path"``
(relative to the task file, or a ``package://`` URI: :func:`ikkt.robots.resolve_package_uri`)
with ``package_dirs``, ``joints``, ``locked``, ``name``, ``home``.
Both take ``base``: the pose of the robot's root in the world, ``{ position = [x, y, z],
rpy = [roll, pitch, yaw] }`` (radians, pinocchio's ZYX convention), ``{ position, quaternion =
[x, y, z, w] }`` or ``{ matrix = [[...]] }`` (4×4).
"""

from __future__ import annotations

import inspect
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .. import robots
from ..errors import IkktError, RobotModelError, TaskError, UnknownJointError
from ..files import missing_path_hint
from ..robot import Robot
from ._schema import Table, number_array
from ._source import suggest

_CACHE: dict[str, Robot] = {}
_CACHE_SIZE = 16
URDF_KEYS = ("urdf", "package_dirs", "joints", "locked", "name", "home", "base")
BUNDLED_KEYS = ("bundled", "options", "base")


def read_robot(table: Table, base_dir: Path) -> Robot:
    """The robot of a ``[robot]`` table (models are cached per file and options)."""
    data = table.data
    if ("bundled" in data) == ("urdf" in data):
        raise table.error(
            None, 'give either bundled = "panda" (or "pr2_right_arm") or urdf = "path/to/file.urdf"'
        )
    base = read_base(table) if "base" in data else None
    if "bundled" in data:
        return _bundled(table, base)
    return _urdf(table, base_dir, base)


def read_base(table: Table) -> NDArray[np.float64]:
    """The ``base`` pose as a ``(4, 4)`` homogeneous matrix."""
    t = table.table("base")
    assert t is not None
    keys = set(t.data)
    if keys == {"matrix"}:
        return number_array(t, "matrix", (4, 4)).astype(float)
    if not keys <= {"position", "rpy", "quaternion"} or {"rpy", "quaternion"} <= keys:
        raise t.error(
            None,
            "base is { position = [x, y, z], rpy = [r, p, y] }, { position, quaternion = "
            "[x, y, z, w] } or { matrix = [[...4×4...]] }; got keys " + str(sorted(keys)),
        )
    H = np.eye(4)
    if "position" in keys:
        H[:3, 3] = number_array(t, "position", (3,))
    if "rpy" in keys:
        H[:3, :3] = pin.rpy.rpyToMatrix(*number_array(t, "rpy", (3,)))
    if "quaternion" in keys:
        q = number_array(t, "quaternion", (4,))
        if np.linalg.norm(q) < 1e-12:
            raise t.error("quaternion", "must be non-zero ([x, y, z, w])")
        q = q / np.linalg.norm(q)
        H[:3, :3] = pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix()
    return H


def base_table(H: NDArray[np.float64]) -> dict[str, Any]:
    """A ``base`` table for a ``(4, 4)`` pose: position and roll-pitch-yaw."""
    rpy = pin.rpy.matrixToRpy(np.asarray(H)[:3, :3])
    return {"position": np.asarray(H)[:3, 3].tolist(), "rpy": np.asarray(rpy).tolist()}


def _bundled(table: Table, base: NDArray[np.float64] | None) -> Robot:
    table.only(BUNDLED_KEYS, "[robot] (bundled)")
    name = table.get("bundled", str)
    if name not in robots.BUNDLED:
        raise table.error(
            "bundled",
            f"unknown bundled robot {name!r}{suggest(name, robots.BUNDLED)} (bundled: "
            f'{", ".join(robots.BUNDLED)}; any other robot: urdf = "path")',
        )
    make = robots.BUNDLED[name]
    allowed = [k for k in inspect.signature(make).parameters if k != "base"]
    opts = table.table("options")
    options: dict[str, float] = {}
    if opts is not None:
        opts.only(allowed, f"options of {name}")
        options = {k: opts.get(k, float) for k in opts.data}
    key = json.dumps(["bundled", name, options, None if base is None else base.tolist()])
    try:
        return _cached(key, lambda: make(**options, base=base))  # type: ignore[operator]
    except TaskError:
        raise
    except IkktError as exc:
        raise table.error("options" if options else "bundled", str(exc)) from None


def _urdf(table: Table, base_dir: Path, base: NDArray[np.float64] | None) -> Robot:
    table.only(URDF_KEYS, "[robot] (urdf)")
    rel = table.get("urdf", str)
    if not rel.strip():  # (base_dir / "") is the task's folder: "does not exist" misled
        raise table.error(
            "urdf", 'is empty; give the URDF file\'s path (urdf = "path/to/robot.urdf")'
        )
    dirs = [str((base_dir / d).resolve()) for d in _strings(table, "package_dirs")]
    if robots.is_package_uri(rel):
        try:
            path = robots.resolve_package_uri(rel, dirs).resolve()
        except RobotModelError as exc:
            raise table.error("urdf", str(exc)) from None
    else:
        path = (base_dir / rel).resolve()
    if not path.is_file():
        state = "is a folder, not a file" if path.is_dir() else "does not exist"
        near = "" if path.is_dir() else missing_path_hint(rel, base_dir)
        raise table.error(
            "urdf", f"URDF file {str(path)!r} {state}{near} (paths are relative to the task file)"
        )
    joints = _strings(table, "joints") if "joints" in table.data else None
    locked_t = table.table("locked")
    locked = {k: locked_t.get(k, float) for k in locked_t.data} if locked_t else {}
    home = None
    if "home" in table.data:
        home = number_array(table, "home")
    name = table.get("name", str, path.stem)
    stamp = os.stat(path).st_mtime_ns
    key = json.dumps(
        [str(path), stamp, dirs, joints, locked, name, None if home is None else home.tolist()]
        + [None if base is None else base.tolist()]
    )

    def make() -> Robot:
        ref = rel if robots.is_package_uri(rel) else path  # a URI is kept in robot.source
        return Robot.from_urdf(ref, joints, locked, dirs, name, home, base)

    try:
        return _cached(key, make)
    except UnknownJointError as exc:
        raise table.error(_bad_joint_key(str(exc), joints, locked), str(exc)) from None
    except RobotModelError as exc:
        raise table.error("urdf", str(exc)) from None
    except IkktError as exc:
        raise table.error("home" if "home" in str(exc) else None, str(exc)) from None


def _bad_joint_key(message: str, joints: list[str] | None, locked: dict[str, float]) -> Any:
    for i, j in enumerate(joints or []):
        if repr(j) in message:
            return ("joints", i)
    for j in locked:
        if repr(j) in message:
            return ("locked", j)
    return None


def _strings(table: Table, name: str) -> list[str]:
    raw = table.data.get(name, [])
    if not isinstance(raw, list) or not all(isinstance(s, str) for s in raw):
        raise table.error(name, f"must be an array of strings, got {raw!r}")
    return list(raw)


def _cached(key: str, make: Any) -> Robot:
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = make()
    return _CACHE[key]


def robot_table(robot: Robot) -> dict[str, Any]:
    """The ``[robot]`` table that rebuilds ``robot`` (absolute paths).

    Raises:
        ValueError: a robot built in code (no URDF source).
    """
    src = robot.source
    base = src.get("base")
    out: dict[str, Any]
    bundled = src.get("bundled")
    if isinstance(bundled, dict):
        out = {"bundled": bundled["name"], "options": dict(bundled.get("options", {}))}
    elif src.get("urdf"):
        path = str(Path(str(src["urdf"])).resolve())
        out = {
            # a package URI travels between machines; a path into site-packages does not
            "urdf": str(src.get("uri") or robots.package_uri(path) or path),
            "name": robot.name,
            "joints": list(robot.joint_names),
        }
        if src.get("locked"):
            out["locked"] = dict(src["locked"])  # type: ignore[call-overload]
        if src.get("package_dirs"):
            out["package_dirs"] = [str(Path(d).resolve()) for d in src["package_dirs"]]  # type: ignore[attr-defined]
        out["home"] = robot.home.tolist()
    else:
        raise ValueError(
            f"robot {robot.name!r} was built in code, not from a URDF: a task file cannot name it"
        )
    if base is not None:
        out["base"] = base_table(np.asarray(base, dtype=float))
    return out
