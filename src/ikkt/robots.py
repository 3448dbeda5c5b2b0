"""Bundled robot models, loaded from the ``example-robot-data`` package.

``example-robot-data`` 6.x ships URDFs and meshes under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots`` but no Python loader, so we find
that folder ourselves. Set ``IKKT_ROBOTS_DIR`` to use another copy.

A URDF can also be named by a ROS-style ``package://<package>/<path>`` URI
(:func:`resolve_package_uri`): ``package://example-robot-data/robots/ur_description/urdf/
ur5_robot.urdf`` is found in the installed example-robot-data on every machine, so task and
model files that name it this way move between machines (a path into one machine's
site-packages does not).
"""

from __future__ import annotations

import difflib
import os
import site
import sys
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from numpy.typing import ArrayLike

from .checks import as_float_array
from .errors import InvalidInputError, RobotModelError
from .robot import Robot
from .robot.model import base_placement

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
PANDA_HOME = (0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398)
PR2_RIGHT_ARM_JOINTS = (
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
)
PR2_HOME = (-0.6, 0.3, -1.2, -1.4, 0.0, -0.9, 0.0)


@lru_cache(maxsize=1)
def robots_dir() -> Path:
    """The ``robots`` folder of example-robot-data.

    Raises:
        RobotModelError: the package is not installed (``pip install example-robot-data``).
    """
    env = os.environ.get("IKKT_ROBOTS_DIR")
    if env:
        return Path(env)
    roots = [*sys.path, *site.getsitepackages(), site.getusersitepackages()]
    for root in roots:
        cand = Path(root) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if cand.is_dir():
            return cand
    try:  # example-robot-data < 6 shipped a loader with the path
        import example_robot_data  # type: ignore[import-not-found]

        return Path(example_robot_data.getModelPath("panda_description/urdf/panda.urdf")) / (
            "robots"
        )
    except Exception:  # noqa: BLE001 - any failure means "not found"
        pass
    raise RobotModelError(
        "example-robot-data's robots folder was not found; `pip install example-robot-data` "
        "or set IKKT_ROBOTS_DIR to a folder holding panda_description/ and pr2_description/"
    )


#: how URDF references by package start (ROS convention); and example-robot-data's package name
PACKAGE_URI = "package://"
ROBOT_DATA_PACKAGE = "example-robot-data"


def is_package_uri(ref: object) -> bool:
    """Whether ``ref`` is a ``package://`` URI (a string)."""
    return isinstance(ref, str) and ref.startswith(PACKAGE_URI)


def resolve_package_uri(uri: str, package_dirs: Sequence[str | Path] = ()) -> Path:
    """The file a ``package://<package>/<path>`` URI names.

    ``<package>`` is looked up as a folder in each of ``package_dirs`` (in order, as ROS and
    pinocchio resolve mesh URIs); ``example-robot-data`` also in the installed package
    (:func:`robots_dir`), so ``package://example-robot-data/robots/ur_description/urdf/
    ur5_robot.urdf`` works on any machine with example-robot-data.

    Raises:
        RobotModelError: a malformed URI, or no folder holds the file (names where it looked).
    """
    rest = uri[len(PACKAGE_URI) :] if is_package_uri(uri) else ""
    package, _, inner = rest.partition("/")
    if not package or not inner:
        raise RobotModelError(
            f"{uri!r} is not a package URI: write package://<package>/<path inside it>, e.g. "
            f"package://{ROBOT_DATA_PACKAGE}/robots/ur_description/urdf/ur5_robot.urdf"
        )
    cands = [Path(d) / package / inner for d in package_dirs]
    installed: Path | None = None
    if package == ROBOT_DATA_PACKAGE:
        try:
            installed = robots_dir()
        except RobotModelError:
            pass  # not installed: the error below says so
        if installed is not None and inner.startswith("robots/"):
            cands.append(installed / inner[len("robots/") :])
    for cand in cands:
        if cand.is_file():
            return cand
    looked = f" (looked for {', '.join(str(c) for c in cands)})" if cands else ""
    raise RobotModelError(f"{uri!r} names no file{looked}: {_uri_hint(uri, package, installed)}")


def _uri_hint(uri: str, package: str, installed: Path | None) -> str:
    """How to mend a package URI that names no file."""
    if package != ROBOT_DATA_PACKAGE:
        return (
            f"give package_dirs (a task's [robot] package_dirs, Robot.from_urdf(package_dirs="
            f"...)) with the folder that holds the folder {package!r}, or the file's path"
        )
    if installed is None:
        return "example-robot-data is not installed (`pip install example-robot-data`)"
    close = difflib.get_close_matches(uri, available_urdfs(), n=1, cutoff=0.6)
    hint = f"the installed example-robot-data ({installed}) has no such file"
    hint += f" (did you mean {close[0]!r}?)" if close else ""
    return hint + "; `ikkt robots --available` lists its URDFs"


