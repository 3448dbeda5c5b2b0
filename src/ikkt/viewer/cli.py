"""``ikkt show FILE... [--robot NAME | --urdf PATH] [--task TASK] [--html PATH] [--png PATH]``.

Several files overlay on one timeline (the first opaque, the others translucent, each in its
own colour with its tool path). The environment (table, box, target, shelf, obstacles) is drawn
from the files' environment values; ``--task`` names the experiment when the file does not
carry them (``ikkt reach --json`` output: ``--task reach``).
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Mapping, Sequence

import numpy as np

from ikkt.cli.args import (
    ArgumentParser,
    finite_float,
    output_path,
    positive_float,
    positive_int,
    tcp_port,
)
from ikkt.errors import IkktError
from ikkt.files import refuse_overwriting_inputs

from .scene import MISSING_EXTRA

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
        help="bundled robot (default: from the files' joint names or --task)",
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
        help="experiment whose scene to draw: box-slide, drawer, reach "
        "(default: recognised from the files' environment values)",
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
    try:  # the extra first, before any work
        import viser  # noqa: F401
    except ImportError:
        raise IkktError(MISSING_EXTRA) from None
    if args.png:
        from .browser import CHROMIUM_MISSING, find_chromium

        if find_chromium() is None:
            raise IkktError(CHROMIUM_MISSING)
    from .experiments import hook, moving_shapes
    from .files import load_motion, robot_for
    from .scene import Scene, motion_frames

    motions = [load_motion(f) for f in args.files]
    h = (
        hook(args.task, None)
        if args.task
        else next((hk for m in motions if (hk := hook(None, m.y)) is not None), None)
    )
    robot = robot_for(motions, args.robot, args.urdf, h.robot if h else None, args.package_dir)
    if h is not None and h.default_env is not None:
        for m in motions:
            if not m.y:
                m.y = h.default_env()
    view = (args.view[0], args.view[1]) if args.view else _VIEWS.get(getattr(h, "name", ""))
    scene = Scene(robot, tool_frame=args.tool, package_dirs=args.package_dir,
                  view=view or (-40.0, 25.0),
                  title="ikkt show: " + ", ".join(m.label for m in motions))  # fmt: skip
    first_env = motions[0].y
    if first_env:
        scene.add_shapes(_static(first_env, h))
    labels: set[str] = set()
    for i, m in enumerate(motions):
        x, prefix = m.for_robot(robot)
        frames = motion_frames(x, prefix, robot.n)
        shapes = list(moving_shapes(h, robot, frames, m.y)) if m.y else []
        if m.y and i > 0 and not _same_env(m.y, first_env):
            shapes += _static(m.y, h)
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


_VIEWS = {"box-slide": (45.0, 30.0), "drawer": (-60.0, 25.0), "reach": (-60.0, 20.0)}


def _static(y: Mapping[str, np.ndarray], h: object) -> list[dict[str, object]]:
    from .experiments import scene_for

    shapes, _ = scene_for(y, getattr(h, "name", None))
    return shapes


def _same_env(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> bool:
    return set(a) == set(b) and all(
        np.shape(a[k]) == np.shape(b[k]) and np.allclose(a[k], b[k]) for k in a
    )
