"""The viewer scene: a robot, motions overlaid on one timeline, environment shapes.

:class:`Scene` collects what to show and draws it into a viser server, either live
(:meth:`Scene.serve`, bound to 127.0.0.1) or recorded frame by frame into viser's
self-contained HTML player (:meth:`Scene.export_html`).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import re
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ikkt.checks import as_float_array
from ikkt.errors import IkktError, InvalidInputError
from ikkt.files import write_text_atomic
from ikkt.optional import extra_hint
from ikkt.robot import Robot

from . import geometry
from .shapes import Shape, normalize_shapes, parse_color, shape_points

log = logging.getLogger(__name__)
Array = NDArray[np.float64]

#: colours of the motions in the order they are added (orange, blue, purple, green, red)
PALETTE = ((230, 120, 30), (31, 119, 180), (148, 103, 189), (44, 160, 44), (214, 39, 40))
#: tool frames of the bundled robots (the path is drawn for this frame)
TOOL_FRAMES = {"panda": "panda_hand_tcp", "pr2_right_arm": "r_gripper_tool_frame"}
MAX_FRAMES = 400


@dataclass
class _Motion:
    label: str
    frames: Array  # (K, n); frame i is shown at time i·tau
    tau: float
    color: tuple[int, int, int]
    opacity: float
    tool_frame: str
    shapes: list[Shape] = field(default_factory=list)
    show_label: bool = True

    @property
    def duration(self) -> float:
        return (len(self.frames) - 1) * self.tau

    def at(self, t: float) -> tuple[float, Array]:
        """Fractional frame index and the linearly interpolated configuration at time ``t``."""
        s = float(np.clip(t / self.tau, 0.0, len(self.frames) - 1))
        i = min(int(s), len(self.frames) - 2) if len(self.frames) > 1 else 0
        w = s - i
        if len(self.frames) == 1:
            return 0.0, self.frames[0]
        return s, (1 - w) * self.frames[i] + w * self.frames[i + 1]


def motion_frames(x: ArrayLike, prefix: ArrayLike | None, n: int) -> Array:
    """The frames of a motion as the viewer shows them: ``x`` (``(T, n)``), preceded by the
    last row of ``prefix`` when one is given (so ``(T + 1, n)``).

    Raises:
        InvalidInputError: wrong shapes or NaN/inf.
    """
    xs = as_float_array(x, "x", (None, n))
    if xs.shape[0] < 1:
        raise InvalidInputError("x must have at least one configuration")
    if prefix is not None:
        pre = as_float_array(prefix, "prefix", (None, n))
        if pre.shape[0]:
            xs = np.concatenate([pre[-1:], xs])
    return xs


class Scene:
    """What the viewer shows: one robot model, several motions of it, environment shapes.

    Args:
        robot: the robot (built by :meth:`ikkt.Robot.from_urdf`; its URDF gives the meshes).
        tool_frame: frame whose path is drawn (default: the bundled robot's tool frame, else
            the model's last frame).
        package_dirs: folders for the URDF's ``package://`` URIs (default: see
            :func:`ikkt.viewer.geometry.package_dirs_of`).
        view: camera ``(azimuth, elevation)`` [degrees]: the direction from the scene's centre
            to the camera (azimuth from +x towards +y).
        title: page title.
        show_labels: write each motion's label next to its tool frame.

    Example::

        scene = Scene(ikkt.robots.panda())
        scene.add_motion(demo.x, label="demo", tau=demo.tau)
        scene.add_shapes([{"kind": "sphere", "center": (0.4, 0.2, 0.4), "radius": 0.08}])
        scene.export_html("motion.html")
    """

    def __init__(
        self,
        robot: Robot,
        *,
        tool_frame: str | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        view: tuple[float, float] = (-40.0, 25.0),
        title: str = "ikkt viewer",
        show_labels: bool = True,
    ) -> None:
        self.robot = robot
        self.tool_frame = tool_frame or TOOL_FRAMES.get(robot.name) or robot.frame_names[-1]
        robot.frame_id(self.tool_frame)
        self.package_dirs = list(package_dirs) if package_dirs else None
        self.view = (float(view[0]), float(view[1]))
        self.title = str(title)
        self.show_labels = bool(show_labels)
        self._motions: list[_Motion] = []
        self._shapes: list[Shape] = []

    # ------------------------------------------------------------------ content
    def add_motion(
        self,
        x: ArrayLike,
        *,
        label: str | None = None,
        color: object = None,
        opacity: float | None = None,
        tau: float | None = None,
        prefix: ArrayLike | None = None,
        tool_frame: str | None = None,
        shapes: Iterable[Mapping[str, Any]] = (),
        show_label: bool = True,
    ) -> None:
        """Add a motion ``x`` (``(T, n)`` [rad or m]) on the common timeline.

        Frame ``i`` of the motion is shown at time ``i·tau``; with a ``prefix`` (``(k, n)``,
        the configurations before ``x_1``) its last row is frame 0, so the motion starts at
        rest where it started.

        Args:
            x: configurations.
            label: name in the scene tree (default ``motion <i>``).
            color: colour of the robot and its tool path (default :data:`PALETTE`).
            opacity: 1 for the first motion and 0.45 for the others by default (ghosts).
            tau: time step [s] (default 0.1).
            prefix: configurations before ``x_1``.
            tool_frame: frame whose path is drawn (default the scene's).
            shapes: shapes that belong to this motion; those with ``centers`` (``(K, 3)``,
                one per frame of :func:`motion_frames`) move with it.
            show_label: write the label next to the tool frame (when the scene shows labels).

        Raises:
            InvalidInputError: wrong shapes, NaN, ``tau ≤ 0``, unknown frame or bad shapes.
        """
        xs = motion_frames(x, prefix, self.robot.n)
        tau_f = 0.1 if tau is None else float(tau)
        if not np.isfinite(tau_f) or tau_f <= 0:
            raise InvalidInputError(f"tau must be > 0 [s], got {tau!r}")
        i = len(self._motions)
        default_opacity = 1.0 if i == 0 else 0.45
        frame = tool_frame or self.tool_frame
        self.robot.frame_id(frame)
        self._motions.append(
            _Motion(
                label=str(label or f"motion {i}"),
                frames=xs,
                tau=tau_f,
                color=parse_color(PALETTE[i % len(PALETTE)] if color is None else color),
                opacity=float(np.clip(default_opacity if opacity is None else opacity, 0, 1)),
                tool_frame=frame,
                shapes=normalize_shapes(shapes),
                show_label=bool(show_label),
            )
        )

    def add_shapes(self, shapes: Iterable[Mapping[str, Any]]) -> None:
        """Add static environment shapes (see :mod:`ikkt.viewer.shapes`)."""
        self._shapes.extend(normalize_shapes(shapes))

    @property
    def duration(self) -> float:
        """Length of the timeline [s]: the longest motion."""
        return max((m.duration for m in self._motions), default=0.0)

    @property
    def labels(self) -> tuple[str, ...]:
        """Labels of the motions, in the order added."""
        return tuple(m.label for m in self._motions)

    @property
    def drawn_labels(self) -> tuple[str, ...]:
        """Labels written into the picture (those of motions added with ``show_label=True``;
        none when the scene does not show labels)."""
        return tuple(m.label for m in self._motions if m.show_label) if self.show_labels else ()

    def timeline(self, max_frames: int = MAX_FRAMES) -> Array:
        """Times [s] at which the export records the scene: the finest motion step, capped."""
        if self.duration <= 0:
            return np.zeros(1)
        dt = min(m.tau for m in self._motions if m.duration > 0)
        n = int(min(max(2, max_frames), np.ceil(self.duration / dt - 1e-9) + 1))
        return np.linspace(0.0, self.duration, n)

    def tool_path(self, index: int = 0) -> Array:
        """``(K, 3)`` world positions [m] of the tool frame at every frame of motion ``index``."""
        m = self._motions[index]
        return self.robot.frame_kinematics(m.frames, [m.tool_frame]).position[:, 0]

    # ------------------------------------------------------------------ output
    def export_html(self, path: str | Path, *, max_frames: int = MAX_FRAMES) -> Path:
        """Write a self-contained HTML player (no server, no network needed) atomically.

        The file holds viser's client and the recorded scene (meshes and one pose update per
        frame of :meth:`timeline`); its bar at the bottom plays, pauses and scrubs. Opening it
        with ``#t=SECONDS`` (e.g. ``motion.html#t=1.5``) pauses at that time.

        A scene without motions gives a still picture of its shapes.

        Returns:
            The path written.
        """
        times = self.timeline(max_frames)
        with _quiet():
            server = _viser().ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
        try:
            drawn = _Drawn(self, server)
            drawn.set_time(0.0)
            recorder = server.get_scene_serializer()
            for a, b in zip(times[:-1], times[1:], strict=True):
                recorder.insert_sleep(float(b - a))
                drawn.set_time(float(b))
            html = _with_time_fragment(recorder.as_html(), self.duration, self.title)
        finally:
            with _quiet():
                server.stop()
        return write_text_atomic(path, html)

    def serve(self, port: int = 8080, *, block: bool = True) -> LiveViewer:
        """Start a live viewer on ``http://127.0.0.1:port`` (only this machine can connect).

        The control panel has a time slider [s], play and loop switches. If ``port`` is taken,
        viser tries the next ones; :attr:`LiveViewer.url` tells the one used.

        Args:
            port: first port to try.
            block: wait until Ctrl-C, then stop the server; ``False`` returns at once.
        """
        self._require_motion()
        live = LiveViewer(self, port)
        if block:
            live.wait()
        return live

    def _require_motion(self) -> None:
        if not self._motions:
            raise InvalidInputError("the scene has no motion; call add_motion first")

    # ------------------------------------------------------------------ framing
    def bounds(self) -> tuple[Array, Array]:
        """Axis-aligned box ``(lo, hi)`` [m] around the robot along all motions and the shapes
        (planes, such as table tops, only when there is no motion)."""
        parts = geometry.visual_parts(self.robot, self.package_dirs)
        pts = []
        for m in self._motions:
            ks = sorted({0, len(m.frames) // 2, len(m.frames) - 1})
            poses = geometry.joint_poses(self.robot, m.frames[ks])
            for p in parts:
                lo, hi = p.vertices.min(axis=0), p.vertices.max(axis=0)
                box = np.array([[a, b, c, 1.0] for a in (lo[0], hi[0])
                                for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])  # fmt: skip
                for pose in poses[:, p.joint]:
                    pts.append((pose @ p.placement @ box.T).T[:, :3])
        for s in self._shapes + [s for m in self._motions for s in m.shapes]:
            if s["kind"] != "plane" or not self._motions:  # tables and floors may run off
                pts.append(shape_points(s))
        allp = np.concatenate(pts) if pts else np.zeros((1, 3))
        return allp.min(axis=0), allp.max(axis=0)

    def camera(self, fov_deg: float = 40.0, aspect: float = 4 / 3) -> tuple[Array, Array]:
        """Camera ``(position, look_at)`` [m] that frames :meth:`bounds` from :attr:`view`.

        The camera looks at the centre of the bounds from the direction :attr:`view`, as close
        as it can with every corner of the bounds inside a ``fov_deg`` (vertical) view of the
        given width/height ``aspect``, plus a 5 % margin.
        """
        lo, hi = self.bounds()
        center = 0.5 * (lo + hi)
        az, el = np.radians(self.view[0]), np.radians(self.view[1])
        back = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        fwd = -back
        right = np.cross(fwd, [0.0, 0.0, 1.0])
        right /= max(float(np.linalg.norm(right)), 1e-9)
        up = np.cross(right, fwd)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0])
                            for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]) - center  # fmt: skip
        tan_v = np.tan(0.5 * np.radians(fov_deg))
        tan_h = tan_v * aspect
        depth = corners @ fwd
        need = np.maximum(np.abs(corners @ right) / tan_h, np.abs(corners @ up) / tan_v) - depth
        dist = max(1.05 * float(need.max()), 0.3)
        return center + dist * back, center


class _Drawn:
    """The scene's nodes in one viser server, and how to pose them at a time."""

    def __init__(self, scene: Scene, server: Any) -> None:
        self.scene = scene
        self.server = server
        s = server.scene
        # viser's default up direction is +z, as ikkt's. Default lights without shadows and a
        # hemisphere light instead of the image-based environment: saturated colours, no
        # shadow acne, and a quick first picture under software rendering.
        s.configure_environment_map(None)
        s.configure_default_lights(True, cast_shadow=False)
        s.add_light_hemisphere("/light", ground_color=(110, 110, 110), intensity=0.8)
        parts = geometry.visual_parts(scene.robot, scene.package_dirs)
        if not any(sh["kind"] == "plane" for sh in scene._shapes):
            s.add_grid("/ground", width=2.0, height=2.0, cell_size=0.1, plane="xy")
        for sh in scene._shapes:
            _add_shape(s, f"/environment/{_slug(sh['label'])}", sh)
        self._joints: list[dict[int, Any]] = []
        self._moving: list[list[tuple[Any, Array]]] = []
        self._last: dict[int, tuple[Array, Array]] = {}
        model = scene.robot.model
        for k, m in enumerate(scene._motions):
            root = f"/motions/{_slug(m.label, k)}"
            frames = {
                j: s.add_frame(f"{root}/robot/joint{j}", show_axes=False)
                for j in range(model.njoints)
            }
            for p in parts:
                wxyz, pos = geometry.wxyz_position(p.placement)
                s.add_mesh_simple(
                    f"{root}/robot/joint{p.joint}/{_slug(p.name)}", p.vertices, p.faces,
                    color=m.color, opacity=None if m.opacity >= 1 else m.opacity,
                    wxyz=wxyz, position=pos,
                )  # fmt: skip
            if scene.show_labels and m.show_label:  # the motion's name, by its tool frame
                tool = model.frames[scene.robot.frame_id(m.tool_frame)]
                s.add_label(
                    f"{root}/robot/joint{int(tool.parentJoint)}/label", m.label,
                    position=np.asarray(tool.placement.translation),
                    anchor=("bottom-right", "top-left", "bottom-left", "top-right")[k % 4],
                )  # fmt: skip
            path = scene.tool_path(k)
            if len(path) > 1:
                seg = np.stack([path[:-1], path[1:]], axis=1)
                s.add_line_segments(
                    f"{root}/tool_path", seg, m.color, thickness=3.0, thickness_units="screen"
                )
            moving = []
            for sh in m.shapes:
                h = _add_shape(s, f"{root}/{_slug(sh['label'])}", sh, m.opacity)
                if "centers" in sh and h is not None:
                    moving.append((h, np.asarray(sh["centers"])))
            self._joints.append(frames)
            self._moving.append(moving)
        # The camera last, then the up direction again: viser's client places its initial
        # camera when the first camera message arrives and again when the root orientation
        # changes, so re-sending the (default, +z) up direction after both camera messages
        # makes the player frame the scene on every load, not only on some.
        position, look_at = scene.camera()
        server.initial_camera.fov = np.radians(40.0)
        server.initial_camera.position = position
        server.initial_camera.look_at = look_at
        s.set_up_direction("+z")

    def set_time(self, t: float) -> None:
        """Pose every motion's robot and moving shapes at time ``t`` [s] (changes only)."""
        for k, m in enumerate(self.scene._motions):
            s, x = m.at(t)
            poses = geometry.joint_poses(self.scene.robot, x[None])[0]
            for j, handle in self._joints[k].items():
                self._set(handle, *geometry.wxyz_position(poses[j]))
            for handle, centers in self._moving[k]:
                i = min(int(s), len(centers) - 1)
                w = min(s - i, 1.0) if i + 1 < len(centers) else 0.0
                c = centers[i] if w == 0 else (1 - w) * centers[i] + w * centers[i + 1]
                self._set(handle, None, c)

    def _set(self, handle: Any, wxyz: Array | None, position: Array) -> None:
        last = self._last.get(id(handle))
        if (
            last is not None
            and np.allclose(last[1], position, atol=1e-7)
            and (wxyz is None or np.allclose(last[0], wxyz, atol=1e-7))
        ):
            return
        if wxyz is not None:
            handle.wxyz = wxyz
        handle.position = position
        self._last[id(handle)] = (wxyz if wxyz is not None else np.zeros(4), position)


