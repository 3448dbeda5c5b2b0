"""The 3D viewer (``ikkt.viewer``, ``ikkt show``): files, shapes, HTML export, live server, and
the export rendered in a real headless Chromium.

The browser test needs Debian's ``chromium`` at /usr/bin/chromium and the viewer extra
(``pip install -e '.[viewer]'``); it skips, saying which is missing, without them. With
``IKKT_WRITE_FIGURES=1`` it also writes docs/figures/viewer_box_slide.png.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from ikkt import Demonstration, InvalidInputError, RobotModelError, robots
from ikkt.cli import main
from ikkt.files import write_atomic, write_json_atomic
from ikkt.optional import extra_hint
from ikkt.viewer import (
    MISSING_EXTRA,
    Scene,
    available,
    load_motion,
    moving_shapes,
    normalize_shape,
    parse_color,
    robot_for,
    scene_for,
    shapes_from_problem,
)

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"  # Debian's chromium package
needs_viser = pytest.mark.skipif(not available(), reason="viewer extra (viser) not installed")


@pytest.fixture(scope="module")
def panda():
    return robots.panda()


@pytest.fixture(scope="module")
def box_files(tmp_path_factory):
    """A box-slide demonstration (.npz) and a re-plan of its scene with uniform θ (.json)."""
    from ikkt.experiments import box_slide as bs

    folder = tmp_path_factory.mktemp("box_slide")
    pb = bs.box_slide_problem(T=30)
    pl = bs.default_placements()[0]
    y = bs.scene_env(pl)
    demos, _ = bs.generate_demos(pb, [pl])
    demo = demos[0].copy(name="demo")
    uniform = {k: 1.0 / len(bs.PARAMETERS) for k in bs.PARAMETERS}
    sol = bs.solve_scene(pb, uniform, y)
    assert sol.converged
    replan = {
        "name": "re-plan, uniform θ",
        "x": sol.x,
        "joint_names": list(pb.robot.joint_names),
        "tau": pb.tau,
        "y": y,
    }
    return demo.save(folder / "demo.npz"), write_json_atomic(folder / "replan.json", replan), demo


# ------------------------------------------------------------------ files and robots
def test_motion_files_load_with_names_time_and_environment(tmp_path, panda) -> None:
    rng = np.random.default_rng(0)
    x = panda.home + 0.1 * rng.standard_normal((12, 7))
    demo = Demonstration(x, {"target": [0.4, 0.2, 0.3]}, name="d", tau=0.05,
                         joint_names=panda.joint_names)  # fmt: skip
    npz = load_motion(demo.save(tmp_path / "d.npz"))
    assert npz.label == "d" and npz.tau == 0.05 and np.allclose(npz.x, x)
    assert np.allclose(npz.y["target"], [0.4, 0.2, 0.3])
    # CSV with the columns in another order: for_robot puts them back in the robot's order
    order = [6, 0, 1, 2, 3, 4, 5]
    names = [panda.joint_names[i] for i in order]
    csv = tmp_path / "r.csv"
    rows = ["time," + ",".join(names)]
    rows += [f"{0.1 * (k + 1)}," + ",".join(f"{v:.17g}" for v in x[k, order]) for k in range(12)]
    csv.write_text("\n".join(rows) + "\n")
    m = load_motion(csv)
    assert m.tau == pytest.approx(0.1)
    xr, _ = m.for_robot(panda)
    assert np.allclose(xr, x)
    js = tmp_path / "plan.json"
    js.write_text(json.dumps({"x": x.tolist(), "converged": True}))
    mj = load_motion(js)
    assert mj.label == "plan" and mj.joint_names is None and mj.tau is None
    assert np.allclose(mj.for_robot(panda)[0], x)


def test_motion_file_errors_name_the_file_and_the_fix(tmp_path, panda) -> None:
    bad = tmp_path / "result.json"
    bad.write_text(json.dumps({"theta": [1, 2]}))
    with pytest.raises(InvalidInputError, match=r"needs an \"x\" array; it has theta"):
        load_motion(bad)
    other = tmp_path / "motion.txt"
    other.write_text("1 2 3")
    with pytest.raises(InvalidInputError, match="unknown file type"):
        load_motion(other)
    with pytest.raises(InvalidInputError, match="does not exist"):
        load_motion(tmp_path / "missing.npz")
    js = tmp_path / "six.json"
    js.write_text(json.dumps({"x": np.zeros((3, 6)).tolist()}))
    with pytest.raises(InvalidInputError, match="6 columns but robot 'panda' has 7"):
        load_motion(js).for_robot(panda)


def test_robot_is_recognised_from_joint_names(tmp_path, panda) -> None:
    pr2 = robots.pr2_right_arm()
    p = Demonstration(np.tile(panda.home, (2, 1)), joint_names=panda.joint_names)
    q = Demonstration(np.tile(pr2.home, (2, 1)), joint_names=pr2.joint_names)
    m_panda, m_pr2 = load_motion(p.save(tmp_path / "p.npz")), load_motion(q.save(tmp_path / "q"))
    assert robot_for([m_panda]).name == "panda"
    assert robot_for([m_pr2]).name == "pr2_right_arm"
    assert robot_for([m_panda], robot="pr2_right_arm").name == "pr2_right_arm"
    odd = load_motion(Demonstration(np.zeros((2, 2)), joint_names=["a", "b"]).save(tmp_path / "o"))
    with pytest.raises(RobotModelError, match="not those of a bundled robot; give --urdf"):
        robot_for([odd])
    js = tmp_path / "x.json"
    js.write_text(json.dumps({"x": [[0.0] * 7]}))
    with pytest.raises(RobotModelError, match="give --robot"):
        robot_for([load_motion(js)])
    assert robot_for([load_motion(js)], default="panda").name == "panda"
    with pytest.raises(RobotModelError, match="unknown robot 'ur5'"):
        robot_for([m_panda], robot="ur5")


def test_urdf_robot_and_meshes_cached_per_urdf(tmp_path, panda) -> None:
    from ikkt.viewer import geometry

    m = load_motion(
        Demonstration(np.tile(panda.home, (2, 1)), joint_names=panda.joint_names).save(
            tmp_path / "p.npz"
        )
    )
    r = robot_for([m], urdf=panda.source["urdf"])
    assert r.joint_names == panda.joint_names
    parts = geometry.visual_parts(r)
    assert {p.name for p in parts} >= {"panda_link0_0", "panda_hand_0"}
    assert all(p.faces.max() < len(p.vertices) for p in parts)
    again = geometry.visual_parts(robot_for([m], urdf=panda.source["urdf"]))
    assert all(a.vertices is b.vertices for a, b in zip(parts, again, strict=True))  # cached
    hand = {p.name: p for p in parts}["panda_hand_0"]
    assert hand.joint == r.model.getJointId("panda_joint7")  # fused onto the last moving joint


def test_copied_urdf_finds_example_robot_data_meshes(tmp_path) -> None:
    """The tutorial's UR5: its URDF copied out of example-robot-data, without the meshes, still
    names them package://example-robot-data/...; the installed package provides them."""
    from ikkt import Robot
    from ikkt.viewer import geometry

    text = (robots.robots_dir() / "ur_description/urdf/ur5_robot.urdf").read_text()
    assert "package://example-robot-data/robots/ur_description/meshes" in text
    (tmp_path / "urdf").mkdir()
    urdf = tmp_path / "urdf" / "ur5_robot.urdf"
    urdf.write_text(text)
    parts = geometry.visual_parts(Robot.from_urdf(urdf))
    assert {p.name for p in parts} >= {"base_link_0", "wrist_3_link_0"}
    # a package nobody provides: the error says what --package-dir must hold
    other = tmp_path / "urdf" / "mine.urdf"
    other.write_text(
        text.replace("package://example-robot-data/robots/ur_description", "package://my_arm")
    )
    with pytest.raises(
        RobotModelError, match="holds a folder named 'my_arm' with --package-dir DIR"
    ):
        geometry.visual_parts(Robot.from_urdf(other))


