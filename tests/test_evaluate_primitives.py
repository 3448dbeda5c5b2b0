"""Movement-primitive baselines on a user's task: ``cross_validate(predictors=...)`` and the
ProMP / DMP rows of ``ikkt evaluate``, conditioned on the task's own tool-frame targets
(:func:`ikkt.experiments.primitives.task_keyframes`).

The task is a position-only reach of a 5-joint arm (a UR5 without its last wrist joint): its
keyframes have no rotation, so the baselines work in the tool's position (with a 6-D pose
the tracking IK would chase a rotation no target gave, which 5 joints cannot hold).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ikkt
from ikkt.cli import main
from ikkt.experiments import primitives
from ikkt.task import load_task

pytest.importorskip("movement_primitives")
pytest.importorskip("pytransform3d")

TOOL = "tool0"
TASK = """
name = "reach5"
[robot]
urdf = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint"]
home = [0.0, -1.7, 1.7, -1.57, -1.57]
[horizon]
duration = 1.0
rate = 10
order = 2
[env.target]
shape = [3]
default = [0.45, 0.15, 0.2]
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "tool0", target = "target" }
times = "final"
"""
THETA = {"transition": 0.3, "reach": 0.7}
TARGETS = [(0.45, 0.15, 0.2), (0.40, 0.0, 0.3), (0.50, 0.25, 0.25)]


@pytest.fixture(scope="module")
def user_task(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """The task file and three demonstration files made by planning it at ``THETA``."""
    root = tmp_path_factory.mktemp("reach5")
    (root / "t.toml").write_text(TASK)
    pb = load_task(root / "t.toml").problem()
    files = []
    for i, target in enumerate(TARGETS):
        y = {"target": np.array(target)}
        sol = ikkt.optimize(pb, THETA, y)
        assert sol.converged
        path = root / f"s{i}.npz"
        ikkt.Demonstration.from_solution(pb, sol, y, name=f"s{i}").save(path)
        files.append(str(path))
    return root / "t.toml", files


def _problem_and_demos(user_task: Any) -> tuple[ikkt.MotionProblem, list[ikkt.Demonstration]]:
    task, files = user_task
    return load_task(task).problem(), [ikkt.Demonstration.load(f) for f in files]


def test_a_position_target_gives_position_keyframes_the_primitives_reach(user_task) -> None:
    pb, demos = _problem_and_demos(user_task)
    assert pb.n == 5
    keyframes = primitives.task_keyframes(pb, TOOL)
    assert keyframes is not None
    ((t, p, R),) = keyframes(pb, demos[0].y)  # the held-out scene's target, no rotation
    assert t == pb.T and R is None
    np.testing.assert_array_equal(p, demos[0].y["target"])
    predictors, skipped = primitives.task_predictors(pb, TOOL)
    assert set(predictors) == {"promp", "dmp"} and skipped == {}
    for name, predict in predictors.items():
        x = predict(pb, demos[1:], demos[0].y)
        tip = pb.robot.frame_pose(x[-1], TOOL)[0]
        assert np.linalg.norm(tip - demos[0].y["target"]) < 5e-3, name


def test_a_keyframe_before_the_end_is_met_and_the_motion_goes_on(user_task) -> None:
    """DMP segments after the last keyframe end at it plus the demonstrations' mean move."""
    pb, demos = _problem_and_demos(user_task)
    mid = np.array([0.42, 0.1, 0.3])
    dmp = primitives.dmp_predictor(TOOL, lambda pb, y: [(5, mid, None)])
    x = dmp(pb, demos[1:], demos[0].y)
    assert x.shape == (pb.T, pb.n) and np.all(np.isfinite(x))
    assert np.linalg.norm(pb.robot.frame_pose(x[4], TOOL)[0] - mid) < 5e-3


def test_cross_validate_runs_predictors_and_a_raising_one_fails_its_fold(user_task) -> None:
    pb, demos = _problem_and_demos(user_task)
    predictors, _ = primitives.task_predictors(pb, TOOL)

    def flaky(problem: ikkt.MotionProblem, train: Any, y: Any) -> Any:
        if np.allclose(y["target"], TARGETS[1]):
            raise RuntimeError("no motion for this scene")
        return predictors["dmp"](problem, train, y)

    rep = ikkt.cross_validate(
        pb, demos, frame=TOOL, learners={}, predictors={**predictors, "flaky": flaky}
    )
    rows = {(r["method"], r["fold"]): r for r in rep.rows}
    assert {m for m, _ in rows} == {"promp", "dmp", "flaky"}
    assert all(rows["promp", i]["rms_task"] is not None for i in range(3))
    bad = rows["flaky", 1]
    assert bad["rms_task"] is None and "RuntimeError: no motion for this scene" in bad["status"]
    assert rows["flaky", 0]["rms_task"] == rows["dmp", 0]["rms_task"]
    assert rep.aggregate["flaky"]["failed"] == 1 and rep.aggregate["dmp"]["failed"] == 0


def test_evaluate_has_promp_and_dmp_rows_and_verdicts(user_task, capsys) -> None:
    task, files = user_task
    assert main(["evaluate", str(task), *files, "--draws", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"promp", "dmp"} <= set(out["aggregate"]) and out["skipped"] == {}
    assert len([r for r in out["heldout"] if r["method"] == "promp"]) == 3
    assert main(["evaluate", str(task), *files, "--draws", "2"]) == 0
    text = capsys.readouterr().out
    assert "\npromp " in text and "\ndmp " in text
    assert "closer than ProMP (" in text and "closer than DMP (" in text
    assert main(["evaluate", str(task), *files, "--draws", "0", "--no-primitives", "--json"]) == 0
    assert set(json.loads(capsys.readouterr().out)["aggregate"]) == {"robust", "plain", "uniform"}


def test_evaluate_skips_the_primitives_by_name_with_the_reason(user_task, capsys, monkeypatch):
    task, files = user_task
    # the tool frame given has no target from the scene: nothing to condition them on
    argv = ["evaluate", str(task), *files, "--draws", "0", "--frame", "wrist_3_link"]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["aggregate"]) == {"robust", "plain", "uniform"}
    assert set(out["skipped"]) == {"promp", "dmp"}
    assert "tool frame wrist_3_link no target from the scene" in out["skipped"]["promp"]
    assert main(argv) == 0
    assert "promp, dmp: skipped: the task gives the tool frame" in capsys.readouterr().out
    # without movement-primitives: skipped, saying how to install it
    monkeypatch.setattr(primitives, "unavailable", lambda: "movement_primitives is missing")
    assert main(["evaluate", str(task), *files, "--draws", "0"]) == 0
    assert "promp, dmp: skipped: movement_primitives is missing" in capsys.readouterr().out
