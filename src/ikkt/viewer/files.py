"""Motion files for ``ikkt show``: demonstrations, CSV recordings, JSON results.

* ``.npz``: an ikkt demonstration (:meth:`ikkt.Demonstration.load`): ``x``, ``prefix``, the
  environment ``y``, joint names, ``τ`` and the task's tables when the file holds them
  (``metadata["task"]``, written by ``ikkt plan`` and ``ikkt import``).
* ``.csv``: a header row of joint names, optionally a first ``time`` column [s], one row per
  time step (:meth:`ikkt.Demonstration.from_csv`).
* ``.json``: an object with ``"x"`` (``(T, n)`` list of lists, e.g. ``ikkt reach --json``) and
  optionally ``"joint_names"``, ``"tau"`` [s], ``"prefix"``, ``"y"`` (name → list), ``"name"``
  and ``"experiment"`` (the bundled experiment it comes from); ``tau``, ``prefix`` and ``y``
  missing at the top are read from ``"figure_data"`` (``ikkt reach --json``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ikkt.demos import Demonstration
from ikkt.errors import DemonstrationError, InvalidInputError, RobotModelError
from ikkt.files import read_text
from ikkt.robot import Robot

Array = NDArray[np.float64]


@dataclass
class Motion:
    """A motion read from a file.

    Attributes:
        label: the demonstration's name or the file's stem.
        x: ``(T, n)`` configurations [rad or m].
        tau: time step [s], ``None`` when the file does not say.
        prefix: ``(k, n)`` configurations before ``x_1``, or ``None``.
        joint_names: names of the columns of ``x``, or ``None``.
        y: environment values by name.
        path: the file.
        task: the tables of the task the file holds (``metadata["task"]``), or ``None``.
        experiment: the bundled experiment the file says it comes from, or ``None``.
    """

    label: str
    x: Array
    tau: float | None = None
    prefix: Array | None = None
    joint_names: tuple[str, ...] | None = None
    y: dict[str, Array] = field(default_factory=dict)
    path: str = ""
    task: dict[str, Any] | None = None
    experiment: str | None = None

    def for_robot(self, robot: Robot) -> tuple[Array, Array | None]:
        """``x`` and ``prefix`` with their columns in ``robot``'s joint order.

        Raises:
            InvalidInputError: the joint names or the column count do not fit the robot.
        """
        if self.joint_names is None:
            if self.x.shape[1] != robot.n:
                raise InvalidInputError(
                    f"{self.path}: {self.x.shape[1]} columns but robot {robot.name!r} has "
                    f"{robot.n} joints"
                )
            return self.x, self.prefix
        missing = [j for j in robot.joint_names if j not in self.joint_names]
        if missing:
            raise InvalidInputError(
                f"{self.path}: no column for joint(s) {', '.join(missing)} of robot "
                f"{robot.name!r}; the file has {', '.join(self.joint_names)}"
            )
        cols = [self.joint_names.index(j) for j in robot.joint_names]
        pre = None if self.prefix is None else self.prefix[:, cols]
        return self.x[:, cols], pre


def load_motion(path: str | Path) -> Motion:
    """Read one motion file (see the module docstring for the formats).

    Raises:
        InvalidInputError: unknown suffix, unreadable JSON or a JSON without ``"x"``.
        DemonstrationError: a malformed ``.npz``/``.csv`` (from :class:`ikkt.Demonstration`).
    """
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(f"{str(p)!r} does not exist")
    suffix = p.suffix.lower()
    if suffix in (".npz", ".csv"):
        demo = Demonstration.load(p)
        task = demo.metadata.get("task")
        return Motion(
            label=demo.name if suffix == ".npz" else p.stem,
            x=demo.x,
            tau=demo.tau,
            prefix=demo.prefix,
            joint_names=demo.joint_names,
            y=dict(demo.y),
            path=str(p),
            task=dict(task) if isinstance(task, Mapping) else None,
        )
    if suffix == ".json":
        return _load_json(p)
    raise InvalidInputError(
        f"{str(p)!r}: unknown file type {p.suffix!r}; give a demonstration .npz, a .csv of "
        'joint values or a .json with an "x" array'
    )


def _load_json(p: Path) -> Motion:
    try:
        data = json.loads(read_text(p))
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"{str(p)!r}: not readable JSON ({exc})") from exc
    if not isinstance(data, Mapping) or "x" not in data:
        keys = ", ".join(sorted(data)) if isinstance(data, Mapping) else type(data).__name__
        raise InvalidInputError(f'{str(p)!r}: a motion JSON needs an "x" array; it has {keys}')
    fig = data.get("figure_data")
    fig = fig if isinstance(fig, Mapping) else {}
    try:
        demo = Demonstration(
            data["x"],
            y=data.get("y") or fig.get("y") or {},
            prefix=data.get("prefix", fig.get("prefix")),
            name=str(data.get("name") or p.stem),
            tau=data.get("tau", fig.get("tau")),
            joint_names=data.get("joint_names"),
        )
    except DemonstrationError as exc:
        raise InvalidInputError(f"{str(p)!r}: {exc}") from exc
    kind = data.get("experiment")
    return Motion(demo.name, demo.x, demo.tau, demo.prefix, demo.joint_names, dict(demo.y),
                  str(p), experiment=kind if isinstance(kind, str) else None)  # fmt: skip


# ------------------------------------------------------------------ which robot
def robot_for(
    motions: Sequence[Motion],
    robot: str | None = None,
    urdf: str | Path | None = None,
    default: str | None = None,
    package_dirs: Sequence[str | Path] | None = None,
) -> Robot:
    """The robot of some motions: named, from a URDF, or recognised from the joint names.

    Args:
        motions: the motions to show.
        robot: ``"panda"`` or ``"pr2_right_arm"``.
        urdf: a URDF file; the joints named in the files move (all one-dof joints without).
        default: bundled robot to use when the files carry no joint names (e.g. the task's).
        package_dirs: folders for ``package://`` URIs of ``urdf``.

    Raises:
        RobotModelError: unknown robot name, or the robot cannot be told from the files.
    """
    from ikkt import robots

    makers = {"panda": robots.panda, "pr2_right_arm": robots.pr2_right_arm}
    if urdf is not None:
        names = next((m.joint_names for m in motions if m.joint_names), None)
        r = Robot.from_urdf(urdf, joints=names, package_dirs=package_dirs)
        if package_dirs:
            r.source.setdefault("package_dirs", [str(d) for d in package_dirs])
        return r
    if robot is not None:
        if robot not in makers:
            raise RobotModelError(
                f"unknown robot {robot!r}; bundled robots: {', '.join(makers)} (or give --urdf)"
            )
        return makers[robot]()
    bundled = {"panda": robots.PANDA_JOINTS, "pr2_right_arm": robots.PR2_RIGHT_ARM_JOINTS}
    for m in motions:
        if m.joint_names:
            for name, joints in bundled.items():
                if set(joints) <= set(m.joint_names):
                    return makers[name]()
            raise RobotModelError(
                f"{m.path}: joints {', '.join(m.joint_names)} are not those of a bundled robot; "
                "give --urdf PATH"
            )
    if default is not None:
        return makers[default]()
    first = motions[0].path if motions else "the files"
    raise RobotModelError(
        f"{first} names no joints, so the robot is unknown: give --robot "
        f"{'|'.join(makers)}, --task or --urdf PATH"
    )
