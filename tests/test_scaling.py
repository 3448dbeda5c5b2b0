"""Automatic cost scaling: the rules, the normalisation, unit weights that work, solution notes.

The acceptance case: a UR5 (example-robot-data's URDF, not a bundled robot) wipes a table
with unit weights: reach the start of a line, stay in contact with the table plane, follow the
line, end at its end. With ``scaling="auto"`` it reaches both ends within 1 cm; with the raw
convention the same unit weights end tens of centimetres away, and the solution says so.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ikkt
from ikkt import scaling
from ikkt.features import (
    AxisCoordinates,
    FrameLinearVelocity,
    FrameOrientation,
    FramePosition,
    FrameVectorAlignment,
    JointAcceleration,
    JointLimits,
    JointPosition,
    JointTorques,
    JointVelocity,
    PlaneDistance,
)

UR5_HOME = [0.0, -1.7, 1.7, -1.57, -1.57, 0.0]
START, END = np.array([0.45, 0.15, 0.05]), np.array([0.45, -0.25, 0.05])


def ur5() -> ikkt.Robot:
    urdf = ikkt.robots.robots_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    return ikkt.Robot.from_urdf(urdf, name="ur5", home=UR5_HOME)


def wipe_problem(mode: str, T: int = 60, tau: float = 0.05) -> tuple[ikkt.MotionProblem, dict]:
    """Unit weights on every cost: transition, start, path (distance to the line), end."""
    rob = ur5()
    pb = ikkt.MotionProblem(rob, T=T, tau=tau, order=2, scaling=mode)  # type: ignore[arg-type]
    C = int(0.4 * T)
    wipe = list(range(C, T + 1))
    pb.add_cost(JointAcceleration(rob), "all", param="transition")
    pb.add_cost(FramePosition(rob, "tool0", target="start"), C, param="start")
    pb.add_eq(PlaneDistance(rob, "tool0", normal=[0, 0, 1], offset="table_z"), wipe, "contact")
    side = AxisCoordinates(rob, "tool0", origin="start", axis="direction", components=["side"])
    pb.add_cost(side, wipe, param="path")
    pb.add_cost(FramePosition(rob, "tool0", target="end"), "final", param="end")
    pb.add_ineq(JointLimits(rob), "all")
    y = {"start": START, "end": END, "direction": END - START, "table_z": [0.05]}
    return pb, y


def _ends(pb: ikkt.MotionProblem, sol: ikkt.Solution) -> tuple[float, float]:
    C = int(pb.term("start").times[0])
    p_start, _ = pb.robot.frame_pose(sol.x[C - 1], "tool0")
    p_end, _ = pb.robot.frame_pose(sol.x[-1], "tool0")
    return float(np.linalg.norm(p_start - START)), float(np.linalg.norm(p_end - END))


def test_ur5_wipe_with_unit_weights_reaches_its_targets_within_1cm() -> None:
    pb, y = wipe_problem("auto")
    sol = ikkt.optimize(pb, y=y)  # θ = all ones
    assert sol.converged and sol.max_violation <= 1e-6
    start_err, end_err = _ends(pb, sol)
    assert start_err <= 0.01 and end_err <= 0.01, (start_err, end_err)  # measured: 1.0, 0.8 mm
    assert sol.notes == []


def test_raw_unit_weights_miss_and_the_summary_says_so() -> None:
    pb, y = wipe_problem("none")
    sol = ikkt.optimize(pb, y=y)
    assert sol.converged  # converged, yet far from the targets: what the notes are for
    start_err, end_err = _ends(pb, sol)
    assert end_err > 0.1  # measured: 0.33 m
    text = sol.summary()
    assert "cost term 'end' ends far from its target" in text
    assert "dominated by cost term 'transition'" in text
    assert 'or use scaling="auto"' in text  # the raw convention: auto scaling is a fix


def test_a_scaled_term_that_misses_is_not_told_to_use_auto_scaling() -> None:
    pb, y = wipe_problem("auto")
    theta = {"transition": 1e4, "start": 1e-3, "path": 1.0, "end": 1e-3}
    notes = ikkt.optimize(pb, theta, y).notes
    missed = [n for n in notes if "ends far from its target" in n]
    assert missed and all(n.endswith("raise its weight") for n in missed), notes


def test_min_jerk_constants() -> None:
    u = np.linspace(0.0, 1.0, 200001)
    vel = 30 * u**2 * (1 - u) ** 2
    acc = 60 * u * (1 - u) * (1 - 2 * u)
    assert math.sqrt(np.trapezoid(vel**2, u)) == pytest.approx(scaling.MIN_JERK_RMS[1], rel=1e-8)
    assert math.sqrt(np.trapezoid(acc**2, u)) == pytest.approx(scaling.MIN_JERK_RMS[2], rel=1e-8)


def test_rules_per_feature_family() -> None:
    rob = ikkt.robots.panda()
    D = 2.0
    cases = [
        (FramePosition(rob, "panda_hand"), 0.01, True),
        (PlaneDistance(rob, "panda_hand", normal=[0, 0, 1]), 0.01, True),
        (FrameOrientation(rob, "panda_hand", target=np.eye(3)), 0.05, True),
        (
            FrameVectorAlignment(rob, "panda_hand", axis=[0, 0, 1], target=[0, 0, 1], scalar=True),
            1 - math.cos(0.05),
            True,
        ),  # fmt: skip
        (JointPosition(rob), 0.05, True),
        (JointVelocity(rob), math.sqrt(10 / 7) / D, False),
        (JointAcceleration(rob), math.sqrt(120 / 7) / D**2, False),
        (FrameLinearVelocity(rob, "panda_hand", order=2), 0.5 * math.sqrt(120 / 7) / D**2, False),
    ]
    for feature, want, target in cases:
        rule = scaling.typical_scale(feature, D, rob.home)
        assert rule.scale == pytest.approx(want, rel=1e-12), feature
        assert rule.target is target
    g = rob.inverse_dynamics(rob.home, np.zeros(7), np.zeros(7))
    torques = scaling.typical_scale(JointTorques(rob), D, rob.home)
    assert torques.scale == pytest.approx(np.linalg.norm(g)) and torques.scale > 1


def test_auto_normalises_by_scale_and_steps_and_none_is_raw() -> None:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=20, tau=0.1, scaling="auto")
    acc = pb.add_cost(JointAcceleration(rob), "all", param="acc", weight=2.0)
    reach = pb.add_cost(FramePosition(rob, "panda_hand", target=[0.4, 0, 0.4]), [19, 20])
    given = pb.add_cost(JointVelocity(rob), "all", param="vel", scale=0.5)
    raw = pb.add_cost(JointPosition(rob), "all", param="posture", scaling="none")
    s_acc = math.sqrt(120 / 7) / 2.0**2
    assert acc.scale == pytest.approx(s_acc)
    assert acc.effective_weight == pytest.approx(2.0 / (20 * s_acc**2))
    assert reach.effective_weight == pytest.approx(1.0 / (2 * 0.01**2))
    assert given.scale_given and given.effective_weight == pytest.approx(1 / (20 * 0.25))
    assert raw.scale is None and raw.effective_weight == 1.0
    A = pb.param_matrix().toarray()
    rows = np.cumsum([0] + [t.rows for t in pb.terms])
    assert np.allclose(A[rows[0] : rows[1], 0], acc.effective_weight)
    assert np.allclose(A[rows[3] : rows[4], 3], 1.0)
    with pytest.raises(ikkt.InvalidInputError, match="scaling must be 'auto' or 'none'"):
        ikkt.MotionProblem(rob, T=5, scaling="yes")  # type: ignore[arg-type]
    with pytest.raises(ikkt.InvalidInputError, match="scale must be > 0"):
        pb.add_cost(JointVelocity(rob), "all", scale=0.0)


def test_an_unreachable_target_is_not_told_to_raise_its_weight() -> None:
    """A target 3 m from a Panda: its term already carries nearly all of the cost, so more
    weight cannot help; the note says the target may be out of reach (it said "raise its
    weight" before)."""
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=20, tau=0.1, scaling="auto")
    pb.add_cost(JointAcceleration(rob), "all", param="transition")
    pb.add_cost(FramePosition(rob, "panda_hand_tcp", target="target"), "final", param="reach")
    pb.add_ineq(ikkt.features.JointLimits(rob), "all")
    sol = ikkt.optimize(pb, {"transition": 1.0, "reach": 1.0}, {"target": [3.0, 0.0, 0.5]})
    missed = [n for n in sol.notes if "'reach' ends far from its target" in n]
    assert missed and "out of reach" in missed[0] and "raise its weight" not in missed[0], sol.notes
    # a reachable target under a dominating smoothness cost still gets "raise its weight"
    sol = ikkt.optimize(pb, {"transition": 1e6, "reach": 1e-3}, {"target": [0.5, 0.2, 0.4]})
    missed = [n for n in sol.notes if "'reach' ends far from its target" in n]
    assert missed and missed[0].endswith("raise its weight"), sol.notes


def test_a_term_missed_inside_its_window_is_not_said_to_end_there() -> None:
    """The wipe's ``path`` (t = 24..60) weighted 1e-4 strays 5 cm at t = 46: the note said
    "ends far from its target" (the Z1 place task's ``down`` over t = 27..60 said so of its
    first step); a term's last step (a final target, a single step) still ends there."""
    pb, y = wipe_problem("auto")
    notes = ikkt.optimize(pb, {"transition": 1, "start": 1, "path": 1e-4, "end": 1}, y).notes
    (said,) = [n for n in notes if "'path'" in n]
    assert said.startswith("cost term 'path' is far from its target: residual "), said
    assert "at t=46 (of t=24..60)" in said, said
    pb, y = wipe_problem("none")
    raw = ikkt.optimize(pb, y=y).notes  # the final 'end': it ends there
    assert any(n.startswith("cost term 'end' ends far from its target") for n in raw), raw