# ------------------------------------------------------------------ shapes
def test_shape_vocabulary_and_colours() -> None:
    assert parse_color("tab:green") == (44, 160, 44)
    assert parse_color("0.5") == (128, 128, 128)
    assert parse_color("#ff8000") == (255, 128, 0)
    assert parse_color((1.0, 0.5, 0.0)) == (255, 128, 0)
    assert parse_color((255, 0, 0)) == (255, 0, 0)
    with pytest.raises(InvalidInputError, match="unknown colour 'bluish'"):
        parse_color("bluish")
    table = normalize_shape({"kind": "table", "z": 0.1, "extent": ((-0.1, 0.7), (-0.4, 0.4))})
    assert table["kind"] == "plane" and np.allclose(table["center"], [0.3, 0.0, 0.1])
    assert np.allclose(table["size"], [0.8, 0.8])
    box = normalize_shape({"kind": "box", "center": (1, 2, 3), "size": (0.1, 0.2, 0.3)})
    assert np.allclose(box["rotation"], np.eye(3)) and box["color"] == (150, 150, 150)
    line = normalize_shape({"kind": "polyline", "points": [[0, 0, 0], [1, 0, 0]]})
    assert line["kind"] == "line"
    with pytest.raises(InvalidInputError, match="shape 3 \\(cone\\): 'kind' must be one of"):
        normalize_shape({"kind": "cone"}, 3)
    with pytest.raises(InvalidInputError, match="'rotation' must be a \\(3, 3\\) rotation"):
        normalize_shape({"kind": "box", "center": (0, 0, 0), "size": (1, 1, 1),
                         "rotation": 2 * np.eye(3)})  # fmt: skip
    with pytest.raises(InvalidInputError, match="'radius' must be > 0"):
        normalize_shape({"kind": "sphere", "center": (0, 0, 0), "radius": 0})