def _add_shape(s: Any, name: str, sh: Shape, opacity: float = 1.0) -> Any:
    """Add one normalised shape to a viser scene; returns the handle that carries its pose."""
    color = sh["color"]
    alpha = sh["alpha"] * opacity
    op = None if alpha >= 1 else alpha
    if sh["kind"] == "line":
        pts = sh["points"]
        seg = np.stack([pts[:-1], pts[1:]], axis=1)
        return s.add_line_segments(name, seg, color, thickness=2.0, thickness_units="screen")
    wxyz, _ = geometry.wxyz_position(_pose(sh.get("rotation", np.eye(3)), np.zeros(3)))
    c = np.asarray(sh["center"])
    if sh["kind"] == "sphere":
        return s.add_icosphere(name, sh["radius"], color, opacity=op, position=c)
    if sh["kind"] == "box":
        return s.add_box(name, color, tuple(sh["size"]), opacity=op, wxyz=wxyz, position=c)
    rot = np.asarray(sh["rotation"])
    if sh["kind"] == "plane":  # a 2 cm slab whose top is the plane
        return s.add_box(
            name, color, (*sh["size"], 0.02), opacity=op, wxyz=wxyz, position=c - 0.01 * rot[:, 2]
        )
    # square: a faint fill 1 mm above its plane and an outline
    frame = s.add_frame(name, show_axes=False, wxyz=wxyz, position=c)
    sx, sy = 0.5 * np.asarray(sh["size"])
    corners = np.array([[-sx, -sy, 0.002], [sx, -sy, 0.002], [sx, sy, 0.002], [-sx, sy, 0.002]])
    seg = np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)
    s.add_line_segments(f"{name}/outline", seg, color, thickness=3.0, thickness_units="screen")
    s.add_box(f"{name}/fill", color, (2 * sx, 2 * sy, 0.002), opacity=0.35 * alpha,
              position=(0.0, 0.0, 0.001))  # fmt: skip
    return frame


