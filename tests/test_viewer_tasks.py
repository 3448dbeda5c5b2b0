"""``ikkt show``'s scene for files of the task workflow: each file is drawn with its own task's
shapes (the task a plan or imported demonstration holds, or ``--task TASK.toml``), whatever its
environment values are named; the reach experiment's constants only for reach files; nothing,
said once, when no task is known.

The exported page is read back: viser's recorded scene messages (``__VISER_EMBED_DATA__``:
zstd-compressed msgpack, both viser dependencies).
"""

from __future__ import annotations

import base64
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ikkt import Demonstration
from ikkt.cli import main
from ikkt.viewer import available, scene_for

pytestmark = pytest.mark.skipif(not available(), reason="viewer extra (viser) not installed")

TASK = """\
name = "place"
[robot]
bundled = "panda"
[horizon]
duration = 0.8
rate = 25
[env.{goal}]
default = [0.45, 0.25, 0.35]
[env.{ball}]
default = [0.3, -0.25, 0.3]
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "reach"
feature = "FramePosition"
args = {{ frame = "panda_hand_tcp", target = "{goal}" }}
times = "final"
[[terms]]
name = "avoid"
feature = "SphereDistance"
kind = "ineq"
args = {{ spheres = [["panda_hand_tcp", 0.03]], center = "{ball}", radius_b = 0.15 }}
"""
BALL = [0.3, -0.25, 0.3]
NOT_DRAWN = "scene shapes not drawn for"


def _spheres(html: Path) -> dict[str, dict[str, Any]]:
    """The spheres of an exported page by scene node: radius [m] and position [m]."""
    import msgspec
    import zstandard

    text = html.read_text(encoding="utf-8")
    match = re.search(r'__VISER_EMBED_DATA__="([^"]*)"', text)
    assert match is not None
    data = base64.b64decode(match.group(1))
    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    out: dict[str, dict[str, Any]] = {}
    for _, m in msgspec.msgpack.decode(inner[8 : 8 + n])["messages"]:
        name = str(m.get("name"))
        if m.get("type") == "IcosphereMessage":
            out[name] = {"radius": m["props"]["radius"]}
        elif m.get("type") == "SetPositionMessage" and name in out:
            out[name].setdefault("position", m["position"])
    return out


def _show(capsys: pytest.CaptureFixture[str], out: Path, *argv: str) -> str:
    """``ikkt show ... --html out``; its stderr."""
    assert main(["show", *argv, "--html", str(out)]) == 0
    return capsys.readouterr().err


@pytest.fixture(scope="module", params=[("target", "obstacle"), ("goal", "ball")])
def planned(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, str]:
    """A user's task (names ``target``/``obstacle`` like the reach experiment's, or others)
    with a SphereDistance obstacle of radius_b = 0.15, its plan (``ikkt plan``) in the folder,
    and the obstacle's name."""
    goal, ball = request.param
    d = tmp_path_factory.mktemp("task")
    (d / "place.toml").write_text(TASK.format(goal=goal, ball=ball))
    assert main(["plan", str(d / "place.toml"), "-o", str(d / "plan")]) == 0
    return d, ball


def test_a_plan_is_drawn_with_its_own_task(
    planned: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    folder, ball = planned
    err = _show(capsys, folder / "plan.html", str(folder / "plan.npz"))
    spheres = _spheres(folder / "plan.html")
    assert spheres[f"/environment/{ball}"]["radius"] == pytest.approx(0.15)  # not reach's 0.08
    np.testing.assert_allclose(spheres[f"/environment/{ball}"]["position"], BALL)
    assert NOT_DRAWN not in err


def test_an_imported_demonstration_is_drawn_with_its_task(
    planned: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    folder, ball = planned
    task, imported = str(folder / "place.toml"), str(folder / "imported.npz")
    assert main(["import", str(folder / "plan.csv"), "--task", task, "-o", imported]) == 0
    capsys.readouterr()
    _show(capsys, folder / "imported.html", imported)
    assert _spheres(folder / "imported.html")[f"/environment/{ball}"]["radius"] == 0.15


def test_task_option_takes_a_task_or_model_file(
    planned: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    folder, ball = planned
    bare = Demonstration.load(folder / "plan.npz")  # a plan without its task (older ikkt)
    del bare.metadata["task"]
    bare.save(folder / "bare.npz")
    task = str(folder / "place.toml")
    err = _show(capsys, folder / "bare.html", str(folder / "bare.npz"), "--task", task)
    assert _spheres(folder / "bare.html")[f"/environment/{ball}"]["radius"] == 0.15
    assert NOT_DRAWN not in err
    # a model file (ikkt learn) holds its task
    model = str(folder / "model.json")
    argv = ["learn", task, str(folder / "plan.npz"), "--estimator", "plain", "-o", model]
    assert main(argv) == 0
    capsys.readouterr()
    _show(capsys, folder / "model.html", str(folder / "bare.npz"), "--task", model)
    assert _spheres(folder / "model.html")[f"/environment/{ball}"]["radius"] == 0.15
    # a file without environment values gets the task's defaults
    _show(capsys, folder / "csv.html", str(folder / "plan.csv"), "--task", task)
    np.testing.assert_allclose(_spheres(folder / "csv.html")[f"/environment/{ball}"]["position"],
                               BALL)  # fmt: skip


def test_no_known_task_draws_no_scene_and_says_so_once(
    planned: tuple[Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    folder, _ = planned
    bare = Demonstration.load(folder / "plan.npz")
    del bare.metadata["task"]
    a, b = bare.save(folder / "a.npz"), bare.save(folder / "b.npz")
    err = _show(capsys, folder / "none.html", str(a), str(b))
    assert _spheres(folder / "none.html") == {}  # no guess from the value names
    assert err.count(NOT_DRAWN) == 1 and f"{a}, {b}" in err and "--task TASK.toml" in err


def test_reach_scene_only_for_files_of_the_reach_experiment(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ikkt.experiments.reach import DEFAULT_OBSTACLE, OBSTACLE_RADIUS

    y = {"target": np.zeros(3), "obstacle": np.ones(3)}
    assert scene_for(y) == ([], None)  # the names alone do not make it the reach experiment
    assert scene_for(y, "reach")[1] is not None  # asked for: --task reach
    js = tmp_path / "reach.json"
    assert main(["reach", "--T", "10", "--json", str(js)]) == 0
    capsys.readouterr()
    err = _show(capsys, tmp_path / "reach.html", str(js))  # its "experiment" says reach
    obstacle = _spheres(tmp_path / "reach.html")["/environment/obstacle"]
    assert obstacle["radius"] == OBSTACLE_RADIUS
    np.testing.assert_allclose(obstacle["position"], DEFAULT_OBSTACLE)
    assert NOT_DRAWN not in err and "time step" not in err  # τ from its figure_data


def test_a_urdf_task_plan_is_shown_on_the_task_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ikkt import robots

    urdf = robots.robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    task = str(tmp_path / "ur5.toml")
    assert main(["init", "--urdf", str(urdf), "-o", task]) == 0
    assert main(["plan", task, "-o", str(tmp_path / "plan")]) == 0
    capsys.readouterr()
    # no --urdf: the plan's task names its robot (its joints are no bundled robot's)
    err = _show(capsys, tmp_path / "ur5.html", str(tmp_path / "plan.npz"))
    assert "/environment/target" in _spheres(tmp_path / "ur5.html") and "error" not in err