def test_problem_environment_maps_to_spheres_boxes_and_targets() -> None:
    from ikkt.experiments import box_slide as bs
    from ikkt.experiments.reach import OBSTACLE_RADIUS, reach_problem

    pb, y = reach_problem(T=5)
    shapes = {s["label"]: s for s in shapes_from_problem(pb, y)}
    assert shapes["obstacle"]["kind"] == "sphere"
    assert shapes["obstacle"]["radius"] == OBSTACLE_RADIUS
    assert np.allclose(shapes["obstacle"]["center"], y["obstacle"])
    assert np.allclose(shapes["target"]["center"], y["target"])
    y2 = bs.scene_env(bs.default_placements()[1])
    shapes2 = {s["label"]: s for s in shapes_from_problem(bs.box_slide_problem(T=10), y2)}
    assert shapes2["box_center"]["kind"] == "box"
    assert np.allclose(shapes2["box_center"]["size"], bs.BOX_SIZE)
    assert np.allclose(shapes2["box_center"]["rotation"], y2["box_rotation"])
    assert {"contact_point", "final_point"} <= set(shapes2)
    assert shapes_from_problem(pb, {}) == []  # values not given: nothing drawn


def test_box_slide_scene_has_table_target_and_a_box_pushed_after_contact(box_files) -> None:
    from ikkt.experiments import box_slide as bs

    _, _, demo = box_files
    static, h = scene_for(demo.y)
    assert h is not None and h.name == "box-slide"
    kinds = {s["label"]: s["kind"] for s in static}
    assert kinds == {"table": "plane", "target": "square", "box at rest": "box"}
    robot = robots.panda()
    frames = np.concatenate([demo.prefix[-1:], demo.x])
    (box,) = moving_shapes(h, robot, frames, demo.y)
    c = box["centers"]
    assert c.shape == (len(frames), 3)
    assert np.allclose(c[0], demo.y["box_center"])  # at rest at the start
    target = demo.y["final_point"] - bs.contact_offset(demo.y["box_rotation"][:, 0])
    assert np.linalg.norm(c[-1, :2] - target[:2]) < 0.01  # pushed onto the target
    assert np.allclose(c[:, 2], demo.y["box_center"][2])  # stays on the table


def test_keyframe_scene_is_still_with_translucent_earlier_frames(box_files) -> None:
    from ikkt.viewer.render import keyframe_scene

    demo_path, replan_path, _ = box_files
    robot = robots.panda()
    scene = Scene(robot)
    for f in (demo_path, replan_path):
        m = load_motion(f)
        scene.add_motion(m.x, prefix=m.prefix, tau=m.tau, label=m.label)
    kf = keyframe_scene(scene, count=4)
    assert kf.duration == 0
    assert kf.labels == ("t = 0.00 s", "t = 1.67 s", "t = 3.33 s", "t = 5.00 s")
    assert kf.drawn_labels == kf.labels  # the tool moves far between these key frames
    assert kf.timeline().tolist() == [0.0]
    # key frames whose tool frames nearly coincide keep one label (the last), not a pile
    still = Scene(robot)
    still.add_motion(np.tile(robot.home, (20, 1)), tau=0.1)
    assert keyframe_scene(still, count=3).drawn_labels == ("t = 1.90 s",)
    with pytest.raises(InvalidInputError, match=r"outside motion 'demo' \(0..5 s\)"):
        keyframe_scene(scene, times=[6.0])
    with pytest.raises(InvalidInputError, match="no motion 2"):
        keyframe_scene(scene, index=2)