def _pose(rotation: ArrayLike, position: ArrayLike) -> Array:
    out = np.eye(4)
    out[:3, :3] = np.asarray(rotation)
    out[:3, 3] = np.asarray(position)
    return out


class LiveViewer:
    """A running live viewer (see :meth:`Scene.serve`).

    Attributes:
        url: ``http://127.0.0.1:<port>``.
        port: the port used.
    """

    def __init__(self, scene: Scene, port: int) -> None:
        with _quiet():
            self._server = _viser().ViserServer(host="127.0.0.1", port=int(port), verbose=False)
        self.port = int(self._server.get_port())
        self.url = f"http://127.0.0.1:{self.port}"
        self._drawn = _Drawn(scene, self._server)
        gui = self._server.gui
        gui.configure_theme(show_share_button=False)  # sharing would tunnel through viser.studio
        dur = scene.duration
        step = min(m.tau for m in scene._motions)
        self._slider = gui.add_slider(
            "time [s]", min=0.0, max=max(dur, step), step=step, initial_value=0.0
        )
        self._play = gui.add_checkbox("play", initial_value=True)
        self._loop = gui.add_checkbox("loop", initial_value=True)
        self._slider.on_update(lambda _: self._drawn.set_time(float(self._slider.value)))
        self._drawn.set_time(0.0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(dur,), daemon=True)
        self._thread.start()

    def set_time(self, t: float) -> None:
        """Pause and show time ``t`` [s]."""
        self._play.value = False
        self._slider.value = float(t)
        self._drawn.set_time(float(t))

    def _run(self, duration: float) -> None:
        last = time.monotonic()
        while not self._stop.wait(1 / 30):
            now = time.monotonic()
            if self._play.value and duration > 0:
                t = float(self._slider.value) + (now - last)
                if t > duration:
                    t = t % duration if self._loop.value else duration
                self._slider.value = t
            last = now

    def wait(self) -> None:
        """Block until Ctrl-C, then stop the viewer."""
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def stop(self) -> None:
        """Stop the playback thread and the server."""
        self._stop.set()
        self._thread.join(timeout=2)
        with _quiet():
            self._server.stop()


