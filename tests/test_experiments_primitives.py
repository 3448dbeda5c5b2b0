"""ProMP / DMP baselines (ikkt.experiments.primitives) and the shared held-out table."""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.demos import Demonstration
from ikkt.errors import IkktError, LearningError
from ikkt.experiments import heldout_tables, primitives
from ikkt.features import FrameOrientation, FramePosition, JointAcceleration, JointLimits
from ikkt.learning import kkt_learner

HAND = "panda_hand_tcp"
T = 12
THETA = {"transition": 0.4, "goal": 0.4, "rot": 0.2}
GOALS = {"a": (0.45, 0.10, 0.35), "b": (0.40, -0.15, 0.40), "c": (0.50, 0.0, 0.30)}
OPTS = ikkt.OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-9)
DOWN = np.diag([1.0, -1.0, -1.0])  # tool z pointing down


@pytest.fixture(scope="module")
def problem() -> ikkt.MotionProblem:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=T, tau=0.1, order=2, name="reach")
    pb.add_cost(JointAcceleration(rob), "all", param="transition", weight=1e-2)
    pb.add_cost(FramePosition(rob, HAND, target="goal"), T, param="goal", weight=1e3)
    pb.add_cost(FrameOrientation(rob, HAND, target="down"), T, param="rot", weight=10.0)
    pb.add_ineq(JointLimits(rob), "all")
    return pb


def scene(goal) -> dict[str, np.ndarray]:
    return {"goal": np.array(goal), "down": DOWN}


def solve(pb, theta, y) -> ikkt.Solution:
    return ikkt.optimize(pb, theta, y, options=OPTS)


@pytest.fixture(scope="module")
def demos(problem) -> list[Demonstration]:
    return [
        Demonstration.from_solution(problem, solve(problem, THETA, scene(g)), scene(g), name=n)
        for n, g in GOALS.items()
    ]


def keyframes(pb, y):
    return [(pb.T, y["goal"], y["down"])]


def setup() -> heldout_tables.HeldoutSetup:
    return heldout_tables.HeldoutSetup(
        frame=HAND,
        solve=solve,
        success=lambda pb, x, y, sol: bool(pb.evaluate(x, y).max_violation() <= 1e-4),
        keyframes=keyframes,
    )


def test_primitives_reach_the_conditioned_goal(problem, demos) -> None:
    pytest.importorskip("movement_primitives")
    pytest.importorskip("pytransform3d")
    assert primitives.unavailable() is None
    held = demos[2]
    for make in (primitives.promp_predictor, primitives.dmp_predictor):
        x = make(HAND, keyframes)(problem, demos[:2], held.y)
        assert x.shape == (T, problem.n)
        p, R = problem.robot.frame_pose(x[-1], HAND)
        assert np.linalg.norm(p - held.y["goal"]) < 5e-3, make.__name__
        assert np.linalg.norm(R - DOWN) < 2e-2, make.__name__


def test_heldout_table_has_every_method(problem, demos) -> None:
    pytest.importorskip("movement_primitives")
    pytest.importorskip("pytransform3d")
    kkt = kkt_learner()
    rep = heldout_tables.heldout_table(
        problem,
        demos[:2],
        demos[2:],
        setup(),
        {"learned": kkt, "plain": kkt, "refine": kkt},
        theta_star=THETA,
        draws=2,
    )
    heldout_tables.check_rows(rep.rows)
    assert list(rep.aggregate) == [
        "learned",
        "plain",
        "refine",
        "robust",
        "theta_star",
        "uniform",
        "random",
        "promp",
        "dmp",
    ]
    assert rep.aggregate["robust"]["stand_in"] == heldout_tables.STAND_IN
    robust = [r for r in rep.rows if r["method"] == "robust"]
    assert robust and all(r["stand_in"] == heldout_tables.STAND_IN for r in robust)
    for m in ("promp", "dmp"):
        (row,) = [r for r in rep.rows if r["method"] == m]
        assert row["converged"] is None and row["max_violation"] >= 0.0
    text = heldout_tables.format_table(heldout_tables.table_json(rep))
    assert "promp" in text and "stand-in" in text


def test_missing_package_is_a_named_skip(problem, demos, monkeypatch) -> None:
    monkeypatch.setattr(
        primitives.importlib.util,
        "find_spec",
        lambda name, *a: None if name == "movement_primitives" else object(),
    )
    why = primitives.unavailable()
    assert why is not None and "movement_primitives" in why and "baselines" in why
    with pytest.raises(IkktError, match="pip install"):
        primitives.promp_predictor(HAND, keyframes)
    rep = heldout_tables.heldout_table(
        problem, demos[:2], demos[2:], setup(), {"plain": kkt_learner()}, draws=0
    )
    assert "promp" not in rep.aggregate and "dmp" not in rep.aggregate
    assert rep.fits["promp"]["skipped"] == why
    text = heldout_tables.format_table(heldout_tables.table_json(rep))
    assert "promp: skipped" in text and "dmp: skipped" in text


def test_a_failing_learner_is_named_in_the_table(problem, demos) -> None:
    def failing(pb, train):
        raise LearningError("no optimal motion near the demonstrations")

    rep = heldout_tables.heldout_table(
        problem, demos[:2], demos[2:], setup(), {"plain": kkt_learner(), "bad": failing}, draws=0
    )
    rows = [r for r in rep.rows if r["method"] == "bad"]
    assert rows and not any(r["success"] for r in rows)
    text = heldout_tables.format_table(heldout_tables.table_json(rep))
    assert "bad: learning failed (no optimal motion near the demonstrations)" in text


def test_task_keyframes_are_the_tools_targets_at_the_ends_of_their_runs(problem) -> None:
    """A pose target (position and rotation at the same step) gives a 6-D keyframe; an
    equality over a run of steps gives its first and last; a position with an offset, on
    another frame, or with a constant target is not the scene's keyframe."""
    y = {**scene(GOALS["a"]), "via": np.array([0.4, 0.0, 0.5])}
    ((t, p, R),) = primitives.task_keyframes(problem, HAND)(problem, y)  # type: ignore[misc]
    assert t == T and np.array_equal(p, y["goal"]) and np.array_equal(R, DOWN)
    rob = problem.robot
    pb = ikkt.MotionProblem(rob, T=T, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(rob), "all", param="transition")
    pb.add_eq(FramePosition(rob, HAND, target="via"), [4, 5, 6, 9])
    pb.add_cost(FramePosition(rob, HAND, target="goal", offset=[0, 0, 0.1]), T, param="o")
    pb.add_cost(FramePosition(rob, "panda_link5", target="goal"), T, param="other")
    pb.add_cost(FramePosition(rob, HAND, target=[0.3, 0.0, 0.3]), T, param="fixed")
    pb.add_cost(FrameOrientation(rob, HAND, target=DOWN), [4, 5], param="rot")
    kfs = primitives.task_keyframes(pb, HAND)(pb, y)  # type: ignore[misc]
    assert [(t, R is not None) for t, _, R in kfs] == [(4, True), (6, False), (9, False)]
    assert all(np.array_equal(p, y["via"]) for _, p, _ in kfs)
    assert primitives.task_keyframes(pb, "panda_link3") is None
