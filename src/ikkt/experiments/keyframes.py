"""Robot key frames of a motion as a figure: the robot's meshes, or a clear stick drawing.

``mode="mesh"`` renders the robot's URDF meshes at the key times through the viewer's export
in headless Chromium (:func:`ikkt.viewer.render_png` on :func:`ikkt.viewer.keyframe_scene`;
needs the ``viewer`` extra and Chromium) and frames the picture with a title and a legend;
``mode="stick"`` draws the robot as the polyline through its link frames in two 3D views
(matplotlib only); ``mode="auto"`` takes the meshes when both are there (:func:`mesh_status`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ikkt.errors import InvalidInputError
from ikkt.optional import extra_hint

from .plots import LegendEntry, box_corners, legend_handles, new_figure, save_figure, styled, tex

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ikkt.robot import Robot

Array = NDArray[np.float64]
MODES = ("auto", "mesh", "stick")
#: colour of the robot in mesh pictures (the viewer's first motion colour)
MESH_COLOR = (230 / 255, 120 / 255, 30 / 255)


def mesh_status() -> str | None:
    """``None`` when mesh pictures can be made, else why not (with the install command)."""
    try:
        import viser  # noqa: F401
    except ImportError:
        return f"the viewer extra is not installed ({extra_hint('viewer')})"
    from ikkt.viewer.browser import find_chromium

    if find_chromium() is None:
        return "Chromium is not installed (apt-get install chromium, or set IKKT_CHROMIUM)"
    return None


def resolve_mode(mode: str) -> str:
    """``"mesh"`` or ``"stick"`` for ``mode`` (``auto``: meshes when :func:`mesh_status` allows).

    Raises:
        InvalidInputError: an unknown mode, or ``"mesh"`` when meshes cannot be rendered.
    """
    if mode not in MODES:
        raise InvalidInputError(f"robot figure mode {mode!r}: use one of {', '.join(MODES)}")
    why = mesh_status() if mode != "stick" else None
    if mode == "mesh" and why is not None:
        raise InvalidInputError(f"mesh key frames need the viewer: {why}")
    return "stick" if mode == "stick" or why is not None else "mesh"


def plot_keyframes(
    robot: Robot,
    x: ArrayLike,
    path: str | Path,
    *,
    tau: float,
    steps: Sequence[int],
    y: Mapping[str, ArrayLike],
    prefix: ArrayLike | None = None,
    chain: Sequence[str] = (),
    scene: Sequence[Mapping[str, Any]] = (),
    title: str = "",
    mode: str = "auto",
    view: tuple[float, float] = (45.0, 30.0),
    legend_extra: Sequence[LegendEntry] = (),
    mesh_shapes: Sequence[Mapping[str, Any]] = (),
) -> tuple[Path, str]:
    """The motion ``x`` (``(T, n)``) at the key ``steps`` (``1..T``, shown at ``t = step·τ``).

    Args:
        robot: the robot model.
        x: joint trajectory ``x_1..x_T``.
        path: PNG file to write.
        tau: time step [s].
        steps: key time steps (0: the start, when ``prefix`` is given).
        y: the scene's environment values (the viewer draws the scene from them).
        prefix: configurations before ``x_1`` (the viewer starts from its last row).
        chain: frames from the base to the tool for the stick drawing.
        scene: shapes (:mod:`ikkt.experiments.plots`) for the stick drawing.
        title: figure title.
        mode: ``auto``, ``mesh`` or ``stick``.
        view: camera ``(azimuth, elevation)`` [deg] of the mesh picture.
        legend_extra: legend entries for the scene's shapes.
        mesh_shapes: viewer shapes (:mod:`ikkt.viewer.shapes`) added to the mesh picture, for
            scenes the viewer does not recognise from ``y``.

    Returns:
        The PNG path and the mode used.
    """
    xs = np.atleast_2d(np.asarray(x, dtype=float))
    first = 0 if prefix is not None else 1  # step 0: the start (the prefix's last row)
    bad = [t for t in steps if not first <= t <= xs.shape[0]]
    if bad or not steps:
        raise InvalidInputError(
            f"key frame steps {bad or list(steps)} outside {first}..{xs.shape[0]}"
        )
    used = resolve_mode(mode)
    if used == "mesh":
        _mesh(robot, xs, path, tau, steps, (y, mesh_shapes), prefix, title, view, legend_extra)
    else:
        full = xs if prefix is None else np.vstack([np.atleast_2d(prefix)[-1:], xs])
        _stick(robot, full, path, tau, [t + 1 - first for t in steps], chain, scene, title,
               legend_extra, [t * tau for t in steps])  # fmt: skip
    return Path(path), used


# ------------------------------------------------------------------------------ meshes
def _mesh(
    robot: Robot,
    x: Array,
    path: str | Path,
    tau: float,
    steps: Sequence[int],
    scene_in: tuple[Mapping[str, ArrayLike], Sequence[Mapping[str, Any]]],
    prefix: ArrayLike | None,
    title: str,
    view: tuple[float, float],
    legend_extra: Sequence[LegendEntry],
) -> None:
    from matplotlib.image import imread

    from ikkt import viewer
    from ikkt.viewer.experiments import hook
    from ikkt.viewer.scene import motion_frames

    y, extra = scene_in
    env = {k: np.asarray(v, dtype=float) for k, v in y.items()}
    h = hook(None, env)
    scene = viewer.Scene(robot, view=view, title=title or "key frames")
    scene.add_shapes(viewer.scene_for(env)[0] if h is not None else [])
    scene.add_shapes(extra)
    frames = motion_frames(x, prefix, robot.n)
    shapes = viewer.moving_shapes(h, robot, frames, env)
    scene.add_motion(x, prefix=prefix, tau=tau, label="motion", shapes=shapes)
    times = [(t if prefix is not None else t - 1) * tau for t in steps]
    still = viewer.keyframe_scene(scene, times=times)
    with tempfile.TemporaryDirectory(prefix="ikkt-keyframes-") as tmp:
        png = viewer.render_png(still, Path(tmp) / "keyframes.png", size=(1100, 850))
        img = imread(str(png))
    with styled():
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        h_px, w_px = img.shape[:2]
        fig = Figure(figsize=(8.0, 8.0 * h_px / w_px + 0.9), dpi=130, layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        ax.imshow(img)
        ax.set_axis_off()
        labels = ", ".join(f"{t * tau:.3g}" for t in steps)
        entries = [
            LegendEntry(f"robot (URDF meshes) at t = {labels} s; earlier: translucent",
                        MESH_COLOR, "patch"),
            LegendEntry("tool path", MESH_COLOR, style={"lw": 2}),
            *legend_extra,
        ]  # fmt: skip
        fig.legend(handles=legend_handles(entries), loc="outside lower center", ncol=2)
        if title:
            fig.suptitle(tex(title))
        save_figure(fig, path)


# ------------------------------------------------------------------------------ sticks
def _stick(
    robot: Robot,
    x: Array,
    path: str | Path,
    tau: float,
    steps: Sequence[int],
    chain: Sequence[str],
    scene: Sequence[Mapping[str, Any]],
    title: str,
    legend_extra: Sequence[LegendEntry],
    seconds: Sequence[float],
) -> None:
    if not chain:
        raise InvalidInputError("a stick drawing needs the chain of frames from base to tool")
    links = robot.frame_kinematics(x, list(chain)).position  # (T, F, 3)
    tip = links[:, -1]
    with styled():
        fig = new_figure(13.0, 6.2)
        for v, (elev, azim) in enumerate(((25.0, -135.0), (12.0, -60.0))):
            ax = fig.add_subplot(1, 2, v + 1, projection="3d")
            pts = [links.reshape(-1, 3), *draw_scene_3d(ax, scene)]
            ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], "-", color="tab:red", lw=1.2)
            for i, t in enumerate(steps):
                shade = 0.3 + 0.7 * (i + 1) / len(steps)
                P = links[t - 1]
                ax.plot(P[:, 0], P[:, 1], P[:, 2], "-o", color=(0.1, 0.2, 0.6, shade),
                        lw=2.4, ms=3.5)  # fmt: skip
            _equal_3d(ax, np.vstack(pts))
            ax.view_init(elev=elev, azim=azim)  # type: ignore[attr-defined]
        entries = [
            LegendEntry(f"robot at t = {sec:.3g} s", (0.1, 0.2, 0.6, 0.3 + 0.7 * (i + 1)
                        / len(steps)), style={"lw": 2.4, "marker": "o", "ms": 3.5})
            for i, sec in enumerate(seconds)
        ]  # fmt: skip
        entries += [
            LegendEntry("link frames (dots), drawn as a polyline", "k",
                        style={"marker": "o", "ls": "none", "ms": 3.5}),
            LegendEntry("tool path", "tab:red", style={"lw": 1.2}),
            *legend_extra,
        ]  # fmt: skip
        fig.legend(handles=legend_handles(entries), loc="outside lower center",
                   ncol=min(len(entries), 3 if len(entries) > 8 else 4))  # fmt: skip
        if title:
            fig.suptitle(tex(title))
        save_figure(fig, path)


def _equal_3d(ax: Any, pts: Array) -> None:
    from matplotlib.ticker import MaxNLocator

    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 1e-3) * 1.05
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    z0 = max(mid[2] - half, lo[2] - 0.02)
    ax.set_zlim(z0, z0 + 2 * half)
    ax.set_box_aspect((1.0, 1.0, 1.0))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    ax.set_xlabel("x [m]", labelpad=6)
    ax.set_ylabel("y [m]", labelpad=6)
    ax.set_zlabel("z [m]", labelpad=6)


_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


def draw_scene_3d(ax: Axes, scene: Sequence[Mapping[str, Any]]) -> list[Array]:
    """Draw scene shapes (:mod:`ikkt.experiments.plots`) on a 3D axis; returns their points."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    pts: list[Array] = []
    for sh in scene:
        kind = sh.get("kind")
        if kind == "table":
            (x0, x1), (y0, y1) = sh["extent"]
            z = float(sh["z"])
            corners = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
            poly = Poly3DCollection([corners], alpha=0.12, facecolor="tan", edgecolor="0.6")
            ax.add_collection3d(poly)  # type: ignore[attr-defined]
        elif kind == "box":
            cs = box_corners(sh["center"], sh["rotation"], sh["size"])
            faces = [cs[list(f)] for f in _FACES]
            ax.add_collection3d(  # type: ignore[attr-defined]
                Poly3DCollection(faces, facecolor=sh.get("color", "0.5"), edgecolor="0.2",
                                 alpha=float(sh.get("alpha", 0.4)), linewidths=0.4)
            )  # fmt: skip
            pts.append(cs)
        elif kind == "sphere":
            c, r = np.asarray(sh["center"], dtype=float), float(sh["radius"])
            u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
            surf = (c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                    c[2] + r * np.cos(v))  # fmt: skip
            ax.plot_surface(  # type: ignore[attr-defined]
                *surf, color=sh.get("color", "0.5"), alpha=float(sh.get("alpha", 0.4)), linewidth=0
            )
            pts.append(c + r * np.eye(3))
            pts.append(c - r * np.eye(3))
        elif kind in ("square", "line"):
            ring = _ring_3d(sh)
            style = "-" if kind == "square" else sh.get("style", "-")
            ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=sh.get("color", "k"), ls=style,
                    lw=1.4 if kind == "square" else 1.0)  # fmt: skip
            pts.append(ring)
        else:
            raise InvalidInputError(f"unknown scene shape kind {kind!r}")
    return pts


def _ring_3d(sh: Mapping[str, Any]) -> Array:
    if sh["kind"] == "line":
        return np.asarray(sh["points"], dtype=float)
    c = np.asarray(sh["center"], dtype=float)
    R = np.asarray(sh["rotation"], dtype=float)
    hx, hy = 0.5 * np.asarray(sh["size"], dtype=float)
    loc = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0], [-hx, -hy, 0]])
    out: Array = c + loc @ R.T
    return out
