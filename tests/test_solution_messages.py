"""What the forward solver's results and entry points say when they are asked wrongly: a term of
another kind named as one, one trajectory given as the starts, a failed solve with the user's own
Jacobians, a misspelt URDF path, the robot's repr."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.errors import InvalidInputError, RobotModelError, UnknownNameError
from ikkt.experiments.reach import reach_problem
from ikkt.features import CustomFeature


@pytest.fixture(scope="module")
def reach() -> tuple[ikkt.MotionProblem, dict, ikkt.Solution]:
    pb, y = reach_problem(15)
    return pb, y, ikkt.optimize(pb, y=y)


def test_a_term_of_another_kind_is_named_as_one(reach) -> None:
    _, _, sol = reach
    with pytest.raises(UnknownNameError, match=r"'reach' is an equality term \(every row"):
        sol.active["reach"]
    with pytest.raises(UnknownNameError, match="'transition' is a cost term; its terms: reach"):
        sol.multipliers["transition"]
    with pytest.raises(UnknownNameError, match="'obstacle' is an inequality term; its terms"):
        sol.cost_terms["obstacle"]
    with pytest.raises(UnknownNameError, match=r"did you mean 'obstacle'\?"):  # a typo, as before
        sol.active["obstcle"]
    assert sol.active["obstacle"].shape == sol.multipliers["obstacle"].shape


def test_one_trajectory_is_not_taken_for_the_starts(reach) -> None:
    pb, y, sol = reach
    with pytest.raises(InvalidInputError, match=r"sequence of starts, got one array of shape"):
        ikkt.optimize_multistart(pb, None, y, sol.x)
    # an (S, T, n) array is S starts
    two = ikkt.optimize_multistart(pb, None, y, np.stack([sol.x, sol.x + 1e-3]))
    assert two.converged and np.abs(two.x - sol.x).max() < 1e-6
    with pytest.raises(InvalidInputError, match="at least one start"):
        ikkt.optimize_multistart(pb, None, y, [])


def _height_problem(sign: float) -> tuple[ikkt.MotionProblem, dict]:
    """The hand above a plane over the reach's first 10 steps (where it passes below it), as a
    CustomFeature inequality with its Jacobian (times ``sign``: −1 is a wrong one)."""
    pb, y = reach_problem(15)
    rob = pb.robot

    def below(window: np.ndarray, env: dict) -> np.ndarray:
        p, _ = rob.frame_pose(window[-1], "panda_hand")
        return np.array([env["floor"][0] - p[2]])

    def jac(window: np.ndarray, env: dict) -> np.ndarray:
        J = np.zeros((1, 1, rob.n))
        J[0, 0] = -sign * rob.frame_jacobian(window[-1], "panda_hand")[2]
        return J

    feature = CustomFeature(rob, below, dim=1, jacobian=jac, env={"floor": (1,)}, name="above")
    pb.add_ineq(feature, range(1, 11), name="above")
    return pb, {**y, "floor": np.array([0.63])}


def test_a_failed_solve_with_own_jacobians_points_to_the_check() -> None:
    pb, y = _height_problem(-1.0)
    sol = ikkt.optimize(pb, y=y)
    assert not sol.converged
    assert "term(s) above have your own Jacobian" in sol.reason
    assert "ikkt.check_jacobians(problem, x, y)" in sol.reason
    good, y = _height_problem(1.0)
    right = ikkt.optimize(good, y=y)
    assert right.converged and right.active["above"].any()
    # and a problem without own Jacobians is told nothing of them: a target out of reach
    plain, y0 = reach_problem(15)
    far = ikkt.optimize(plain, y={**y0, "target": np.array([2.0, 0.0, 0.5])})
    assert not far.converged and far.reason.startswith("infeasible")
    assert "Jacobian" not in far.reason


def test_a_misspelt_urdf_path_names_the_one_that_exists(tmp_path: Path) -> None:
    folder = tmp_path / "arm_description" / "urdf"
    folder.mkdir(parents=True)
    (folder / "arm.urdf").write_text("<robot name='arm'/>")
    wrong = tmp_path / "arm_descripton" / "urdf" / "amr.urdf"
    with pytest.raises(RobotModelError, match=r"does not exist \(did you mean '.*arm_description"):
        ikkt.Robot.from_urdf(wrong)
    with pytest.raises(RobotModelError, match=r"does not exist$"):  # nothing close
        ikkt.Robot.from_urdf(tmp_path / "zzz" / "q.urdf")


def test_the_robot_repr_names_its_attribute() -> None:
    rob = ikkt.robots.panda()
    assert f"joint_names={list(rob.joint_names)}" in repr(rob)


def test_the_summary_counts_active_rows_per_term(reach) -> None:
    _, _, sol = reach
    counts = {n: int(a.sum()) for n, a in sol.active.items()}
    assert counts["obstacle"] > 0 and counts["joint_limits"] == 0
    line = next(ln for ln in sol.summary().splitlines() if "active inequality rows" in ln)
    assert line.strip() == (
        f"active inequality rows: {sum(counts.values())} (obstacle {counts['obstacle']})"
    )
