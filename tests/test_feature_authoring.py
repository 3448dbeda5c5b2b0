"""A researcher writing their own features: the mistakes a Feature subclass or a CustomFeature
can make are named (audit s23-extend), never a bare AttributeError, IndexError or unpacking
ValueError from inside the library."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

import ikkt
from ikkt.demos import Demonstration
from ikkt.errors import InvalidInputError, MissingEnvironmentError
from ikkt.features import Context, CustomFeature, Feature, FramePosition, JointAcceleration
from ikkt.features.base import Target
from ikkt.robots import panda

ROBOT = panda()
TOOL = "panda_hand_tcp"
Y = {"target": [0.45, 0.3, 0.3], "table": [0.1]}
Rows = NDArray[np.intp]


class ToolHeight(Feature):
    """The tool's height above the table plane ``z = y["table"]`` (order 0)."""

    order = 0
    dim = 1

    def __init__(self, robot: ikkt.Robot, frame: str, *, table: str = "table") -> None:
        self.frame = frame
        self.use_frames(frame)
        self.table = Target(table, 1, "table height")
        self.name = "height"

    def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
        p = ctx.frame_position(self.frame, rows)
        jac = ctx.frame_linear_jacobian(self.frame, rows)
        return (p[:, 2] - self.table.resolve(ctx)[0])[:, None], jac[:, 2:3, None, :]


def solve_with(feature: Feature, y: dict[str, list[float]] = Y) -> ikkt.Solution:
    pb = ikkt.MotionProblem(ROBOT, T=6, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(ROBOT), "all", param="acc")
    pb.add_cost(feature, "all", param="f")
    pb.add_eq(FramePosition(ROBOT, TOOL, target="target"), "final", name="reach")
    return ikkt.optimize(pb, {"acc": 1.0, "f": 1.0}, y=y)


def test_a_value_read_but_not_declared_is_named_as_undeclared_not_as_missing_from_y() -> None:
    class Undeclared(ToolHeight):
        def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
            v, j = super().compute(ctx, rows)
            return v - ctx.env_value("lift"), j

    with pytest.raises(MissingEnvironmentError, match="no feature of the problem declares it"):
        solve_with(Undeclared(ROBOT, TOOL), {**Y, "lift": [0.1]})  # given in y, not declared


def test_the_robot_parameter_may_have_another_name() -> None:
    class Named(ToolHeight):
        def __init__(self, rob: ikkt.Robot, frame: str) -> None:
            super().__init__(rob, frame)

    class Star(ToolHeight):
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    for f in (Named(ROBOT, TOOL), Star(ROBOT, TOOL), Star(robot=ROBOT, frame=TOOL)):
        assert f.robot is ROBOT
        assert "rob" not in f.arguments and "robot" not in str(f.describe())
        assert solve_with(f).converged
    assert Star(ROBOT, TOOL, table="t").env_spec() == {"t": (1,)}


def test_a_subclass_without_a_constructor_is_refused_by_name() -> None:
    class NoInit(Feature):
        name = "noinit"

        def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
            raise AssertionError("not reached")

    with pytest.raises(InvalidInputError, match="NoInit 'noinit' has no robot.*robot first"):
        solve_with(NoInit())


def test_custom_feature_env_must_be_a_mapping() -> None:
    with pytest.raises(InvalidInputError, match="env must map each environment name"):
        CustomFeature(ROBOT, lambda w, e: w[-1, :1], dim=1, env=["table"])  # type: ignore[arg-type]


class OnlyValues(ToolHeight):
    def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
        return super().compute(ctx, rows)[0]  # type: ignore[return-value]


class ListValues(ToolHeight):
    def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
        v, j = super().compute(ctx, rows)
        return v.tolist(), j  # type: ignore[return-value]


