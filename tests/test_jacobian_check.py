"""The public Jacobian check (ikkt.check_jacobians, Feature.check_jacobian, CustomFeature's
check=True): wrong Jacobians are caught and named, the built-in features pass, kinks are
reported instead of judged, bad input gets a named error."""

from __future__ import annotations

import json
from collections.abc import Mapping

import numpy as np
import pytest
from numpy.typing import NDArray

import ikkt
from ikkt.errors import InvalidInputError, MissingEnvironmentError
from ikkt.experiments.reach import reach_problem
from ikkt.features import (
    Context,
    CustomFeature,
    Feature,
    FramePosition,
    JointAcceleration,
    JointLimits,
)
from ikkt.robots import panda

ROBOT = panda()
LINK = "panda_link4"
Y = {"target": [0.45, 0.25, 0.25], "elbow_z": [0.5]}


def elbow(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
    return np.array([ROBOT.frame_pose(w[-1], LINK)[0][2] - env["elbow_z"][0]])


def elbow_jacobian(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
    return ROBOT.frame_jacobian(w[-1], LINK)[2].reshape(1, 1, -1)


def half_jacobian(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
    return 0.5 * elbow_jacobian(w, env)


def elbow_feature(jacobian=elbow_jacobian, **kw) -> CustomFeature:  # type: ignore[no-untyped-def]
    return CustomFeature(
        ROBOT, elbow, dim=1, jacobian=jacobian, env={"elbow_z": (1,)}, frames=[LINK],
        name="elbow", **kw,
    )  # fmt: skip


def audit_problem(jacobian=elbow_jacobian, T: int = 20) -> ikkt.MotionProblem:  # type: ignore[no-untyped-def]
    """The audit's problem (r_custom_wrong_jacobian.py) on the Panda."""
    pb = ikkt.MotionProblem(ROBOT, T=T, tau=0.05, order=2, scaling="auto")
    pb.add_cost(JointAcceleration(ROBOT), "all", param="transition")
    pb.add_cost(elbow_feature(jacobian), "all", param="elbow")
    pb.add_eq(FramePosition(ROBOT, "panda_hand_tcp", target="target"), "final", name="reach")
    pb.add_ineq(JointLimits(ROBOT), "all")
    return pb


# ----------------------------------------------------------------------------- wrong Jacobians
def test_a_half_jacobian_is_caught_and_named() -> None:
    good = ikkt.check_jacobians(audit_problem(), y=Y)
    assert good.passed, good.summary()
    check = ikkt.check_jacobians(audit_problem(half_jacobian), y=Y)
    assert not check.passed
    assert check.failed == ["elbow"]
    elbow_check = check.term("elbow")
    assert elbow_check.max_rel_error == pytest.approx(0.5, abs=1e-3)
    assert elbow_check.worst is not None and elbow_check.worst.wrt_time == elbow_check.worst.time
    assert elbow_check.worst.analytic == pytest.approx(0.5 * elbow_check.worst.finite_difference)
    assert all(check.term(n).passed for n in ("transition", "reach", "joint_limits"))
    text = check.summary()
    assert "FAILED: elbow" in text and "off by 0.5" in text and "CustomFeature" in text
    data = json.loads(json.dumps(check.to_dict()))
    assert data["passed"] is False and data["failed"] == ["elbow"]
    assert data["terms"][1]["worst"]["joint"] == elbow_check.worst.joint


class HalfPosition(Feature):
    """A user's own feature: the z of a frame with a Jacobian half the true one."""

    def __init__(self, robot: ikkt.Robot, frame: str, scale: float = 0.5) -> None:
        self.order, self.dim, self.name = 0, 1, "half_z"
        self.frame, self.scale = frame, scale
        self.use_frames(frame)

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[np.ndarray, np.ndarray]:
        z = ctx.frame_position(self.frame, rows)[:, 2:]
        jac = self.scale * ctx.frame_linear_jacobian(self.frame, rows)[:, 2:]
        return z, jac[:, :, None, :]


def test_a_feature_subclass_with_a_wrong_jacobian_is_caught() -> None:
    assert HalfPosition(ROBOT, LINK, scale=1.0).check_jacobian().passed
    check = HalfPosition(ROBOT, LINK).check_jacobian()
    assert check.failed == ["half_z"]
    assert "off by 0.5" in check.summary()


def test_a_wrong_block_of_a_second_order_window_is_caught_at_its_configuration() -> None:
    def fn(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.array([w[0, 1] * w[2, 3]])

    def jac(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
        out = np.zeros((1, 3, 7))
        out[0, 0, 1], out[0, 2, 3] = w[2, 3], 1.001 * w[0, 1]  # 0.1 % off in x_t's block
        return out

    feature = CustomFeature(ROBOT, fn, dim=1, order=2, jacobian=jac, name="product")
    check = feature.check_jacobian()
    worst = check.term("product").worst
    assert not check.passed and worst is not None
    assert (worst.wrt_time, worst.joint) == (worst.time, ROBOT.joint_names[3])


class Leaky(Feature):
    """Order 0, but reads the previous configuration too."""

    def __init__(self, robot: ikkt.Robot) -> None:
        self.order, self.dim, self.name = 0, 1, "leaky"

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[np.ndarray, np.ndarray]:
        val = (ctx.x[rows, 0] + 0.5 * ctx.x[rows - 1, 0])[:, None]
        jac = np.zeros((rows.size, 1, 1, ctx.x.shape[1]))
        jac[:, 0, 0, 0] = 1.0
        return val, jac


def test_a_feature_reading_outside_its_window_is_caught() -> None:
    pb = ikkt.MotionProblem(ROBOT, T=6, order=2)
    pb.add_cost(Leaky(ROBOT), "all", name="leaky", param="c")
    check = ikkt.check_jacobians(pb)
    assert check.failed == ["leaky"]
    worst = check.term("leaky").worst
    assert worst is not None and worst.wrt_time == worst.time - 1


class Inconsistent(Feature):
    """``values`` (the line search's) differs from ``compute``'s values."""

    def __init__(self, robot: ikkt.Robot) -> None:
        self.order, self.dim, self.name = 0, 1, "inconsistent"

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[np.ndarray, np.ndarray]:
        jac = np.zeros((rows.size, 1, 1, ctx.x.shape[1]))
        jac[:, 0, 0, 0] = 1.0
        return ctx.x[rows, :1], jac

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> np.ndarray:
        return ctx.x[rows, :1] + 1e-3


def test_values_that_differ_from_compute_fail() -> None:
    check = Inconsistent(ROBOT).check_jacobian()
    assert check.failed == ["inconsistent"]
    assert check.term("inconsistent").value_error > 1e-4
    assert "values() and compute() disagree" in check.summary()


# ----------------------------------------------------------------------------- built-ins pass
def test_the_reach_problem_passes_quickly_at_a_start_and_at_its_solution() -> None:
    pb, y = reach_problem(T=100)
    check = ikkt.check_jacobians(pb, y=y)
    assert check.passed, check.summary()
    assert [t.term for t in check.terms] == list(pb.term_names)
    assert max(t.max_rel_error for t in check.terms) < 1e-7
    assert check.evaluations == 2 * 3 * pb.n + 2  # perturbed in 3 colours, whatever T
    assert check.seconds < 5.0
    sol = ikkt.optimize(pb, {"transition": 1.0}, y)
    at_solution = ikkt.check_jacobians(pb, sol.x, y, terms=["obstacle", "reach"])
    assert at_solution.passed, at_solution.summary()
    assert [t.term for t in at_solution.terms] == ["obstacle", "reach"]


def test_a_kink_is_reported_not_judged() -> None:
    def fn(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.abs(w[-1, :2])

    def jac(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
        out = np.zeros((2, 1, 7))
        out[[0, 1], 0, [0, 1]] = np.sign(w[-1, :2])
        return out

    feature = CustomFeature(ROBOT, fn, dim=2, jacobian=jac, name="abs")
    x = np.tile(ROBOT.home, (4, 1)) + 0.1
    x[:, 0] = 0.0  # |x_0| at its kink at every step
    check = feature.check_jacobian(x=x)
    assert check.passed
    assert check.term("abs").non_smooth_rows == 4
    assert "non-smooth here" in check.summary()


# ----------------------------------------------------------------------------- check=True
def test_custom_feature_check_raises_at_first_use() -> None:
    pb = audit_problem(T=5)
    pb.terms[1].feature = elbow_feature(half_jacobian, check=True)
    with pytest.raises(InvalidInputError, match=r"'elbow': its jacobian disagrees.*check=False"):
        ikkt.optimize(pb, {"transition": 1.0, "elbow": 1.0}, Y)


def test_custom_feature_check_passes_once_for_a_right_jacobian() -> None:
    calls = []

    def counted(w: np.ndarray, env: Mapping[str, np.ndarray]) -> np.ndarray:
        calls.append(1)
        return elbow(w, env)

    feature = CustomFeature(
        ROBOT, counted, dim=1, jacobian=elbow_jacobian, env={"elbow_z": (1,)}, frames=[LINK],
        check=True,
    )  # fmt: skip
    pb = ikkt.MotionProblem(ROBOT, T=5, tau=0.05)
    pb.add_cost(feature, "all", param="e")
    x = pb.initial_trajectory()
    pb.evaluate(x, Y)
    first = len(calls)
    assert first == 5 + 3 * 2 * 7  # the values, then 3 steps × 2 × 7 differences
    pb.evaluate(x, Y)
    assert len(calls) - first == 5  # checked once


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call,fragment",
    [
        (lambda pb: ikkt.check_jacobians(pb, np.zeros((3, 7)), Y), r"x must have shape \(20, 7\)"),
        (lambda pb: ikkt.check_jacobians(pb, np.full((20, 7), np.nan), Y), "NaN"),
        (lambda pb: ikkt.check_jacobians(pb, y=Y, prefix=np.zeros(7)), "prefix"),
        (lambda pb: ikkt.check_jacobians(pb, y=Y, terms=["nope"]), "no term"),
        (lambda pb: ikkt.check_jacobians(pb, y=Y, tol=0.0), "tol"),
        (lambda pb: ikkt.check_jacobians(pb, y=Y, step="small"), "step"),
        (lambda pb: ikkt.check_jacobians(pb, y=Y, tau=0.1), "tau"),
        (lambda pb: ikkt.check_jacobians("problem", y=Y), "MotionProblem or a Feature"),
        (lambda pb: pb.terms[0].feature.check_jacobian(x=np.zeros(7)), r"x \(a \(T, n\)"),
        (lambda pb: pb.terms[0].feature.check_jacobian(x=[[0.0] * 7, [0.0]]), "numeric"),
        (lambda pb: ikkt.check_jacobians(pb, y=Y, seed=-1), "seed"),
        (lambda pb: elbow_feature(check="yes"), "check must be True or False"),
    ],
)
def test_bad_input_is_named(call, fragment: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidInputError, match=fragment):
        call(audit_problem())


def test_a_missing_environment_value_is_named() -> None:
    with pytest.raises(MissingEnvironmentError, match="elbow_z"):
        ikkt.check_jacobians(audit_problem(), y={"target": [0.4, 0.2, 0.3]})
