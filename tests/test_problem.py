"""MotionProblem: construction, time selections, parameters, terms, bad arguments."""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.features import FramePosition, JointAcceleration, JointVelocity


@pytest.fixture(scope="module")
def robot() -> ikkt.Robot:
    return ikkt.robots.panda()


def test_bad_problem_arguments(robot: ikkt.Robot) -> None:
    with pytest.raises(ikkt.InvalidInputError, match="T must be"):
        ikkt.MotionProblem(robot, T=0)
    with pytest.raises(ikkt.InvalidInputError, match="order k"):
        ikkt.MotionProblem(robot, T=5, order=3)
    with pytest.raises(ikkt.InvalidInputError, match="tau"):
        ikkt.MotionProblem(robot, T=5, tau=0.0)
    with pytest.raises(ikkt.InvalidInputError, match="x0"):
        ikkt.MotionProblem(robot, T=5, x0=np.zeros(3))
    with pytest.raises(ikkt.InvalidInputError, match="NaN"):
        ikkt.MotionProblem(robot, T=5, x0=np.full(7, np.nan))
    pb = ikkt.MotionProblem(robot, T=5, order=1)
    with pytest.raises(ikkt.InvalidInputError, match="order 2"):
        pb.add_cost(JointAcceleration(robot))
    with pytest.raises(ikkt.InvalidInputError, match="outside 1..T"):
        pb.add_cost(JointVelocity(robot), times=9)
    with pytest.raises(ikkt.UnknownFrameError, match="panda_hnd"):
        pb.add_eq(FramePosition(robot, "panda_hnd"), "final")
    with pytest.raises(ikkt.InvalidInputError, match="no terms"):
        ikkt.optimize(ikkt.MotionProblem(robot, T=3))


def test_time_selections(robot: ikkt.Robot) -> None:
    pb = ikkt.MotionProblem(robot, T=10)
    assert pb.resolve_times("all").tolist() == list(range(1, 11))
    assert pb.resolve_times("final").tolist() == [10]
    assert pb.resolve_times(-1).tolist() == [10]
    assert pb.resolve_times(range(8, 11)).tolist() == [8, 9, 10]
    assert pb.resolve_times([3, 1, 3]).tolist() == [1, 3]
    for bad, match in (
        (0, "outside"),
        ("first", "'all', 'final'"),
        ([], "empty"),
        ([1.5], "integers"),
    ):
        with pytest.raises(ikkt.InvalidInputError, match=match):
            pb.resolve_times(bad)  # type: ignore[arg-type]


def test_parameters_and_weights(robot: ikkt.Robot) -> None:
    pb = ikkt.MotionProblem(robot, T=4)
    pb.add_cost(JointAcceleration(robot), "all", param="smooth", weight=2.0)
    pb.add_cost(JointVelocity(robot), [1, 2], param="smooth", weight=0.5)
    pb.add_cost(JointVelocity(robot), "final", param="stop")
    assert pb.parameters == ("smooth", "stop")
    w = pb.weights({"smooth": 3.0, "stop": 5.0})
    assert w.shape == (4 * 7 + 2 * 7 + 7,)
    np.testing.assert_allclose(w[:28], 6.0)
    np.testing.assert_allclose(w[28:42], 1.5)
    np.testing.assert_allclose(w[42:], 5.0)
    per = pb.cost_weights({"smooth": 3.0, "stop": 5.0})
    assert [p.shape for p in per] == [(4, 7), (2, 7), (1, 7)]
    with pytest.raises(ikkt.UnknownParameterError, match="missing|no value"):
        pb.weights({"smooth": 1.0})
    with pytest.raises(ikkt.InvalidInputError, match="≥ 0"):
        pb.add_cost(JointVelocity(robot), param="neg", weight=-1.0)


def test_feature_of_another_robot_is_refused(robot: ikkt.Robot) -> None:
    pr2 = ikkt.robots.pr2_right_arm()
    pb = ikkt.MotionProblem(robot, T=4)
    with pytest.raises(ikkt.InvalidInputError, match="built for robot 'pr2_right_arm'"):
        pb.add_cost(JointAcceleration(pr2))
    again = ikkt.robots.panda()  # another object of the same model is fine
    pb.add_cost(JointAcceleration(again))
    assert pb.parameters == ("joint_acceleration",)
