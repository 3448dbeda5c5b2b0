"""Figures for the experiments: learned weights, task-space paths, robot key frames (PNG).

matplotlib is an optional dependency (``pip install ikkt[plot]``); it is imported when a plot is
made. Figures are drawn on the Agg canvas without pyplot (no global state, no display needed)
and written with the one atomic writer of every ikkt output (:mod:`ikkt.files`).

Scenes are lists of plain dicts, so task modules need no matplotlib types:

* ``{"kind": "table", "z": z, "extent": ((x0, x1), (y0, y1))}``: a horizontal plane [m];
* ``{"kind": "box", "center": (3,), "rotation": (3, 3), "size": (3,), "color", "alpha"}``:
  an oriented box (side lengths along the rotation's columns) [m];
* ``{"kind": "square", "center": (3,), "rotation": (3, 3), "size": (2,), "color"}``: a
  rectangle outline in the rotation's x–y plane (a target on a table);
* ``{"kind": "line", "points": (k, 3), "color", "style", "label"}``: a polyline.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ikkt.errors import IkktError, InvalidInputError
from ikkt.files import write_bytes_atomic

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ikkt.robot import Robot

Array = NDArray[np.float64]
Scene = Sequence[Mapping[str, Any]]
COLORS = (
    "tab:blue",
    "tab:orange",
    "tab:green",
    "tab:red",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
)


def _figure(width: float, height: float) -> Figure:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise IkktError(
            "plots need matplotlib: pip install 'ikkt[plot]' (or pip install matplotlib)"
        ) from exc
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` as PNG to ``path`` atomically; returns the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    data = buf.getvalue()
    return write_bytes_atomic(path, data)


# ------------------------------------------------------------------------------ weights
def plot_weights(
    features: Sequence[str],
    theta_true: Sequence[float | None] | None,
    theta_learned: Sequence[float | None] | Mapping[str, Sequence[float | None]],
    path: str | Path,
    title: str | None = None,
) -> Path:
    """Bar chart of true and learned weights per feature.

    Args:
        features: feature (parameter) names.
        theta_true: ``(p,)`` true weights (``None`` entries and ``None`` overall: not drawn).
        theta_learned: ``(p,)`` learned weights, or several such by label; ``None`` entries
            (unidentifiable parameters) are marked "n/a".
        path: PNG file to write.
        title: figure title.
    """
    p = len(features)
    series: dict[str, Sequence[float | None]] = {}
    if theta_true is not None:
        series["θ* (true)"] = theta_true
    if isinstance(theta_learned, Mapping):
        series.update({f"θ̂ {k}": v for k, v in theta_learned.items()})
    else:
        series["θ̂ (learned)"] = theta_learned
    for label, vals in series.items():
        if len(vals) != p:
            raise InvalidInputError(f"plot_weights: {label} has {len(vals)} values for {p} names")
    fig = _figure(max(6.0, 0.9 * p + 2), 4.0)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / max(len(series), 1)
    xs = np.arange(p)
    top = max((float(v) for vals in series.values() for v in vals if v is not None), default=1.0)
    for i, (label, vals) in enumerate(series.items()):
        pos = xs - 0.4 + width * (i + 0.5)
        h = [0.0 if v is None else float(v) for v in vals]
        color = "0.25" if label.startswith("θ*") else COLORS[i % len(COLORS)]
        ax.bar(pos, h, width * 0.95, label=label, color=color)
        for x, v in zip(pos, vals, strict=True):
            if v is None:
                ax.text(x, 0.02 * top, "n/a", ha="center", va="bottom", rotation=90, fontsize=8)
    ax.set_xticks(xs)
    ax.set_xticklabels(list(features), rotation=30, ha="right")
    ax.set_ylabel("θ (normalised)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    return save_figure(fig, path)


# ------------------------------------------------------------------------------ 3D helpers
def _set_equal(ax: Axes, pts: Array) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.5 * max(float(np.max(hi - lo)), 1e-3) * 1.05
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    z0 = max(mid[2] - half, lo[2] - 0.02)
    ax.set_zlim(z0, z0 + 2 * half)  # type: ignore[attr-defined]
    ax.set_box_aspect((1.0, 1.0, 1.0))  # type: ignore[arg-type]
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")  # type: ignore[attr-defined]


def _box_corners(center: ArrayLike, rotation: ArrayLike, size: ArrayLike) -> Array:
    c = np.asarray(center, dtype=float)
    R = np.asarray(rotation, dtype=float)
    h = 0.5 * np.asarray(size, dtype=float)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    out: Array = c + (signs * h) @ R.T
    return out


_FACES = ((0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5))


def draw_scene(ax: Axes, scene: Scene, top_view: bool = False) -> list[Array]:
    """Draw scene shapes on a 3D axis (or, ``top_view``, their x–y outline on a 2D axis).

    Returns:
        Points of the shapes (for the axis limits).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    pts: list[Array] = []
    for sh in scene:
        kind = sh.get("kind")
        if kind == "table":
            (x0, x1), (y0, y1) = sh["extent"]
            z = float(sh["z"])
            corners = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]])
            if top_view:
                continue
            poly = Poly3DCollection([corners], alpha=0.12, facecolor="tan", edgecolor="0.6")
            ax.add_collection3d(poly)  # type: ignore[attr-defined]
        elif kind == "box":
            cs = _box_corners(sh["center"], sh["rotation"], sh["size"])
            color, alpha = sh.get("color", "0.5"), float(sh.get("alpha", 0.4))
            if top_view:
                top = cs[[1, 3, 7, 5, 1]]
                ax.fill(top[:, 0], top[:, 1], color=color, alpha=alpha)
            else:
                faces = [cs[list(f)] for f in _FACES]
                ax.add_collection3d(  # type: ignore[attr-defined]
                    Poly3DCollection(
                        faces, facecolor=color, edgecolor="0.2", alpha=alpha, linewidths=0.4
                    )
                )
            pts.append(cs)
        elif kind == "square":
            c = np.asarray(sh["center"], dtype=float)
            R = np.asarray(sh["rotation"], dtype=float)
            hx, hy = 0.5 * np.asarray(sh["size"], dtype=float)
            loc = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0], [-hx, -hy, 0]])
            ring = c + loc @ R.T
            color = sh.get("color", "tab:green")
            if top_view:
                ax.plot(ring[:, 0], ring[:, 1], color=color, lw=1.5)
            else:
                ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color=color, lw=1.5)
            pts.append(ring)
        elif kind == "line":
            P = np.asarray(sh["points"], dtype=float)
            kw = {"color": sh.get("color", "k"), "ls": sh.get("style", "-"), "lw": 1.0}
            if sh.get("label"):
                kw["label"] = sh["label"]
            if top_view:
                ax.plot(P[:, 0], P[:, 1], **kw)
            else:
                ax.plot(P[:, 0], P[:, 1], P[:, 2], **kw)
            pts.append(P)
        else:
            raise InvalidInputError(f"unknown scene shape kind {kind!r}")
    return pts


