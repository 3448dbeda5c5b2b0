"""Position-only movement primitives keep the posture the demonstrations show.

A UR5 reaches a target with its tool turned upright over the second half (a cost, not a
keyframe): the task's only tool target is a position, so ProMP and DMP work in the tool's
position (3-D) and the IK has three joints' worth of freedom left. Pulled towards the start
posture ``x0`` (the old tracking) the tool stayed tilted as at the start and the wrist was
0.16–0.21 rad RMS from the held-out demonstration (13–22° of tilt on average); pulled
towards the training demonstrations' posture it is 0.03–0.05 rad (2–6°).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import ikkt
from ikkt.experiments import primitives
from ikkt.experiments.teacher import solve_ik
from ikkt.task import load_task

pytest.importorskip("movement_primitives")
pytest.importorskip("pytransform3d")

TOOL = "tool0"
TASK = """
name = "upright-reach"
[robot]
urdf = "package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
home = [0.0, -1.7, 1.7, -1.57, -1.57, 0.0]
[horizon]
duration = 1.0
rate = 10
order = 2
[env.target]
shape = [3]
default = [0.45, 0.15, 0.1]
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "tool0", target = "target" }
times = "final"
[[terms]]
name = "upright"
feature = "FrameVectorAlignment"
args = { frame = "tool0", axis = [0, 0, 1], target = [0, 0, -1] }
times = { phase = [0.5, 1.0] }
"""
THETA = {"transition": 0.2, "reach": 0.5, "upright": 0.3}
TARGETS = [(0.45, 0.15, 0.1), (0.40, 0.0, 0.15), (0.50, 0.25, 0.12)]


@pytest.fixture(scope="module")
def task(tmp_path_factory: pytest.TempPathFactory) -> tuple[ikkt.MotionProblem, list]:
    path = tmp_path_factory.mktemp("upright") / "t.toml"
    path.write_text(TASK)
    pb = load_task(Path(path)).problem()
    demos = []
    for i, target in enumerate(TARGETS):
        y = {"target": np.array(target)}
        sol = ikkt.optimize(pb, THETA, y)
        assert sol.converged
        demos.append(ikkt.Demonstration.from_solution(pb, sol, y, name=f"s{i}"))
    return pb, demos


def _distances(pb: ikkt.MotionProblem, x: np.ndarray, demo: ikkt.Demonstration):
    """Joint RMS [rad] and mean tool tilt [deg] from the demonstration, tool to target [m]."""
    kin, ref = (pb.robot.frame_kinematics(v, [TOOL]).rotation[:, 0] for v in (x, demo.x))
    tilt = np.mean(
        [np.degrees(np.linalg.norm(pin.log3(a.T @ b))) for a, b in zip(kin, ref, strict=True)]
    )
    reach = np.linalg.norm(pb.robot.frame_pose(x[-1], TOOL)[0] - demo.y["target"])
    return float(np.sqrt(np.mean((x - demo.x) ** 2))), float(tilt), float(reach)


def _folds(pb, demos):
    predictors, _ = primitives.task_predictors(pb, TOOL)
    for name, predict in predictors.items():
        for i, held in enumerate(demos):
            x = predict(pb, demos[:i] + demos[i + 1 :], held.y)  # never the held-out motion
            yield name, i, _distances(pb, x, held)


def test_position_primitives_keep_the_demonstrations_posture(task) -> None:
    pb, demos = task
    for name, i, (joint, tilt, reach) in _folds(pb, demos):
        assert reach < 5e-3, (name, i, reach)
        assert joint < 0.08 and tilt < 8.0, (name, i, joint, tilt)


def test_pulled_towards_the_start_posture_they_drifted(task, monkeypatch) -> None:
    """The old tracking (null-space pull to ``x0``) on the same pose paths: far off."""
    pb, demos = task
    monkeypatch.setattr(
        primitives, "_tracked", lambda pb, f, poses, R0, train: primitives.track(pb, f, poses, R0)
    )
    for name, i, (joint, tilt, reach) in _folds(pb, demos):
        assert reach < 5e-3, (name, i, reach)
        assert joint > 0.15 and tilt > 12.0, (name, i, joint, tilt)


def test_demo_posture_is_the_mean_motion_from_the_scene_start(task) -> None:
    pb, demos = task
    posture = primitives.demo_posture(pb, demos[1:])
    assert posture.shape == (pb.T + 1, pb.n)
    np.testing.assert_allclose(posture[0], pb.x0)
    starts = [d.check(pb)[1][-1] for d in demos[1:]]
    want = pb.x0 + np.mean([d.x[-1] - s for d, s in zip(demos[1:], starts, strict=True)], axis=0)
    np.testing.assert_allclose(posture[-1], want)


def test_solve_ik_with_rest_tol_gives_the_pose_nearest_rest(task) -> None:
    """``rest_tol`` iterates the null-space pull to convergence once the pose is reached."""
    pb, demos = task
    rob, rest, target = pb.robot, demos[0].x[-1], np.array([0.42, 0.12, 0.2])
    first = solve_ik(rob, TOOL, target, x0=pb.x0, rest=rest)
    near = solve_ik(rob, TOOL, target, x0=pb.x0, rest=rest, rest_gain=1.0, rest_tol=1e-6)
    assert first.converged and near.converged

    def free_pull(x: np.ndarray) -> float:  # the part of rest − x the position leaves free
        J = rob.frame_jacobian(x, TOOL)[:3]
        return float(np.linalg.norm((np.eye(rob.n) - np.linalg.pinv(J) @ J) @ (rest - x)))

    assert free_pull(near.x) < 1e-5 < 1e-2 < free_pull(first.x)
    assert np.linalg.norm(near.x - rest) < np.linalg.norm(first.x - rest) - 0.01
    # without rest_tol the pull stops with the pose: the same as before the option existed
    np.testing.assert_array_equal(first.x, solve_ik(rob, TOOL, target, x0=pb.x0, rest=rest).x)