class ListJacobian(ToolHeight):
    def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
        v, j = super().compute(ctx, rows)
        return v, j.tolist()  # type: ignore[return-value]


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        (OnlyValues, r"compute\(\) returned ndarray; it must return \(values, jacobian\)"),
        (ListValues, "returned values as list; expected a numpy array of shape"),
        (ListJacobian, "returned a Jacobian as list; expected a numpy array of shape"),
    ],
)
def test_compute_returning_the_wrong_types_is_named(cls: type[Feature], match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        solve_with(cls(ROBOT, TOOL))


class FlatCurvature(ToolHeight):
    def curvature(self, ctx: Context, rows: Rows, weights: np.ndarray) -> np.ndarray:
        return np.zeros((rows.size, ctx.x.shape[1]))  # (nt, n), not (nt, W, W)


class NanCurvature(ToolHeight):
    def curvature(self, ctx: Context, rows: Rows, weights: np.ndarray) -> np.ndarray:
        n = ctx.x.shape[1]
        return np.full((rows.size, n, n), np.nan)


@pytest.mark.parametrize(
    ("cls", "match"),
    [
        (FlatCurvature, r"curvature\(\) returned \(6, 7\); expected None or an array of shape"),
        (NanCurvature, r"curvature\(\) returned NaN or inf"),
    ],
)
def test_a_curvature_of_the_wrong_shape_or_nan_is_named(cls: type[Feature], match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):  # the endgame reads the cost's
        solve_with(cls(ROBOT, TOOL))


# ikkt.check_jacobians checks a feature's other promises: what it declares, `linear`, curvature


def checked(feature: Feature) -> ikkt.JacobianCheck:
    """The check of ``feature`` in a problem whose other terms declare the tool frame and
    ``y["table"]`` (so an undeclared read of either works here)."""
    pb = ikkt.MotionProblem(ROBOT, T=5, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(ROBOT), "all", param="acc")
    pb.add_cost(feature, "all", param="f", name="mine")
    pb.add_eq(FramePosition(ROBOT, TOOL, target="target"), "final", name="reach")
    pb.add_ineq(ToolHeight(ROBOT, TOOL), "all", name="above")
    return ikkt.check_jacobians(pb, y=Y)


class Undeclaring(Feature):
    """Reads the tool frame and y["table"] without declaring either."""

    def __init__(self, robot: ikkt.Robot, frame: str) -> None:
        self.name = "undeclaring"

    def compute(self, ctx: Context, rows: Rows) -> tuple[np.ndarray, np.ndarray]:
        p = ctx.frame_position(TOOL, rows)
        jac = ctx.frame_linear_jacobian(TOOL, rows)
        return p[:, 2:3] - ctx.env_value("table"), jac[:, 2:3, None, :]


class FalselyLinear(ToolHeight):
    linear = True


class WrongCurvature(ToolHeight):
    def curvature(self, ctx: Context, rows: Rows, weights: np.ndarray) -> np.ndarray:
        return weights[:, :1, None] * np.eye(ctx.x.shape[1])[None]


class RightCurvature(ToolHeight):
    def curvature(self, ctx: Context, rows: Rows, weights: np.ndarray) -> np.ndarray | None:
        p = ctx.frame_position(self.frame, rows)
        return ctx.point_hessian(self.frame, rows, p, weights[:, :1] * np.array([0.0, 0.0, 1.0]))


@pytest.mark.parametrize(
    ("cls", "notes"),
    [
        (
            Undeclaring,
            [
                r"reads frame\(s\) \['panda_hand_tcp'\] that it does not declare",
                r"reads environment value\(s\) \['table'\] that it does not declare",
            ],
        ),
        (FalselyLinear, [r"declares linear = True but its Jacobian changes with x"]),
        (WrongCurvature, [r"curvature\(\) disagrees with finite differences of its Jacobian"]),
    ],
)
def test_a_broken_promise_fails_the_check_with_the_jacobian_right(
    cls: type[Feature], notes: list[str]
) -> None:
    check = checked(cls(ROBOT, TOOL))
    mine = check.term("mine")
    assert mine.max_rel_error < 1e-6  # the Jacobian itself is right
    assert not check.passed and check.failed == ["mine"] and not mine.passed
    assert len(mine.problems) == len(notes)
    for note, pattern in zip(mine.problems, notes, strict=True):
        assert re.search(pattern, note), note
        assert f"mine: {note}" in check.summary()
    terms = check.to_dict()["terms"]
    assert isinstance(terms, list) and tuple(terms[1]["problems"]) == mine.problems


def test_a_right_curvature_and_a_declared_feature_pass() -> None:
    check = checked(RightCurvature(ROBOT, TOOL))
    assert check.passed, check.summary()
    assert check.term("mine").problems == ()


# learned models and cross-validation with the researcher's own features and learners


def _learned_on_own_features(tmp_path: Path) -> tuple[ikkt.MotionProblem, list[Demonstration]]:
    pb = ikkt.MotionProblem(ROBOT, T=6, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(ROBOT), "all", param="acc")
    pb.add_cost(ToolHeight(ROBOT, TOOL), "all", param="height")
    pb.add_eq(FramePosition(ROBOT, TOOL, target="target"), "final", name="reach")
    demos = []
    for i, z in enumerate((0.3, 0.35, 0.4)):
        y = {"target": [0.45, 0.2, z], "table": [0.1]}
        sol = ikkt.optimize(pb, {"acc": 1.0, "height": 3.0}, y=y)
        demos.append(Demonstration.from_solution(pb, sol, y, name=f"d{i}"))
    return pb, demos


def test_a_model_without_its_task_names_the_features_a_task_file_cannot_hold(
    tmp_path: Path,
) -> None:
    pb, demos = _learned_on_own_features(tmp_path)
    ikkt.learn(pb, demos).model("mine").save(tmp_path / "mine.json")
    model = ikkt.LearnedModel.load(tmp_path / "mine.json")
    with pytest.raises(InvalidInputError, match=r"task file cannot name: ToolHeight \(") as exc:
        model.build_problem()
    assert "optimize(problem, LearnedModel.load(MODEL).theta_for(problem), y)" in (
        exc.value.cli_message()
    )
    assert model.theta_for(pb) == pytest.approx({"acc": 0.25, "height": 0.75}, rel=1e-6)


@pytest.mark.skipif(not ikkt.parallel.can_fork(), reason="fork-based workers: Linux only")
def test_a_learner_s_state_stays_in_the_worker_as_the_docs_say(tmp_path: Path) -> None:
    pb, demos = _learned_on_own_features(tmp_path)
    calls: list[int] = []

    def counting(problem: ikkt.MotionProblem, train: list[Demonstration]) -> dict[str, float]:
        calls.append(len(train))  # a closure over the caller's list
        return {"acc": 0.25, "height": 0.75}

    for n, seen in ((1, [2, 2, 2]), (2, [2, 2, 2])):  # workers: the caller's list unchanged
        report = ikkt.cross_validate(pb, demos, frame=TOOL, learners={"c": counting}, workers=n)
        assert report.failed == {} and calls == seen