def frame_positions(robot: Robot, xs: ArrayLike, frame: str) -> Array:
    """``(K, 3)`` world positions of ``frame`` along a trajectory ``xs`` ``(K, n)``."""
    arr = np.atleast_2d(np.asarray(xs, dtype=float))
    out: Array = robot.frame_kinematics(arr, [frame]).position[:, 0]
    return out


# ------------------------------------------------------------------------------ paths
def plot_paths(
    robot: Robot,
    frame: str,
    demos_x: Sequence[ArrayLike],
    reproduced_x: Sequence[ArrayLike],
    path: str | Path,
    labels: Sequence[str] | None = None,
    scenes: Sequence[Scene] | None = None,
    title: str | None = None,
) -> Path:
    """Task-space paths of ``frame``: demonstrations (dots) and reproduced motions (lines).

    Draws a 3D view and a top view. Pair ``i`` of ``demos_x`` / ``reproduced_x`` (each
    ``(T, n)`` joint trajectories) shares a colour; ``scenes[i]`` (optional) is drawn with it.

    Args:
        robot: the robot model.
        frame: the frame whose path is drawn.
        demos_x: demonstrated joint trajectories.
        reproduced_x: reproduced joint trajectories (may be empty).
        path: PNG file to write.
        labels: one label per demonstration.
        scenes: one scene (list of shapes, see the module docstring) per demonstration.
        title: figure title.
    """
    if reproduced_x and len(reproduced_x) != len(demos_x):
        raise InvalidInputError("plot_paths: as many reproduced motions as demonstrations needed")
    fig = _figure(14.0, 5.5)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    pts: list[Array] = []
    for i, xd in enumerate(demos_x):
        color = COLORS[i % len(COLORS)]
        name = labels[i] if labels else f"demo {i + 1}"
        if scenes is not None:
            pts += draw_scene(ax3, scenes[i])
            draw_scene(ax2, [s for s in scenes[i] if s.get("kind") != "table"], top_view=True)
        pd = frame_positions(robot, xd, frame)
        ax3.plot(pd[:, 0], pd[:, 1], pd[:, 2], ".", color=color, ms=3)
        ax2.plot(pd[:, 0], pd[:, 1], ".", color=color, ms=3, label=f"{name}: demonstration")
        pts.append(pd)
        if reproduced_x:
            pr = frame_positions(robot, reproduced_x[i], frame)
            ax3.plot(pr[:, 0], pr[:, 1], pr[:, 2], "-", color=color, lw=1.2)
            ax2.plot(pr[:, 0], pr[:, 1], "-", color=color, lw=1.2, label=f"{name}: reproduced")
            pts.append(pr)
    allp = np.vstack(pts)
    _set_equal(ax3, allp)
    ax3.view_init(elev=28, azim=-130)  # type: ignore[attr-defined]
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.grid(alpha=0.3)
    ax2.set_title("top view (dots: demonstrations, lines: reproduced)", fontsize=9)
    ax2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


