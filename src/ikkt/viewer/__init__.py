"""A 3D viewer for ikkt motions in the browser: live (127.0.0.1 only) or as one HTML file.

Install with ``pip install 'ikkt[viewer]'`` (it adds viser); the core library never imports
this package. ::

    from ikkt import robots, viewer

    scene = viewer.Scene(robots.panda())
    scene.add_motion(demo.x, label="demo", tau=demo.tau, prefix=demo.prefix)
    scene.add_motion(replan.x, label="re-plan", tau=demo.tau)     # a ghost in another colour
    scene.add_shapes(viewer.shapes_from_problem(problem, demo.y))  # obstacles, boxes, targets
    scene.export_html("motion.html")   # self-contained: opens from the file system, offline
    scene.serve(port=8080)             # live: http://127.0.0.1:8080, Ctrl-C stops
    viewer.render_png(viewer.keyframe_scene(scene), "keyframes.png")  # needs Chromium

The robot is drawn with its URDF's visual meshes (loaded by pinocchio, cached per URDF), each
motion in its own colour (later ones translucent) with the path of its tool frame; all motions
share one timeline (frame ``i`` of a motion at ``i·τ``). Shapes are plain dicts, see
:mod:`ikkt.viewer.shapes`; :mod:`ikkt.viewer.experiments` draws the bundled experiments'
scenes from their environment values and :mod:`ikkt.viewer.tasks` a task file's (and picks
each file's task). The command line is ``ikkt show`` (docs/viewer.md).

Why viser (and not meshcat). Both were tried on the Panda box-slide scene (docs/viewer.md):

* viser 1.1.1 writes a self-contained HTML player, ``StateSerializer.as_html()``: its React and
  three.js client (compressed into the page) plus the recorded scene messages, with a
  play/pause button, a time read-out and a scrubbing slider. It opened from ``file://`` in
  headless Chromium with no server and no network request. The same scene code feeds the live
  server, whose GUI has a real time slider. It is what pinocchio's ``ViserVisualizer`` and
  pyroki use, and it is maintained.
* meshcat 0.3.2's ``static_html()`` inlines its three.js client and replays the commands,
  animations included, but only through the ``meshcat-server`` process (ZeroMQ + tornado) that
  holds the scene tree; its client build dates from 2021, and its player is a dat.GUI panel.
  (A page built by hand from meshcat's commands showed the meshes offline too.)

viser's player has no URL parameter for the time; the export adds a small script so that
``file.html#t=1.5`` pauses at 1.5 s (used by the browser test, handy for figures).
"""

from __future__ import annotations

from .experiments import moving_shapes, scene_for, task_names
from .files import Motion, load_motion, robot_for
from .render import keyframe_scene, render_png
from .scene import MISSING_EXTRA, LiveViewer, Scene
from .shapes import KINDS, normalize_shape, normalize_shapes, parse_color, shapes_from_problem


def available() -> bool:
    """Whether the viewer's dependency (viser) is installed."""
    try:
        import viser  # noqa: F401
    except ImportError:
        return False
    return True


__all__ = [
    "KINDS",
    "MISSING_EXTRA",
    "LiveViewer",
    "Motion",
    "Scene",
    "available",
    "keyframe_scene",
    "load_motion",
    "moving_shapes",
    "normalize_shape",
    "normalize_shapes",
    "parse_color",
    "render_png",
    "robot_for",
    "scene_for",
    "shapes_from_problem",
    "task_names",
]
