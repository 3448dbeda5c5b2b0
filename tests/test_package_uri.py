"""URDFs named by ``package://`` URIs: found on every machine, kept through task and model files.

A task or model file that names example-robot-data's UR5 by a path into one machine's
site-packages breaks on the next machine; ``package://example-robot-data/robots/...`` does not.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.cli import main
from ikkt.errors import RobotModelError, TaskError
from ikkt.features import FramePosition, JointAcceleration
from ikkt.robots import package_uri, resolve_package_uri, robots_dir
from ikkt.task import load_task

UR5 = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"


def _ur5_file() -> Path:
    return robots_dir() / "ur_description/urdf/ur5_robot.urdf"


def test_example_robot_data_uri_resolves_and_back() -> None:
    assert resolve_package_uri(UR5) == _ur5_file()
    assert package_uri(_ur5_file()) == UR5
    assert package_uri(Path(__file__)) is None  # not inside example-robot-data


def test_uri_resolves_in_package_dirs_first(tmp_path: Path) -> None:
    (tmp_path / "my_robot" / "urdf").mkdir(parents=True)
    mine = tmp_path / "my_robot" / "urdf" / "arm.urdf"
    mine.write_text(_ur5_file().read_text())
    assert resolve_package_uri("package://my_robot/urdf/arm.urdf", [tmp_path]) == mine
    robot = ikkt.Robot.from_urdf("package://my_robot/urdf/arm.urdf", package_dirs=[tmp_path])
    assert robot.n == 6 and robot.name == "arm" and robot.source["uri"].endswith("arm.urdf")
    assert robot.urdf_path == mine


@pytest.mark.parametrize(
    "uri,words",
    [
        ("package://", "not a package URI"),
        ("package://ur_description", "not a package URI"),
        ("package://nowhere/arm.urdf", "package_dirs"),
        ("package://example-robot-data/robots/ur_description/urdf/ur55.urdf", "has no such file"),
    ],
)
def test_bad_uris_name_the_fix(uri: str, words: str) -> None:
    with pytest.raises(RobotModelError, match=words):
        ikkt.Robot.from_urdf(uri)


def _ur5_problem(robot: ikkt.Robot) -> ikkt.MotionProblem:
    pb = ikkt.MotionProblem(robot, T=8, tau=0.1, scaling="auto")
    pb.add_cost(JointAcceleration(robot), "all")
    pb.add_cost(FramePosition(robot, "tool0", target=[0.5, 0.1, 0.3]), "final", param="reach")
    return pb


@pytest.mark.parametrize("given", ["uri", "path"])
def test_task_files_name_example_robot_data_by_uri(tmp_path: Path, given: str) -> None:
    """Loaded by URI or by its path: the written task names the URDF by its URI, which still
    loads after the file moved (a relative path into site-packages would not)."""
    robot = ikkt.Robot.from_urdf(UR5 if given == "uri" else _ur5_file(), name="ur5")
    dest = _ur5_problem(robot).to_task().save(tmp_path / "a" / "ur5.toml")
    assert f'urdf = "{UR5}"' in dest.read_text()
    moved = tmp_path / "far" / "away" / "ur5.toml"
    moved.parent.mkdir(parents=True)
    moved.write_text(dest.read_text())
    back = load_task(moved).problem()
    assert back.robot.identity == robot.identity
    assert back.robot.source["uri"] == UR5
    assert back.robot.urdf_path == _ur5_file()
    x = np.full((8, 6), 0.1)
    assert back.evaluate(x).cost() == pytest.approx(_ur5_problem(robot).evaluate(x).cost())


def test_task_file_with_a_missing_package_names_the_key(tmp_path: Path) -> None:
    dest = _ur5_problem(ikkt.Robot.from_urdf(UR5)).to_task().save(tmp_path / "t.toml")
    dest.write_text(dest.read_text().replace(UR5, "package://my_robot/urdf/arm.urdf"))
    with pytest.raises(TaskError, match=r"robot\.urdf: 'package://my_robot/urdf/arm.urdf'"):
        load_task(dest).problem()
    (tmp_path / "pkgs" / "my_robot" / "urdf").mkdir(parents=True)
    (tmp_path / "pkgs" / "my_robot" / "urdf" / "arm.urdf").write_text(_ur5_file().read_text())
    named = 'name = "ur5_robot"'
    text = dest.read_text().replace(named, named + '\npackage_dirs = ["pkgs"]')
    dest.write_text(text)
    assert load_task(dest).problem().robot.n == 6


def test_init_and_model_files_use_the_uri(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`ikkt init --urdf <file in example-robot-data>` writes the URI; a model learned on it
    keeps the URI, so model files move between machines."""
    task = tmp_path / "task.toml"
    assert main(["init", "--urdf", str(_ur5_file()), "-o", str(task)]) == 0
    assert f'urdf = "{UR5}"' in task.read_text()
    assert main(["init", "--urdf", UR5, "-o", str(tmp_path / "b.toml")]) == 0
    assert f'urdf = "{UR5}"' in (tmp_path / "b.toml").read_text()
    loaded = load_task(task)
    pb = loaded.problem()
    model = ikkt.LearnedModel(
        parameters=tuple(pb.parameters),
        theta={"transition": 0.5, "reach": 0.5},
        identifiable={"transition": True, "reach": True},
        problem=pb.describe(),
        provenance={},
        robot=pb.robot.identity,
        task=loaded.to_dict(),
        task_dir=tmp_path,
    )
    saved = model.save(tmp_path / "models" / "deep" / "m.json")
    assert json.loads(saved.read_text())["task"]["robot"]["urdf"] == UR5
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text(saved.read_text())
    assert ikkt.LearnedModel.load(elsewhere).build_problem().robot.identity == pb.robot.identity
    capsys.readouterr()


def test_robots_available_lists_uris_that_load(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots", "--available", "--json"]) == 0
    uris = json.loads(capsys.readouterr().out)["urdfs"]
    assert UR5 in uris and all(u.startswith("package://example-robot-data/robots/") for u in uris)
    assert all(resolve_package_uri(u).is_file() for u in uris)
    with pytest.raises(RobotModelError, match=r"did you mean '.*so101\.urdf'"):
        resolve_package_uri(
            "package://example-robot-data/robots/so_arm_description/urdf/so_101.urdf"
        )


@pytest.mark.parametrize(
    "urdf,frame",
    [
        ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),  # not the moving jaw
        ("panda_description/urdf/panda.urdf", "panda_hand_tcp"),  # fingers move: not a finger
        ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector"),  # not a fingertip
        ("talos_data/robots/talos_left_arm.urdf", "wrist_left_ft_tool_link"),
        ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    ],
)
def test_init_aims_at_the_arm_not_its_gripper_joints(urdf: str, frame: str) -> None:
    """An arm whose gripper joint is a moving leaf joint: the tool frame sits on the link
    that carries the gripper (the last arm joint), not on a finger or jaw."""
    from ikkt.cli.task_commands import tool_frames

    robot = ikkt.Robot.from_urdf(f"package://example-robot-data/robots/{urdf}")
    assert tool_frames(robot)[0] == frame