# ------------------------------------------------------------------ export and CLI
@needs_viser
def test_export_is_one_self_contained_file(tmp_path, box_files) -> None:
    import re

    demo_path, replan_path, _ = box_files
    out = tmp_path / "show.html"
    assert main(["show", str(demo_path), str(replan_path), "--html", str(out)]) == 0
    html = out.read_text(encoding="utf-8")
    assert [p.name for p in tmp_path.iterdir()] == ["show.html"]  # no temporary file left
    tags = re.findall(r"<(?:script|link|img|iframe|source)\b[^>]*>", html, flags=re.I)
    external = [t for t in tags if re.search(r"(?:src|href)\s*=\s*[\"']?(?:https?:)?//", t, re.I)]
    assert tags and not external
    assert "__VISER_EMBED_DATA__" in html  # the scene is inside the page
    meta = re.search(r'<meta name="ikkt-viewer" content="([^"]*)"', html)
    assert meta and json.loads(meta.group(1).replace("&quot;", '"'))["duration_s"] > 0


def test_show_without_the_extra_fails_first_with_the_install_command(tmp_path) -> None:
    # viser made unimportable; the file does not exist, so the extra must be checked first
    code = (
        "import sys; sys.modules['viser'] = None\n"
        "from ikkt.cli import main\n"
        f"sys.exit(main(['show', {str(tmp_path / 'missing.npz')!r}]))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert res.stderr.strip() == f"error: {MISSING_EXTRA}"
    assert MISSING_EXTRA == f"the viewer needs the 'viewer' extra: {extra_hint('viewer')}"


@needs_viser
def test_show_errors_are_one_line(tmp_path, capsys, monkeypatch) -> None:
    assert main(["show", str(tmp_path / "none.npz"), "--html", str(tmp_path / "a.html")]) == 2
    assert "does not exist" in capsys.readouterr().err
    js = tmp_path / "plan.json"
    js.write_text(json.dumps({"x": [[0.0] * 7] * 3}))
    assert main(["show", str(js), "--html", str(tmp_path / "a.html")]) == 2
    assert "give --robot" in capsys.readouterr().err
    assert main(["show", str(js), "--task", "juggling", "--html", str(tmp_path / "a.html")]) == 2
    assert "unknown task 'juggling'" in capsys.readouterr().err
    assert not (tmp_path / "a.html").exists()
    # --png without a browser: stops before reading the file, says how to install one
    monkeypatch.setenv("IKKT_CHROMIUM", str(tmp_path / "no-such-browser"))
    assert main(["show", str(tmp_path / "none.npz"), "--png", str(tmp_path / "a.png")]) == 2
    assert "rendering needs Chromium: apt-get install chromium" in capsys.readouterr().err


@needs_viser
def test_live_server_is_local_and_serves_the_client(panda) -> None:
    scene = Scene(panda)
    scene.add_motion(np.linspace(panda.home, panda.home + 0.3, 5), tau=0.2)
    live = scene.serve(port=_free_port(), block=False)
    try:
        assert live.url == f"http://127.0.0.1:{live.port}"
        with urllib.request.urlopen(live.url, timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read(2000).lower()
        tcp = Path("/proc/net/tcp")
        if tcp.exists():  # the listening socket's local address is 127.0.0.1 (0100007F)
            port_hex = f"{live.port:04X}"
            rows = [ln.split() for ln in tcp.read_text().splitlines()[1:]]
            listening = [r[1] for r in rows if r[1].endswith(":" + port_hex) and r[3] == "0A"]
            assert listening and all(a.startswith("0100007F:") for a in listening)
        live.set_time(0.5)
    finally:
        live.stop()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# ------------------------------------------------------------------ in a real browser
def _browser_skip_reason() -> str | None:
    if not Path(CHROMIUM).exists():
        return "headless Chromium missing: apt-get install chromium (Debian) to run this test"
    if not available():
        return "viewer extra (viser) not installed: pip install -e '.[viewer]'"
    return None


def _robot_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of the first motion's colour (orange, (230, 120, 30), lit and shaded)."""
    r, g, b = (img[..., i].astype(int) for i in range(3))
    return (r > 60) & (r > g) & (g > b) & (r - b > 0.5 * r)


@pytest.mark.skipif(_browser_skip_reason() is not None, reason=str(_browser_skip_reason()))
def test_export_renders_robot_scene_and_slider_moves_robot(tmp_path, box_files) -> None:
    from ikkt.viewer.browser import HIDE_NOTIFICATIONS, Browser

    demo_path, replan_path, _ = box_files
    empty = tmp_path / "empty.html"
    Scene(robots.panda()).export_html(empty)
    show = tmp_path / "show.html"
    assert main(["show", str(demo_path), str(replan_path), "--html", str(show)]) == 0
    duration = 5.0  # the demo: its prefix frame, then T = 30 steps of τ = 5/30 s
    browser = Browser(800, 600)
    try:
        browser.call("Page.navigate", url=empty.as_uri())
        browser.wait_for("!!document.querySelector('canvas')")
        browser.eval(HIDE_NOTIFICATIONS)
        img_empty = browser.stable_screenshot()

        browser.call("Page.navigate", url=show.as_uri() + "#t=0")
        browser.wait_for("document.documentElement.getAttribute('data-ikkt-time')")
        now = "parseFloat(document.querySelector('[role=slider]').getAttribute('aria-valuenow'))"
        browser.wait_for(f"Math.abs({now}) < 0.02", timeout=20)  # paused at t = 0
        browser.eval(HIDE_NOTIFICATIONS)
        img0 = browser.stable_screenshot()

        browser.eval(f"location.hash = '#t={duration}'")  # the URL fragment sets the time
        browser.wait_for(f"Math.abs({now} - {duration}) < 0.02", timeout=20)
        img_end = browser.stable_screenshot()

        track = browser.eval(
            "JSON.stringify(document.querySelector('.mantine-Slider-track').getBoundingClientRect())"
        )
        box = json.loads(track)
        browser.click(box["left"] + 0.7 * box["width"], box["top"] + 0.5 * box["height"])
        t_mid = browser.wait_for(f"Math.abs({now} - {0.7 * duration}) < 0.1 && {now}", timeout=20)
        img_mid = browser.stable_screenshot()
        requests = list(browser.requests)
    finally:
        browser.close()
    from PIL import Image

    for name, img in (("empty", img_empty), ("t0", img0), ("end", img_end), ("mid", img_mid)):
        Image.fromarray(img).save(tmp_path / f"{name}.png")  # for a look when this fails

    # the robot is drawn: the scene differs clearly from the empty one, and its colour fills a
    # plausible region (not a speck: the robot is framed, not tiny)
    changed = (np.abs(img0.astype(int) - img_empty).max(axis=2) > 30).mean()
    assert changed > 0.05, changed
    m0, m_end, m_mid = _robot_mask(img0), _robot_mask(img_end), _robot_mask(img_mid)
    assert _robot_mask(img_empty).mean() < 1e-3
    for m in (m0, m_end, m_mid):
        ys, xs = np.nonzero(m)
        assert 0.005 < m.mean() < 0.4, m.mean()
        assert np.ptp(xs) > 0.12 * m.shape[1] and np.ptp(ys) > 0.15 * m.shape[0]
    # the time (fragment and slider) changes the pose: the robot regions differ
    for a, b in ((m0, m_end), (m0, m_mid), (m_mid, m_end)):
        assert (a ^ b).sum() > 0.1 * (a | b).sum()
    assert t_mid == pytest.approx(0.7 * duration, abs=0.1)
    # offline: every request was for the file itself or inline data
    assert all(u.startswith(("file:", "data:", "blob:", "about:")) for u in requests), requests

    if os.environ.get("IKKT_WRITE_FIGURES") == "1":
        dest = ROOT / "docs" / "figures" / "viewer_box_slide.png"
        write_atomic(dest, lambda tmp: Image.fromarray(img_mid).save(tmp, format="PNG"), ".png")


@pytest.mark.skipif(_browser_skip_reason() is not None, reason=str(_browser_skip_reason()))
def test_keyframe_picture_of_the_pr2_from_its_meshes(tmp_path) -> None:
    from PIL import Image

    from ikkt.experiments import drawer as dr

    pb = dr.drawer_problem(T=30)
    (demo,) = dr.teacher_demos(pb, [dr.default_drawers()[0]])
    path = demo.save(tmp_path / "drawer.npz")
    png = tmp_path / "kf.png"
    assert main(["show", str(path), "--png", str(png), "--keyframes", "3"]) == 0
    img = np.asarray(Image.open(png).convert("RGB"))
    assert img.shape[0] < 750 and img.shape[1] < 1000  # cropped to the picture
    m = _robot_mask(img)
    ys, xs = np.nonzero(m)
    assert m.mean() > 0.08, m.mean()  # the PR2 fills the picture: not tiny
    assert np.ptp(ys) > 0.6 * img.shape[0] and np.ptp(xs) > 0.3 * img.shape[1]
    if os.environ.get("IKKT_WRITE_FIGURES") == "1":
        dest = ROOT / "docs" / "figures" / "viewer_keyframes_drawer.png"
        write_atomic(dest, lambda tmp: Image.fromarray(img).save(tmp, format="PNG"), ".png")