# ------------------------------------------------------------------------------ key frames
def plot_robot_keyframes(
    robot: Robot,
    x_traj: ArrayLike,
    path: str | Path,
    frames: Sequence[str],
    times: Sequence[int] | None = None,
    scene: Scene | None = None,
    title: str | None = None,
    views: Sequence[tuple[float, float]] = ((25.0, -135.0), (10.0, -60.0)),
) -> Path:
    """3D rendering of a motion: the robot's skeleton at key frames plus the tip's path.

    The skeleton is the polyline through the world positions of ``frames`` (base to tip);
    later key frames are drawn darker.

    Args:
        robot: the robot model.
        x_traj: ``(T, n)`` joint trajectory.
        path: PNG file to write.
        frames: frame names from the base to the tip.
        times: key time steps ``t ∈ 1..T`` (default: 5 evenly spaced).
        scene: shapes drawn with the robot (see the module docstring).
        title: figure title.
        views: ``(elevation, azimuth)`` [deg] of the panels.
    """
    x = np.atleast_2d(np.asarray(x_traj, dtype=float))
    T = x.shape[0]
    ts = list(times) if times is not None else sorted({int(v) for v in np.linspace(1, T, 5)})
    bad = [t for t in ts if not 1 <= t <= T]
    if bad:
        raise InvalidInputError(f"plot_robot_keyframes: times {bad} outside 1..{T}")
    kin = robot.frame_kinematics(x, list(frames))
    links = kin.position  # (T, F, 3)
    tip = links[:, -1]
    fig = _figure(6.0 * len(views), 5.8)
    for v, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), v + 1, projection="3d")
        pts: list[Array] = [links.reshape(-1, 3)]
        if scene is not None:
            pts += draw_scene(ax, scene)
        ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], "-", color="tab:red", lw=1.0, label="tip path")
        for i, t in enumerate(ts):
            shade = 0.25 + 0.75 * (i + 1) / len(ts)
            P = links[t - 1]
            ax.plot(
                P[:, 0],
                P[:, 1],
                P[:, 2],
                "-o",
                color=(0.1, 0.2, 0.6, shade),
                lw=2.2,
                ms=3,
                label=f"t = {t}",
            )
        _set_equal(ax, np.vstack(pts))
        ax.view_init(elev=elev, azim=azim)  # type: ignore[attr-defined]
        if v == 0:
            ax.legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


# ------------------------------------------------------------------------------ held-out
def plot_heldout_paths(
    robot: Robot,
    frame: str,
    demos_x: Mapping[str, ArrayLike],
    motions: Mapping[str, Mapping[str, ArrayLike]],
    path: str | Path,
    tau: float,
    title: str | None = None,
) -> Path:
    """Tool position over time on held-out scenes: the demonstration and every method.

    One row of three panels (x, y, z [m] against time [s]) per scene; the demonstration as
    black dots, each method's motion as a line (one colour per method, the same in every row).

    Args:
        robot: the robot model.
        frame: the tool frame.
        demos_x: ``{scene: (T, n)}`` demonstrated joint trajectories.
        motions: ``{method: {scene: (T, n)}}`` planned or predicted joint trajectories.
        path: PNG file to write.
        tau: time step [s].
        title: figure title.
    """
    scenes = list(demos_x)
    if not scenes:
        raise InvalidInputError("plot_heldout_paths: no held-out scenes")
    fig = _figure(13.0, 2.6 * len(scenes) + 0.8)
    methods = list(motions)
    for i, scene in enumerate(scenes):
        pd = frame_positions(robot, demos_x[scene], frame)
        t = tau * np.arange(1, pd.shape[0] + 1)
        for c, label in enumerate("xyz"):
            ax = fig.add_subplot(len(scenes), 3, 3 * i + c + 1)
            ax.plot(t, pd[:, c], "k.", ms=3, label="demonstration")
            for k, m in enumerate(methods):
                if scene not in motions[m]:
                    continue
                pm = frame_positions(robot, motions[m][scene], frame)
                ax.plot(t, pm[:, c], "-", color=COLORS[k % len(COLORS)], lw=1.1, label=m)
            ax.set_ylabel(f"{label} [m]")
            ax.grid(alpha=0.3)
            if c == 1:
                ax.set_title(scene, fontsize=9)
            if i == len(scenes) - 1:
                ax.set_xlabel("t [s]")
            if i == 0 and c == 2:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)