def package_uri(path: str | Path) -> str | None:
    """The ``package://example-robot-data/...`` URI of a file inside the installed
    example-robot-data (``None`` for any other file, or when it is not installed)."""
    try:
        inner = Path(path).resolve().relative_to(robots_dir().resolve())
    except (RobotModelError, ValueError, OSError):
        return None
    return f"{PACKAGE_URI}{ROBOT_DATA_PACKAGE}/robots/{inner.as_posix()}"


def available_urdfs() -> list[str]:
    """The URDFs of the installed example-robot-data, as ``package://`` URIs, sorted (for
    ``Robot.from_urdf``, a task's ``urdf`` and ``ikkt init --urdf``).

    Raises:
        RobotModelError: example-robot-data is not installed.
    """
    uris = (package_uri(p) for p in robots_dir().rglob("*.urdf"))
    return sorted(u for u in uris if u is not None)


def _urdf(rel: str) -> Path:
    path = robots_dir() / rel
    if not path.is_file():
        raise RobotModelError(f"{path} is missing from example-robot-data")
    return path


def _bundled(robot: Robot, name: str, options: dict[str, float]) -> Robot:
    """Record in ``robot.source`` how to rebuild it (task and model files name it so)."""
    robot.source["bundled"] = {"name": name, "options": options}
    return robot


def panda(finger_width: float = 0.0, base: ArrayLike | None = None) -> Robot:
    """Franka Emika Panda, 7 arm joints, fingers locked at ``finger_width / 2`` each.

    Useful frames: ``panda_hand``, ``panda_hand_tcp`` (tool centre point), ``panda_link0``..8.

    Args:
        finger_width: opening of the gripper [m].
        base: ``(4, 4)`` pose of the robot's base in the world (default: the identity).
    """
    width = _option(finger_width, "panda(finger_width=...)")
    w = 0.5 * width
    robot = _load(
        f"panda(finger_width={finger_width!r}) [m]: each finger is locked at finger_width / 2",
        _urdf("panda_description/urdf/panda.urdf"),
        joints=PANDA_JOINTS,
        locked={"panda_finger_joint1": w, "panda_finger_joint2": w},
        name="panda",
        home=PANDA_HOME,
        base=base,
    )
    return _bundled(robot, "panda", {"finger_width": width})


def pr2_right_arm(torso_height: float = 0.1, base: ArrayLike | None = None) -> Robot:
    """PR2 right arm (7 joints); torso, head, left arm and grippers locked.

    ``r_forearm_roll_joint`` and ``r_wrist_roll_joint`` are continuous (no limits).
    Useful frames: ``r_gripper_tool_frame``, ``r_gripper_palm_link``, ``r_wrist_roll_link``.

    Args:
        torso_height: ``torso_lift_joint`` value [m], in [0, 0.31].
        base: ``(4, 4)`` pose of the robot's base in the world (default: the identity).
    """
    height = _option(torso_height, "pr2_right_arm(torso_height=...)")
    robot = _load(
        f"pr2_right_arm(torso_height={torso_height!r}) [m]",
        _urdf("pr2_description/urdf/pr2.urdf"),
        joints=PR2_RIGHT_ARM_JOINTS,
        locked={"torso_lift_joint": height},
        name="pr2_right_arm",
        home=PR2_HOME,
        base=base,
    )
    return _bundled(robot, "pr2_right_arm", {"torso_height": height})


def _option(value: object, what: str) -> float:
    """A bundled robot's numeric option as a finite float, or a named error."""
    return float(as_float_array(value, what, ()))  # type: ignore[arg-type]


def _load(what: str, urdf: Path, **kwargs: Any) -> Robot:
    """Load a bundled model; a locked value outside its joint's range names the option (a
    bad ``base`` names ``base``, not the option)."""
    if kwargs.get("base") is not None:
        try:
            base_placement(kwargs["base"])
        except InvalidInputError as exc:
            raise InvalidInputError(f"{kwargs['name']}(base=...): {exc}") from None
    try:
        # URIs are package://example-robot-data/...
        return Robot.from_urdf(urdf, package_dirs=[robots_dir().parent.parent], **kwargs)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{what}: {exc}") from None


#: the bundled robots by name (what task files call ``robot.bundled``)
BUNDLED = {"panda": panda, "pr2_right_arm": pr2_right_arm}
