"""Scene hooks for the bundled experiments: environment values ``y`` → viewer shapes.

A motion file carries its environment values by name (a demonstration's ``y``). The names of
the box-slide and drawer experiments tell which one a file belongs to; the reach experiment's
(``target``, ``obstacle``) are common words that any task may use, so reach is never
recognised by names, only by the file saying so (``ikkt reach --json``'s ``"experiment"``) or by
``--task reach``. :func:`scene_for` picks the hook asked for with ``task=``, else the one whose
required names are all present (and that names may identify), and returns

* static shapes (table, target square, shelf, obstacles), from the experiments' own scene
  functions (``box_slide.box_scene``, ``drawer.shelf_scene``), and
* shapes attached to one motion (``centers`` per frame): the pushed box of the box-slide task
  (at rest until the contact, then following the fingertip in the table plane) and the drawer
  front that the PR2 pushes shut.

Everything below the marked line uses experiment internals (``ikkt.experiments.*``); re-point those
imports when the experiments move.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ikkt.errors import InvalidInputError
from ikkt.robot import Robot

from .shapes import Shape, normalize_shapes

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SceneHook:
    """How to draw one experiment's environment.

    Attributes:
        name: the task name (``--task`` of ``ikkt show``), or what a task file's hook is of.
        needs: environment names it reads (those of a bundled experiment identify it).
        robot: name of the bundled robot it uses, or a task's robot.
        static: ``static(y) -> shapes``.
        moving: ``moving(robot, frames_x, y) -> shapes`` with ``centers`` per frame.
        default_env: environment used when a file has none (e.g. ``ikkt reach --json``).
        by_names: whether environment names alone identify it (:func:`hook`).
        view: the camera direction (azimuth, elevation) [deg], or ``None`` (the viewer's).
    """

    name: str
    needs: tuple[str, ...]
    robot: str | Robot
    static: Callable[[Mapping[str, Array]], list[dict[str, Any]]]
    moving: Callable[[Robot, Array, Mapping[str, Array]], list[dict[str, Any]]] | None = None
    default_env: Callable[[], dict[str, Array]] | None = None
    by_names: bool = True
    view: tuple[float, float] | None = None


def task_names() -> tuple[str, ...]:
    """Names accepted by ``task=`` / ``--task``."""
    return tuple(h.name for h in _HOOKS)


def hook(task: str | None = None, y: Mapping[str, ArrayLike] | None = None) -> SceneHook | None:
    """The hook named ``task``, else the first that names identify whose environment names are
    all in ``y`` (box-slide, drawer; never reach, whose names are common words).

    Raises:
        InvalidInputError: ``task`` is not a known task name.
    """
    if task is not None:
        for h in _HOOKS:
            if h.name == task:
                return h
        raise InvalidInputError(f"unknown task {task!r}; known tasks: {', '.join(task_names())}")
    names = set(y or {})
    for h in _HOOKS:
        if h.by_names and set(h.needs) <= names:
            return h
    return None


def scene_for(
    y: Mapping[str, ArrayLike], task: str | None = None
) -> tuple[list[Shape], SceneHook | None]:
    """Static shapes of the environment ``y`` and the hook used (``None``: no known task)."""
    h = hook(task, y)
    return ([], None) if h is None else (static_shapes(h, y), h)


def static_shapes(h: SceneHook, y: Mapping[str, ArrayLike]) -> list[Shape]:
    """The static shapes that hook ``h`` draws for the environment ``y``.

    Raises:
        InvalidInputError: ``y`` lacks a value that ``h`` needs.
    """
    env = {k: np.asarray(v, dtype=np.float64) for k, v in y.items()}
    if not set(h.needs) <= set(env):
        missing = sorted(set(h.needs) - set(env))
        raise InvalidInputError(f"task {h.name!r} needs environment values {missing}")
    return normalize_shapes(h.static(env))


def moving_shapes(
    h: SceneHook | None, robot: Robot, frames_x: ArrayLike, y: Mapping[str, ArrayLike]
) -> list[Shape]:
    """Shapes attached to one motion (``centers`` per frame of ``frames_x``), or none."""
    if h is None or h.moving is None or not set(h.needs) <= set(y):
        return []
    env = {k: np.asarray(v, dtype=np.float64) for k, v in y.items()}
    xs = np.atleast_2d(np.asarray(frames_x, dtype=np.float64))
    return normalize_shapes(h.moving(robot, xs, env))


# ================================================================== experiment internals
# (ikkt.experiments.* → ikkt.experiments.* after the refactor)
def _box_slide_static(y: Mapping[str, Array]) -> list[dict[str, Any]]:
    from ikkt.experiments import box_slide as bs

    d = np.asarray(y["box_rotation"])[:, 0]
    box = np.asarray(y["box_center"])[:2]
    target = (np.asarray(y["final_point"]) - bs.contact_offset(d))[:2]
    shapes = bs.box_scene(bs.Placement((box[0], box[1]), (target[0], target[1])))
    for s in shapes:  # the box itself moves with each motion (see _box_slide_moving)
        if s["kind"] == "box":
            s.update(alpha=0.2, label="box at rest")
        elif s["kind"] == "square":
            s["label"] = "target"
        elif s["kind"] == "table":
            s["label"] = "table"
    return shapes


def _box_slide_moving(robot: Robot, xs: Array, y: Mapping[str, Array]) -> list[dict[str, Any]]:
    """The box at each frame: at rest until the contact, then pushed with the fingertip."""
    from ikkt.experiments import box_slide as bs

    tcp = robot.frame_kinematics(xs, [bs.TCP]).position[:, 0]
    contact = np.asarray(y["contact_point"])
    c = int(np.argmin(np.linalg.norm(tcp - contact, axis=1)))  # the contact frame
    box0 = np.asarray(y["box_center"])
    offset = contact - box0
    centers = np.tile(box0, (len(xs), 1))
    centers[c:, :2] = tcp[c:, :2] - offset[:2]
    return [
        {
            "kind": "box",
            "center": box0,
            "centers": centers,
            "rotation": y["box_rotation"],
            "size": bs.BOX_SIZE,
            "color": (120, 120, 130),
            "label": "box",
        }
    ]


def _drawers(y: Mapping[str, Array]) -> tuple[list[Any], Any]:
    """The shelf's drawers with the one in ``y`` replacing its closest default."""
    from ikkt.experiments import drawer as dr

    closed, front = np.asarray(y["drawer_closed"]), np.asarray(y["drawer_front"])
    axis = np.asarray(y["drawer_axis"])
    drawers = dr.default_drawers()
    dist = [float(np.linalg.norm(d.closed_point - closed)) for d in drawers]
    i = int(np.argmin(dist))
    this = dr.Drawer(
        drawers[i].name if dist[i] < 0.05 else "drawer",
        float(closed[1]),
        float(closed[2]),
        float((closed - front) @ axis),
        (float(axis[0]), float(axis[1]), float(axis[2])),
    )
    if dist[i] < 0.05:
        drawers[i] = this
    else:
        drawers.append(this)
    return drawers, this


def _drawer_static(y: Mapping[str, Array]) -> list[dict[str, Any]]:
    from ikkt.experiments import drawer as dr

    drawers, this = _drawers(y)
    shapes = dr.shelf_scene(drawers, with_robot=False)  # the viewer draws the real PR2
    # the demonstrated drawer's front is drawn per motion (it moves); drop its static plate
    plate = this.front - 0.01 * np.asarray(this.axis)
    return [
        s
        for s in shapes
        if not (s["kind"] == "box" and np.allclose(np.asarray(s["center"]), plate, atol=1e-9))
    ]


def _drawer_moving(robot: Robot, xs: Array, y: Mapping[str, Array]) -> list[dict[str, Any]]:
    """The drawer front at each frame: pushed in as far as the hand has gone, at most shut."""
    from ikkt.experiments import drawer as dr
    from ikkt.features import axis_frame

    _, this = _drawers(y)
    a = np.asarray(this.axis, dtype=float)
    tip = robot.frame_kinematics(xs, [dr.HAND]).position[:, 0]
    progress = np.maximum.accumulate(np.clip((tip - this.front) @ a, 0.0, this.opening))
    centers = this.front - 0.01 * a + progress[:, None] * a
    return [
        {
            "kind": "box",
            "center": centers[0],
            "centers": centers,
            "rotation": axis_frame(a),
            "size": (0.02, dr.FRONT_SIZE[0] * 0.95, dr.FRONT_SIZE[1] * 0.95),
            "color": "saddlebrown",
            "label": "drawer front",
        }
    ]


def _reach_static(y: Mapping[str, Array]) -> list[dict[str, Any]]:
    from ikkt.experiments import reach

    return [
        {"kind": "sphere", "center": y["obstacle"], "radius": reach.OBSTACLE_RADIUS,
         "alpha": 0.6, "label": "obstacle"},
        {"kind": "sphere", "center": y["target"], "radius": 0.02, "color": "tab:green",
         "label": "target"},
    ]  # fmt: skip


def _reach_env() -> dict[str, Array]:
    from ikkt.experiments import reach

    return {"target": np.array(reach.DEFAULT_TARGET), "obstacle": np.array(reach.DEFAULT_OBSTACLE)}


_HOOKS: tuple[SceneHook, ...] = (
    SceneHook(
        "box-slide",
        ("box_center", "box_rotation", "contact_point", "final_point"),
        "panda",
        _box_slide_static,
        _box_slide_moving,
        view=(45.0, 30.0),
    ),
    SceneHook(
        "drawer",
        ("drawer_front", "drawer_closed", "drawer_axis"),
        "pr2_right_arm",
        _drawer_static,
        _drawer_moving,
        view=(-60.0, 25.0),
    ),
    SceneHook(
        "reach",
        ("target", "obstacle"),
        "panda",
        _reach_static,
        default_env=_reach_env,
        by_names=False,  # any task may name its values target and obstacle
        view=(-60.0, 20.0),
    ),
)
