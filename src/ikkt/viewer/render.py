"""Pictures from the viewer: the robot's meshes at key frames, rendered by the HTML export.

:func:`keyframe_scene` turns one motion of a :class:`~ikkt.viewer.Scene` into a still scene with
the robot at a few key times (earlier ones translucent, each labelled with its time) plus the
motion's tool path and the scene's shapes; :func:`render_png` writes any scene as a PNG by
opening its export in headless Chromium (:mod:`ikkt.viewer.browser`) and cropping the white
margin. This is what ``ikkt show FILE --png PATH`` does.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ikkt.errors import InvalidInputError
from ikkt.files import write_atomic

from .browser import Browser
from .scene import Scene

#: hides the viewer's notifications and the scene-tree button of still scenes in pictures
_CLEAN_PAGE = """(() => {
  document.head.insertAdjacentHTML('beforeend',
    '<style>.mantine-Notifications-root{display:none !important}</style>');
  const b = document.querySelector('[aria-label="Show scene tree"]');
  const p = b && b.closest('.mantine-Paper-root');
  if (p) p.style.display = 'none';
  return true;
})()"""


def keyframe_scene(
    scene: Scene, times: Sequence[float] | None = None, index: int = 0, count: int = 5
) -> Scene:
    """A still scene: motion ``index`` of ``scene`` at key times, with its path and shapes.

    Args:
        scene: the scene (its robot, motions and shapes).
        times: key times [s] on the scene's timeline (frame ``i`` at ``i·τ``); default ``count``
            evenly spaced from the start to the end of the motion.
        index: which motion.
        count: number of default key times.

    Returns:
        A new scene whose motions are single frames: earlier key frames translucent (opacity
        0.25 rising to 0.6), the last one opaque, labelled ``t = … s`` where the labels do not
        overlap (:data:`LABEL_SPACING`); the tool paths of
        all the scene's motions are lines in their colours; shapes that move with the motion
        are drawn at each key time with the key frame's opacity.

    Raises:
        InvalidInputError: no such motion, or a time outside the motion.
    """
    motions = scene._motions
    if not 0 <= index < len(motions):
        raise InvalidInputError(f"the scene has {len(motions)} motion(s); no motion {index}")
    m = motions[index]
    ts = list(np.linspace(0.0, m.duration, max(int(count), 1))) if times is None else list(times)
    bad = [t for t in ts if not -1e-9 <= t <= m.duration + 1e-9]
    if bad or not ts:
        raise InvalidInputError(
            f"key times {bad or ts} [s] are outside motion {m.label!r} (0..{m.duration:g} s)"
        )
    out = Scene(scene.robot, tool_frame=m.tool_frame, package_dirs=scene.package_dirs,
                view=scene.view, title=scene.title, show_labels=True)  # fmt: skip
    out.add_shapes(scene._shapes)
    for j, other in enumerate(motions):  # every motion's tool path, in its colour
        path = scene.tool_path(j)
        if len(path) > 1:
            out.add_shapes([{"kind": "line", "points": path, "color": other.color,
                             "label": f"{other.label} tool path"}])  # fmt: skip
    tools = scene.robot.frame_kinematics(np.stack([m.at(float(t))[1] for t in ts]),
                                         [m.tool_frame]).position[:, 0]  # fmt: skip
    labelled = _spread(tools, LABEL_SPACING)
    for k, t in enumerate(ts):
        s, x = m.at(float(t))
        last = k == len(ts) - 1
        opacity = 1.0 if last else 0.25 + 0.35 * k / max(len(ts) - 1, 1)
        shapes = []
        for sh in m.shapes:
            sh = dict(sh)
            if "centers" in sh:
                c = np.asarray(sh.pop("centers"))
                sh["center"] = c[min(int(round(s)), len(c) - 1)]
            shapes.append(sh)
        out.add_motion(x[None], label=f"t = {t:.2f} s", color=m.color, opacity=opacity,
                       tau=m.tau, shapes=shapes, show_label=k in labelled)  # fmt: skip
    return out


#: key frames whose tool frames are closer than this [m] to an already labelled one get no
#: ``t = … s`` label in the picture (the labels would overlap; the caption lists every time)
LABEL_SPACING = 0.15


def _spread(points: NDArray[np.float64], spacing: float) -> set[int]:
    """Indices of ``points`` to label: the last one, then backwards every point at least
    ``spacing`` from all labelled ones."""
    keep: list[int] = []
    for k in reversed(range(len(points))):
        if all(np.linalg.norm(points[k] - points[j]) >= spacing for j in keep):
            keep.append(k)
    return set(keep)


def render_png(
    scene: Scene,
    path: str | Path,
    *,
    size: tuple[int, int] = (1000, 750),
    time: float | None = None,
    crop: bool = True,
    timeout: float = 120.0,
) -> Path:
    """Render ``scene`` to a PNG through its HTML export in headless Chromium (atomic write).

    Args:
        scene: the scene (for key frames use :func:`keyframe_scene`).
        path: the PNG file.
        size: page size ``(width, height)`` [px].
        time: time [s] to show for an animated scene (default: its start); still scenes ignore it.
        crop: cut the white margin (keeping 12 px).
        timeout: seconds to wait for the picture.

    Raises:
        IkktError: no Chromium (the message says how to install it) or the page never rendered.
    """
    from PIL import Image

    with tempfile.TemporaryDirectory(prefix="ikkt-render-") as tmp:
        html = scene.export_html(Path(tmp) / "scene.html")
        animated = scene.duration > 0
        url = html.as_uri() + (f"#t={0.0 if time is None else float(time)}" if animated else "")
        with Browser(*size) as browser:
            browser.call("Page.navigate", url=url)
            if animated:
                browser.wait_for(
                    "document.documentElement.getAttribute('data-ikkt-time') !== null", timeout
                )
            browser.wait_for("!!document.querySelector('canvas')", timeout)
            browser.eval(_CLEAN_PAGE)
            img = browser.stable_screenshot(timeout)
    if animated:  # the player's bar at the bottom
        img = img[: _bar_top(img)]
    if crop:
        img = _crop(img)
    picture = Image.fromarray(img)
    return write_atomic(path, lambda t: picture.save(t, format="PNG"), suffix=".png")


def _bar_top(img: NDArray[np.uint8]) -> int:
    """Row where the player's bar starts: the last light-grey separator line near the bottom."""
    rows = img[int(0.8 * img.shape[0]) :].astype(int)
    grey = np.all(np.abs(rows - rows[:, :1]) < 4, axis=(1, 2)) & (rows[:, 0, 0] < 250)
    hits = np.nonzero(grey)[0]
    return int(0.8 * img.shape[0]) + int(hits[0]) if hits.size else img.shape[0]


def _crop(img: NDArray[np.uint8], margin: int = 12) -> NDArray[np.uint8]:
    ink = np.any(img < 245, axis=2)
    ys, xs = np.nonzero(ink)
    if ys.size == 0:
        return img
    y0, y1 = max(ys.min() - margin, 0), min(ys.max() + margin + 1, img.shape[0])
    x0, x1 = max(xs.min() - margin, 0), min(xs.max() + margin + 1, img.shape[1])
    return img[y0:y1, x0:x1]
