"""Contact features (ikkt.features.contact): Jacobians against finite differences, values.

Same checker as tests/test_jacobians.py: every entry of the extended trajectory is perturbed,
kinematics are recomputed, and the analytic window Jacobian must match row by row.
"""

from __future__ import annotations

import json
from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from fdcheck import K_ROWS, evaluate, get_robot, jacobian_error, random_trajectory
from ikkt.errors import InvalidInputError
from ikkt.features import Feature
from ikkt.features.contact import AxisCoordinates, BoxClearance, axis_frame
from ikkt.robot import Robot

TIP = {"panda": "panda_hand_tcp", "pr2": "r_gripper_tool_frame"}
MID = {"panda": "panda_link5", "pr2": "r_wrist_flex_link"}


def box_env(robot: Robot, frame: str, x_ext: np.ndarray, where: str, seed: int) -> dict:
    """A box placed so that the tip is outside a face, outside an edge/corner, or inside."""
    rng = np.random.default_rng(seed)
    p = robot.frame_pose(x_ext[-1], frame)[0]
    axis = rng.standard_normal(3)
    rot = pin.exp3(axis / np.linalg.norm(axis) * 0.7)
    half = np.array([0.10, 0.15, 0.05])
    local = {
        "face": np.array([0.25, 0.02, -0.01]),  # beyond the +x face
        "corner": np.array([0.2, 0.25, 0.12]),  # beyond a corner
        "inside": np.array([0.08, -0.02, 0.0]),  # nearest face +x (0.02 away; others ≥ 0.05)
    }[where]
    return {"c": p - rot @ local, "R": rot, "half": half}


CASES: dict[str, Callable[[Robot, str], Feature]] = {
    "axis_all_env": lambda rob, r: AxisCoordinates(rob, TIP[r], origin="o", axis="a"),
    "axis_along_target": lambda rob, r: AxisCoordinates(
        rob, TIP[r], origin="o", axis=[1.0, 0.2, 0.0], components=("along",), target=[0.05]
    ),
    "axis_side_up_offset": lambda rob, r: AxisCoordinates(
        rob,
        MID[r],
        origin=[0.5, -0.2, 0.8],
        axis="a",
        components=("side", "up"),
        offset_point=[0.0, 0.02, 0.1],
    ),
}


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("robot_name", ["panda", "pr2"])
def test_axis_coordinates_jacobian(robot_name: str, case: str, seed: int) -> None:
    robot = get_robot(robot_name)
    x_ext = random_trajectory(robot, seed)
    rng = np.random.default_rng(seed + 10)
    env = {"o": rng.standard_normal(3), "a": rng.standard_normal(3)}
    assert jacobian_error(robot, CASES[case](robot, robot_name), x_ext, env) <= 1e-5


@pytest.mark.parametrize("where", ["face", "corner", "inside"])
@pytest.mark.parametrize("robot_name", ["panda", "pr2"])
def test_box_clearance_jacobian(robot_name: str, where: str) -> None:
    robot = get_robot(robot_name)
    x_ext = random_trajectory(robot, 3, spread=0.002)  # all rows in the same region of the box
    b = box_env(robot, TIP[robot_name], x_ext, where, 4)
    feature = BoxClearance(
        robot,
        [(TIP[robot_name], 0.02), (TIP[robot_name], 0.01, [0.0, 0.0, -0.001])],
        center="c",
        rotation="R",
        half_extents=b["half"],
        margin=0.005,
    )
    assert jacobian_error(robot, feature, x_ext, {"c": b["c"], "R": b["R"]}) <= 1e-5
    check = feature.check_jacobian(y={"c": b["c"], "R": b["R"]}, x=x_ext[2:])  # the public one
    assert check.passed and check.terms[0].non_smooth_rows == 0, check.summary()