# ------------------------------------------------------------------ helpers
def _viser() -> Any:
    try:
        import viser
    except ImportError as exc:
        raise IkktError(MISSING_EXTRA) from exc
    return viser


MISSING_EXTRA = f"the viewer needs the 'viewer' extra: {extra_hint('viewer')}"


@contextlib.contextmanager
def _quiet() -> Any:
    """Keep viser's banner and "server stopped" lines off stdout (they go to the log)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        yield
    if buf.getvalue().strip():
        log.debug("viser: %s", buf.getvalue().strip())


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _slug(text: str, index: int | None = None) -> str:
    s = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_") or "item"
    return s if index is None else f"{index}_{s}"


_TIME_SCRIPT = """<script>
/* ikkt: open this file with #t=SECONDS to pause the player at that time. */
(function () {
  var DURATION = %(duration)s;
  function wanted() {
    var m = /(?:^|[#&])t=([-+0-9.eE]+)/.exec(location.hash);
    return m ? parseFloat(m[1]) : null;
  }
  function press(track, t) {
    var r = track.getBoundingClientRect();
    var f = Math.min(Math.max(t / DURATION, 0), 1);
    var x = r.left + f * r.width, y = r.top + r.height / 2;
    track.dispatchEvent(new MouseEvent("mousedown",
      {bubbles: true, cancelable: true, clientX: x, clientY: y, button: 0, buttons: 1}));
    document.dispatchEvent(new MouseEvent("mouseup",
      {bubbles: true, clientX: x, clientY: y, button: 0}));
  }
  function apply() {
    var t = wanted();
    if (t === null || !isFinite(t) || DURATION <= 0) return;
    document.documentElement.removeAttribute("data-ikkt-time");
    var tries = 0;
    var timer = setInterval(function () {
      var track = document.querySelector(".mantine-Slider-track");
      if (++tries > 1200) { clearInterval(timer); return; }
      if (!track || track.getBoundingClientRect().width <= 0) return;
      clearInterval(timer);
      /* the first press pauses the player; one more playback tick may still run, so press
         again once it is paused */
      press(track, t);
      setTimeout(function () {
        press(track, t);
        document.documentElement.setAttribute("data-ikkt-time", String(t));
      }, 300);
    }, 50);
  }
  window.addEventListener("hashchange", apply);
  window.addEventListener("load", apply);
})();
</script>
"""


def _with_time_fragment(html: str, duration: float, title: str) -> str:
    """viser's HTML with the ``#t=`` script, a title and the scene facts in a meta tag."""
    meta = json.dumps({"generator": "ikkt.viewer", "duration_s": duration})
    head = f'<meta name="ikkt-viewer" content="{_attr(meta)}" />'
    html = re.sub(r"<title>.*?</title>", f"<title>{_attr(title)}</title>", html, count=1)
    html = html.replace("</head>", head + "</head>", 1)
    script = _TIME_SCRIPT % {"duration": repr(float(duration))}
    idx = html.rfind("</body>")
    return html[:idx] + script + html[idx:] if idx >= 0 else html + script


def _attr(text: str) -> str:
    return text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
