"""A start that violates a constraint imposed from t = 1 is said so (ikkt.solve.start).

The prefix is given, not optimised, so the solver reports "converged" while the first step
jumps out of the violation (audit UR10: a tool starting inside an obstacle left it at about
2.6 m/s); the solution's notes and ``start_violations`` name the term and the amount."""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.features import (
    FramePosition,
    JointAcceleration,
    JointLimits,
    JointPosition,
    JointVelocity,
    SphereDistance,
)

HAND = "panda_hand_tcp"


def _problem(order: int = 2) -> tuple[ikkt.MotionProblem, np.ndarray]:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=10, tau=0.1, order=order, scaling="auto")
    if order == 2:
        pb.add_cost(JointAcceleration(rob), "all", param="transition")
    pb.add_cost(FramePosition(rob, HAND, target="goal"), "final", param="reach")
    pb.add_ineq(SphereDistance(rob, [(HAND, 0.05)], center="ball", radius_b=0.05), "all",
                name="obstacle")  # fmt: skip
    pb.add_ineq(JointLimits(rob), "all")
    start, _ = rob.frame_pose(pb.x0, HAND)
    return pb, start


def test_a_start_inside_an_obstacle_is_named_with_its_depth() -> None:
    pb, start = _problem()
    y = {"goal": start + [0.0, 0.3, 0.0], "ball": start}  # the ball centred on the tool
    sol = ikkt.optimize(pb, y=y)
    assert sol.converged  # the constraints hold at t ≥ 1: the first step jumps out
    (v,) = sol.start_violations
    assert (v.term, v.kind, v.time, v.unit) == ("obstacle", "ineq", 0, "m")
    assert v.violation == pytest.approx(0.10)  # tool at the centre: 5 + 5 cm deep
    note = sol.notes[0]
    assert note.startswith("the start x0 (t=0) violates inequality term 'obstacle' by 0.1 m")
    assert "imposed from t=1 only" in note and "the first step, 0.1 s, moves joint" in note
    assert ikkt.start_violations(pb, y) == sol.start_violations  # the check before solving
    assert "note: the start x0" in sol.summary()


def test_a_start_clear_of_the_constraints_has_no_such_note() -> None:
    pb, start = _problem()
    y = {"goal": start + [0.0, 0.3, 0.0], "ball": start + [0.0, -0.3, 0.0]}
    sol = ikkt.optimize(pb, y=y)
    assert sol.converged and sol.start_violations == [] and ikkt.start_violations(pb, y) == []
    assert not any("start" in n for n in sol.notes)


def test_only_terms_imposed_from_the_first_step_are_checked() -> None:
    """An equality at the final step is the goal, not something the start must meet; a
    velocity bound is checked at t = 0 from the prefix's x_-1 (order 2: a start velocity)."""
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=10, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(rob), "all", param="transition")
    goal = pb.x0 + 0.3
    pb.add_eq(JointPosition(rob, target=goal), "final", name="goal")
    pb.add_ineq(JointVelocity(rob, joints=["panda_joint1"], target=[1.0]), "all", name="fast")
    assert ikkt.start_violations(pb) == []  # at rest: v_0 = 0
    pb.set_prefix(prefix=[pb.x0 - [0.2, 0, 0, 0, 0, 0, 0], pb.x0])  # 2 rad/s on joint 1
    (v,) = ikkt.start_violations(pb)
    assert (v.term, v.time) == ("fast", 0) and v.violation == pytest.approx(1.0)
    assert ikkt.start_violations(pb, tol=1.5) == []


def test_order_0_checks_x0_and_an_order_2_prefix_each_of_its_rows() -> None:
    pb, start = _problem(order=0)
    y = {"goal": start, "ball": start}
    (v,) = ikkt.start_violations(pb, y)
    assert v.time == 0 and v.violation == pytest.approx(0.10)
    pb2, _ = _problem()
    away = pb2.x0 + [0.3, 0, 0, 0, 0, 0, 0]  # the tool 15 cm from the ball
    pb2.set_prefix(prefix=[pb2.x0, away])  # x_-1 in the ball, x_0 clear of it
    (v,) = ikkt.start_violations(pb2, y)
    assert v.time == -1 and v.violation == pytest.approx(0.10)
    note = ikkt.optimize(pb2, y=y).notes[0]
    assert note.startswith("the prefix at t=-1 violates inequality term 'obstacle'")