def test_axis_frame_is_right_handed_and_horizontal() -> None:
    for a in ([1, 0, 0], [0, -2, 0], [1, 1, 0.3], [0, 0, 1], [0, 0, -1]):
        F = axis_frame(a)
        np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(F), 1.0)
        np.testing.assert_allclose(F[:, 0], np.asarray(a) / np.linalg.norm(a))
        assert abs(F[2, 1]) < 1e-12  # "side" is horizontal
    np.testing.assert_allclose(axis_frame([1, 0, 0]), np.eye(3), atol=1e-12)
    with pytest.raises(InvalidInputError, match="non-zero"):
        axis_frame([0, 0, 0])


def test_axis_coordinates_values() -> None:
    robot = get_robot("panda")
    x = robot.home
    p = robot.frame_pose(x, TIP["panda"])[0]
    origin = p - np.array([0.3, -0.02, 0.05])  # along x: 0.3, side (+y): −0.02, up: 0.05
    feat = AxisCoordinates(robot, TIP["panda"], origin=origin, axis=[2.0, 0.0, 0.0])
    val, _ = evaluate(robot, feat, np.tile(x, (K_ROWS, 1)), {})
    np.testing.assert_allclose(val[0], [0.3, -0.02, 0.05], atol=1e-12)
    sub = AxisCoordinates(
        robot, TIP["panda"], origin="o", axis="a", components=("up", "along"), target=[0.05, 0.1]
    )
    val, _ = evaluate(robot, sub, np.tile(x, (K_ROWS, 1)), {"o": origin, "a": np.eye(3)[0]})
    np.testing.assert_allclose(val[0], [0.0, 0.2], atol=1e-12)
    assert sub.env_spec() == {"o": (3,), "a": (3,)}
    with pytest.raises(InvalidInputError, match="components"):
        AxisCoordinates(robot, TIP["panda"], origin="o", axis="a", components=("along", "along"))
    with pytest.raises(InvalidInputError, match="components"):
        AxisCoordinates(robot, TIP["panda"], origin="o", axis="a", components=("sideways",))


def test_box_clearance_values() -> None:
    robot = get_robot("panda")
    x = robot.home
    p = robot.frame_pose(x, TIP["panda"])[0]
    half = np.array([0.1, 0.1, 0.1])
    feat = BoxClearance(
        robot,
        [(TIP["panda"], 0.01)],
        center="c",
        rotation=np.eye(3),
        half_extents=half,
        margin=0.002,
    )

    def g(center: np.ndarray) -> float:
        val, _ = evaluate(robot, feat, np.tile(x, (K_ROWS, 1)), {"c": center})
        return float(val[0, 0])

    # 0.05 beyond the −x face: g = 0.012 − 0.05
    assert np.isclose(g(p + np.array([0.15, 0.0, 0.0])), 0.012 - 0.05)
    # beyond an edge by (0.03, 0.04): distance 0.05
    assert np.isclose(g(p - np.array([0.13, 0.14, 0.0])), 0.012 - 0.05)
    # inside, 0.03 from the nearest face
    assert np.isclose(g(p + np.array([0.07, 0.0, 0.0])), 0.012 + 0.03)
    assert feat.env_spec() == {"c": (3,)}
    json.dumps(feat.describe())
    json.dumps(AxisCoordinates(robot, TIP["panda"], origin="o", axis=[1, 0, 0]).describe())
    with pytest.raises(InvalidInputError, match="half_extents"):
        BoxClearance(
            robot,
            [(TIP["panda"], 0.01)],
            center="c",
            rotation=np.eye(3),
            half_extents=[0.1, 0.0, 0.1],
        )
    with pytest.raises(InvalidInputError, match="at least one"):
        BoxClearance(robot, [], center="c", rotation=np.eye(3), half_extents=half)
    with pytest.raises(InvalidInputError, match="≥ 0"):
        BoxClearance(
            robot, [(TIP["panda"], -0.01)], center="c", rotation=np.eye(3), half_extents=half
        )
