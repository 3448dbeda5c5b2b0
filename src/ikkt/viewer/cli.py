"""``ikkt show FILE... [--robot NAME | --urdf PATH] [--task TASK] [--html PATH] [--png PATH]``.

Several files overlay on one timeline (the first opaque, the others translucent, each in its
own colour with its tool path). The scene (table, box, target, shelf, obstacles) is each file's
environment values drawn by its task: ``--task`` (a task or model file, or a bundled
experiment), else the task the file holds (``ikkt plan``, ``ikkt import``), the experiment it
says it comes from (``ikkt reach --json``) or the box-slide and drawer experiments' value
names (:mod:`ikkt.viewer.tasks`). Without any, no scene is drawn and a warning says so.
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ikkt.cli.args import (
    ArgumentParser,
    finite_float,
    output_path,
    positive_float,
    positive_int,
    tcp_port,
)
from ikkt.errors import IkktError, InvalidInputError
from ikkt.files import refuse_overwriting_inputs

from .scene import MISSING_EXTRA

if TYPE_CHECKING:
    from ikkt.robot import Robot

    from .experiments import SceneHook
    from .files import Motion

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``ikkt show``."""
    p = ArgumentParser(
        prog="ikkt show",
        description="Show motions in 3D in the browser: the robot with its meshes, a time "
        "slider, the tool path and the scene. Live on 127.0.0.1, or --html for one offline file.",
    )
    p.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help='demonstration .npz, CSV of joint values or JSON with an "x" array',
    )
    who = p.add_mutually_exclusive_group()
    who.add_argument(
        "--robot",
        choices=("panda", "pr2_right_arm"),
        help="bundled robot (default: a task file's robot, else recognised from the files' "
        "joint names, else the experiment's)",
    )
    who.add_argument("--urdf", metavar="PATH", help="robot from a URDF file")
    p.add_argument(
        "--package-dir",
        action="append",
        metavar="DIR",
        help="folder for the URDF's package:// URIs (repeatable)",
    )
    p.add_argument(
        "--task",
        metavar="TASK",
        help="the task whose scene to draw, for every file: a task file (TOML, docs/tasks.md), "
        "a model file (its task) or a bundled experiment: box-slide, drawer, reach (default: "
        "each file's own: the task a plan or imported demonstration holds, the experiment a "
        "file comes from, or the box-slide/drawer value names; else no scene, with a warning)",
    )
    p.add_argument(
        "--html",
        type=output_path,
        metavar="PATH",
        help="write a self-contained HTML file (opens offline) and exit",
    )
    p.add_argument(
        "--png",
        type=output_path,
        metavar="PATH",
        help="write a picture of the first file's motion at key frames (robot meshes, rendered "
        "in headless Chromium) and exit",
    )
    p.add_argument(
        "--keyframes",
        type=positive_int,
        default=5,
        metavar="N",
        help="key frames of --png (default 5)",
    )
    p.add_argument(
        "--port",
        type=tcp_port,
        default=8080,
        help="port of the live viewer on 127.0.0.1 (default 8080)",
    )
    p.add_argument(
        "--tau",
        type=positive_float,
        metavar="SECONDS",
        help="time step for files that do not give one (default 0.1 s)",
    )
    p.add_argument("--tool", metavar="FRAME", help="frame whose path is drawn")
    p.add_argument(
        "--view",
        type=finite_float,
        nargs=2,
        metavar=("AZIMUTH", "ELEVATION"),
        help="camera direction from the scene's centre [deg] (azimuth from +x towards +y)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt show`` with its arguments ``argv``; 0 on success.

    Raises:
        IkktError: the 'viewer' extra is missing (checked before any file is read), or a file,
            robot or scene error.
    """
    return run(build_parser().parse_args(list(argv or [])))


def run(args: argparse.Namespace) -> int:
    """Run ``ikkt show``; 0 on success (library errors propagate as :class:`IkktError`)."""
    refuse_overwriting_inputs(
        [(flag, path) for flag, path in (("--html", args.html), ("--png", args.png)) if path],
        [*(("the motion file", f) for f in args.files), ("the URDF", args.urdf)],
    )
    for flag, path, kind, suffixes in (
        ("--html", args.html, "an HTML page", (".html", ".htm")),
        ("--png", args.png, "a PNG picture", (".png",)),
    ):  # --html x.png wrote the page into x.png
        if path and Path(path).suffix.lower() not in suffixes:
            raise InvalidInputError(
                f"{flag} {path}: {flag} writes {kind}; give a path ending in {suffixes[0]}"
            )
    try:  # the extra first, before any work
        import viser  # noqa: F401
    except ImportError:
        raise IkktError(MISSING_EXTRA) from None
    if args.png:
        from .browser import CHROMIUM_MISSING, find_chromium

        if find_chromium() is None:
            raise IkktError(CHROMIUM_MISSING)
    from .experiments import moving_shapes, static_shapes
    from .files import load_motion
    from .scene import Scene, motion_frames
    from .tasks import scene_hooks

    motions = [load_motion(f) for f in args.files]
    hooks = scene_hooks(args.task, motions)
    known = next((h for h in hooks if h is not None), None)
    robot = _robot(args, motions, known)
    for m, h in zip(motions, hooks, strict=True):
        if h is not None and h.default_env is not None and not m.y:
            m.y = h.default_env()
    view = (args.view[0], args.view[1]) if args.view else getattr(known, "view", None)
    scene = Scene(robot, tool_frame=args.tool, package_dirs=args.package_dir,
                  view=view or (-40.0, 25.0),
                  title="ikkt show: " + ", ".join(m.label for m in motions))  # fmt: skip
    drawn: list[list[dict[str, Any]]] = []  # the static scenes drawn so far
    labels: set[str] = set()
    for i, (m, h) in enumerate(zip(motions, hooks, strict=True)):
        x, prefix = m.for_robot(robot)
        frames = motion_frames(x, prefix, robot.n)
        shapes = list(moving_shapes(h, robot, frames, m.y)) if m.y else []
        static = static_shapes(h, m.y) if h is not None and m.y else []
        if static and not any(_same_shapes(static, d) for d in drawn):
            if drawn:  # another scene: drawn with this motion (translucent)
                shapes += static
            else:
                scene.add_shapes(static)
            drawn.append(static)
        label = m.label if m.label not in labels else f"{m.label} ({i})"
        labels.add(label)
        if m.tau is None and args.tau is None:
            log.warning("%s gives no time step; using 0.1 s (set --tau)", m.path)
        scene.add_motion(x, prefix=prefix, label=label, tau=m.tau or args.tau or 0.1,
                         shapes=shapes)  # fmt: skip
    if args.html:
        path = scene.export_html(args.html)
        print(f"wrote {path} ({len(motions)} motion(s), {scene.duration:.2f} s)")
    if args.png:
        from .render import keyframe_scene, render_png

        png = render_png(keyframe_scene(scene, count=args.keyframes), args.png)
        print(f"wrote {png} ({motions[0].label}: {args.keyframes} key frames)")
    if args.html or args.png:
        return 0
    live = scene.serve(args.port, block=False)
    print(f"ikkt viewer at {live.url} (local only; Ctrl-C stops)", flush=True)
    live.wait()
    return 0


def _robot(args: argparse.Namespace, motions: Sequence[Motion], known: SceneHook | None) -> Robot:
    """--robot or --urdf, else the scene's task's robot, else recognised from the files."""
    from .files import robot_for

    task_robot = None if known is None else known.robot
    if task_robot is not None and not isinstance(task_robot, str):  # a task file's robot
        if not (args.robot or args.urdf):
            return task_robot
        task_robot = None
    return robot_for(motions, args.robot, args.urdf, task_robot, args.package_dir)


def _same_shapes(a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]]) -> bool:
    """Whether two lists of normalised shapes draw the same."""
    return len(a) == len(b) and all(
        sa.keys() == sb.keys() and all(_same_value(sa[k], sb[k]) for k in sa)
        for sa, sb in zip(a, b, strict=True)
    )


def _same_value(u: Any, v: Any) -> bool:
    if isinstance(u, str) or isinstance(v, str):
        return bool(u == v)
    return np.shape(u) == np.shape(v) and bool(np.allclose(u, v))
