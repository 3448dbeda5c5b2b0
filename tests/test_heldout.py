"""Generalisation to held-out scenes (ikkt.evaluate_generalisation, ikkt.cross_validate)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.demos import Demonstration
from ikkt.errors import InvalidInputError, LearningError
from ikkt.features import FramePosition, JointAcceleration, JointLimits
from ikkt.files import write_json_atomic
from ikkt.learning import dirichlet_thetas, kkt_learner, uniform_theta
from reach_cases import GOALS as REACH_GOALS
from reach_cases import HAND, THETA, beyond_a_joint_limit, optimal_demos, reach_problem

T = 10
GOALS = {**REACH_GOALS, "d": (0.35, 0.20, 0.35)}
OPTS = ikkt.OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-10)


@pytest.fixture(scope="module")
def problem() -> ikkt.MotionProblem:
    return reach_problem(T)


def solve(pb: ikkt.MotionProblem, theta, y) -> ikkt.Solution:
    return ikkt.optimize(pb, theta, y, options=OPTS)


@pytest.fixture(scope="module")
def demos(problem) -> list[Demonstration]:
    return optimal_demos(problem, GOALS, solve)


def test_theta_star_reproduces_and_baselines_are_worse(problem, demos, tmp_path: Path) -> None:
    train, held = demos[:2], demos[2:]
    rep = ikkt.evaluate_generalisation(
        problem,
        train,
        held,
        frame=HAND,
        thetas={
            "theta_star": THETA,
            "uniform": uniform_theta(problem),
            "random": dirichlet_thetas(problem, 4, seed=1),
        },
        learners={"plain": kkt_learner()},
        solve=solve,
    )
    keys = {"method", "scene", "rms_joint", "rms_task", "success", "max_violation"}
    assert all(keys <= set(r) for r in rep.rows)
    by = {(r["method"], r["scene"]): r for r in rep.rows if "draw" not in r}
    for scene in ("c", "d"):
        assert by["theta_star", scene]["rms_joint"] < 1e-6
        assert by["plain", scene]["rms_joint"] < 1e-4  # learned from optimal demos
        assert by["uniform", scene]["rms_joint"] > 1e-3
        assert by["uniform", scene]["rms_task"] > 1e-4
    draws = [r for r in rep.rows if r["method"] == "random"]
    assert sorted({r["draw"] for r in draws}) == [0, 1, 2, 3] and len(draws) == 8
    agg = rep.aggregate
    assert list(agg) == ["plain", "theta_star", "uniform", "random"]
    assert agg["theta_star"]["success_count"] == 2 and agg["theta_star"]["scenes"] == 2
    r = agg["random"]
    assert r["draws"] == 4
    assert r["best"]["rms_task_mean"] <= r["median"]["rms_task_mean"]
    assert set(r["scene_success_rate"]) == {"c", "d"}
    assert rep.fits["plain"]["objective"] < 1e-12
    assert "plain" in rep.summary() and "random median" in rep.summary()
    path = write_json_atomic(tmp_path / "h.json", rep.to_json())
    assert json.loads(path.read_text())["heldout"][0]["method"] == "plain"


def test_failed_learner_and_predictor_violations(problem, demos) -> None:
    def broken(pb, train):
        raise LearningError("no information")

    def off_limits(pb, train, y):
        return np.tile(pb.robot.upper + 0.1, (pb.T, 1))  # every joint past its limit

    rep = ikkt.evaluate_generalisation(
        problem,
        demos[:2],
        demos[2:],
        frame=HAND,
        learners={"broken": broken},
        predictors={"promp": off_limits},
        solve=solve,
    )
    failed = [r for r in rep.rows if r["method"] == "broken"]
    assert len(failed) == 2 and all(r["rms_joint"] is None and not r["success"] for r in failed)
    assert "no information" in failed[0]["status"]
    pred = [r for r in rep.rows if r["method"] == "promp"]
    assert all(r["converged"] is None for r in pred)
    assert all(r["max_violation"] >= 0.1 - 1e-9 and not r["success"] for r in pred)
    assert rep.aggregate["broken"]["rms_joint_mean"] is None


def test_the_cache_plans_each_theta_and_scene_once(problem, demos) -> None:
    calls = []

    def counting(pb, theta, y):
        calls.append(1)
        return solve(pb, theta, y)

    cache: dict = {}
    for _ in range(2):
        ikkt.evaluate_generalisation(
            problem,
            demos[:2],
            demos[2:],
            frame=HAND,
            thetas={"theta_star": THETA, "again": dict(THETA)},
            solve=counting,
            cache=cache,
        )
    assert len(calls) == 2  # two scenes, one θ


def test_cross_validation_leaves_each_scene_out(problem, demos) -> None:
    rep = ikkt.cross_validate(
        problem, demos, frame=HAND, learners={"plain": kkt_learner()}, solve=solve
    )
    assert [r["fold"] for r in rep.rows] == [0, 1, 2, 3]
    assert [r["scene"] for r in rep.rows] == list(GOALS)
    assert rep.aggregate["plain"]["rms_joint_max"] < 1e-4
    assert set(rep.thetas) == {f"plain/{i}" for i in range(4)}
    with pytest.raises(InvalidInputError, match="at least two"):
        ikkt.cross_validate(problem, demos[:1], frame=HAND, learners={})


def test_heldout_scenes_need_distinct_names(problem, demos) -> None:
    with pytest.raises(InvalidInputError, match="distinct names"):
        ikkt.evaluate_generalisation(problem, demos, [demos[0], demos[0]], frame=HAND)
    with pytest.raises(InvalidInputError, match="distinct names"):
        ikkt.evaluate_generalisation(problem, demos, [], frame=HAND)


def test_a_theta_vector_plans_as_the_same_theta_by_name(problem, demos) -> None:
    """A fixed θ may be ``(p,)`` numbers in ``problem.parameters`` order, as ``optimize``
    takes it (it ended in AttributeError: 'float' object has no attribute 'get'); draws too."""
    vec = [THETA[k] for k in problem.parameters]
    common = {"frame": HAND, "solve": solve}
    by_name = ikkt.evaluate_generalisation(problem, [], demos[2:3], thetas={"s": THETA}, **common)
    as_vec = ikkt.evaluate_generalisation(
        problem, [], demos[2:3], thetas={"s": vec, "d": [vec, np.array(vec)]}, **common
    )
    assert as_vec.thetas["s"] == by_name.thetas["s"] == as_vec.thetas["d/1"]
    assert as_vec.rows[0]["rms_joint"] == by_name.rows[0]["rms_joint"] < 1e-6
    assert [r.get("draw") for r in as_vec.rows] == [None, 0, 1]


def test_heldout_demonstrations_in_another_joint_order_are_compared_joint_by_joint(
    problem, demos
) -> None:
    """A held-out demonstration with its columns in another joint order (``joint_names``) is
    checked as learn checks it and compared in the robot's order."""
    d = demos[2]
    names = list(problem.robot.joint_names)
    swapped = d.copy(  # the prefix in the same order (it is the scene's start)
        x=d.x[:, ::-1], prefix=d.prefix[:, ::-1], joint_names=tuple(names[::-1])
    )
    rep = ikkt.evaluate_generalisation(
        problem, [], [swapped], frame=HAND, thetas={"s": THETA}, solve=solve
    )
    assert rep.rows[0]["rms_joint"] < 1e-6


def test_a_saved_model_plans_what_the_evaluation_judged(basic, tmp_path: Path) -> None:
    """A cost the final-position equality holds (``bogus``: θ = 0, inert) and noisy training
    demonstrations: the model each learner saves re-plans the held-out scene exactly as the
    held-out report did (it planned with θ = 0 for ``bogus`` while the report judged the mean
    weight, and the robust learner had no model at all)."""
    pb, _, demos, _ = basic
    train = ikkt.add_noise(demos[:3], 1e-4, np.random.default_rng(0))
    held = demos[3:]
    fits: dict[str, object] = {}

    def keep(name: str, learner):  # the learner's result, for its model
        return lambda p, d: fits.setdefault(name, learner(p, d))

    learners = {
        "robust": keep("robust", ikkt.learning.robust_learner()),
        "plain": keep("plain", kkt_learner(ikkt.LearnOptions(constraint_violations="report"))),
    }
    rep = ikkt.evaluate_generalisation(pb, train, held, frame="panda_hand_tcp", learners=learners)
    for name, fit in fits.items():
        assert fit.theta["bogus"] == 0.0  # type: ignore[attr-defined]
        path = fit.model(name).save(tmp_path / f"{name}.json")  # type: ignore[attr-defined]
        model = ikkt.LearnedModel.load(path)
        theta = model.theta_for(pb)
        assert theta["bogus"] > 0 and theta == fit.planning_theta()  # type: ignore[attr-defined]
        sol = ikkt.optimize(pb, theta, held[0].y)
        np.testing.assert_array_equal(sol.x, rep.motions[name][held[0].name])


def _xarm_reach() -> ikkt.MotionProblem:
    """The audit's case: an xArm7 reaching past a sphere, with a cost on the final position
    that the ``reach`` equality holds (``final_pos``: inert)."""
    from ikkt.features import JointVelocity, SphereDistance

    uri = "package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf"
    rob = ikkt.Robot.from_urdf(uri, home=[0, -0.5, 0, 1.0, 0, 1.5, 0])
    pb = ikkt.MotionProblem(rob, T=40, tau=0.05, order=2, scaling="auto")
    pb.add_cost(JointAcceleration(rob), "all", param="transition")
    pb.add_cost(JointVelocity(rob), "all", param="velocity")
    pb.add_cost(FramePosition(rob, "link_eef", target="via"), 20, param="via")
    pb.add_eq(FramePosition(rob, "link_eef", target="target"), "final", name="reach")
    sphere = SphereDistance(rob, ("link_eef", 0.05), center="obstacle", radius_b=0.08)
    pb.add_ineq(sphere, "all", name="obstacle")
    pb.add_ineq(JointLimits(rob), "all")
    pb.add_cost(FramePosition(rob, "link_eef", target="target"), "final", param="final_pos")
    return pb


def _xarm_scene(i: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(100 + i)
    return {
        "target": np.array([0.45, 0.25, 0.25]) + rng.uniform(-0.08, 0.08, 3),
        "via": np.array([0.35, 0.0, 0.45]) + rng.uniform(-0.08, 0.08, 3),
        "obstacle": np.array([0.40, 0.10, 0.30]) + rng.uniform(-0.03, 0.03, 3),
    }


def test_the_robust_model_plans_the_local_minimum_the_evaluation_judged(tmp_path: Path) -> None:
    """Planned with θ as learned (``final_pos`` = 0) the held-out scene ends in another local
    minimum, 0.1 rad from its demonstration (cost 1.31 against 1.04), while the report
    measured 3e-6 rad: the saved model must plan the report's motion."""
    pb = _xarm_reach()
    theta = {"transition": 1.0, "velocity": 0.5, "via": 2.0, "final_pos": 1.0}

    def demo(i: int) -> Demonstration:
        y = _xarm_scene(i)
        return Demonstration.from_solution(pb, ikkt.optimize(pb, theta, y), y, name=f"s{i}")

    train = ikkt.add_noise([demo(i) for i in range(5)], 1e-4, 0)
    held = demo(5)
    fits: list[ikkt.RobustResult] = []

    def robust(p: ikkt.MotionProblem, d: list[Demonstration]) -> ikkt.RobustResult:
        fits.append(ikkt.learn_robust(p, d))
        return fits[-1]

    rep = ikkt.evaluate_generalisation(
        pb, train, [held], frame="link_eef", learners={"robust": robust}
    )
    assert rep.aggregate["robust"]["rms_joint_max"] < 1e-4
    path = fits[0].model("xarm").save(tmp_path / "xarm.json")
    model = ikkt.LearnedModel.load(path)
    assert model.theta["final_pos"] == 0.0 and model.inert == ("final_pos",)
    sol = ikkt.optimize(pb, model.theta_for(pb), held.y)
    np.testing.assert_array_equal(sol.x, rep.motions["robust"][held.name])
    as_learned = ikkt.optimize(pb, model.theta, held.y)  # what a model planned before
    assert np.sqrt(np.mean((as_learned.x - held.x) ** 2)) > 1e-2


def _started(problem: ikkt.MotionProblem, x0: np.ndarray) -> ikkt.MotionProblem:
    pb = copy.copy(problem)
    pb.set_prefix(x0=x0)
    return pb


@pytest.fixture(scope="module")
def own_starts(problem) -> list[Demonstration]:
    """The scenes of ``demos``, each demonstrated from its own start (a scene's ``x0``)."""
    out = []
    for i, (name, goal) in enumerate(GOALS.items()):
        y = {"goal": np.array(goal)}
        pb = _started(problem, problem.robot.home + 0.15 * (i + 1) * np.sign(np.sin(i + 1.0)))
        out.append(Demonstration.from_solution(pb, solve(pb, THETA, y), y, name=name))
    return out


def test_each_heldout_scene_is_planned_from_its_own_start(problem, own_starts) -> None:
    """θ* re-plans held-out scenes demonstrated from their own starts exactly (planned from the
    task's x0 instead, the audit's report said 42.7 mm where the scene's start gives 0.29)."""
    seen = []

    def recording(pb, theta, y):
        seen.append(pb.x0.copy())
        return solve(pb, theta, y)

    rep = ikkt.evaluate_generalisation(
        problem, [], own_starts, frame=HAND, thetas={"s": THETA}, solve=recording
    )
    assert all(r["rms_joint"] < 1e-6 and r["rms_task"] < 1e-6 for r in rep.rows)
    for x0, d in zip(seen, own_starts, strict=True):
        np.testing.assert_array_equal(x0, d.prefix[-1])
    cv = ikkt.cross_validate(problem, own_starts, frame=HAND, learners={}, thetas={"s": THETA})
    assert max(r["rms_joint"] for r in cv.rows) < 1e-6


@pytest.mark.parametrize(
    ("bad", "why"),
    [
        ({"transiton": 0.2, "goal": 0.5, "posture": 0.3}, "transiton"),
        ({"goal": 1.0}, "transition"),
        ({"transition": -1.0, "goal": 0.5, "posture": 0.3}, "transition"),
        ({"transition": float("nan"), "goal": 0.5, "posture": 0.3}, "transition"),
    ],
)
def test_a_learners_bad_theta_is_that_methods_failure(problem, demos, bad, why) -> None:
    """A learner's θ is checked as fixed θ are (a misspelt key was planned with weight 0, a
    negative or NaN θ aborted the whole evaluation without naming the method)."""
    rep = ikkt.evaluate_generalisation(
        problem,
        demos[:2],
        demos[2:],
        frame=HAND,
        learners={"mine": lambda pb, train: bad},
        thetas={"s": THETA},
        solve=solve,
    )
    mine = [r for r in rep.rows if r["method"] == "mine"]
    assert len(mine) == 2 and all(r["rms_task"] is None for r in mine)
    assert "learners['mine']" in mine[0]["status"] and why in mine[0]["status"]
    assert "mine" not in rep.thetas and "learners['mine']" in rep.fits["mine"]["error"]
    assert rep.aggregate["mine"]["failed"] == 2 and rep.aggregate["s"]["failed"] == 0


def test_user_code_failing_is_reported_per_method(problem, demos) -> None:
    """A learner or predictor raising a non-ikkt error, or a predictor returning a wrong shape
    or NaN, is that method's failure, named (it aborted the evaluation)."""

    def singular(pb, train, y):
        raise np.linalg.LinAlgError("singular matrix")

    def crash(pb, train):
        raise ZeroDivisionError("oops")

    rep = ikkt.evaluate_generalisation(
        problem,
        demos[:2],
        demos[2:3],
        frame=HAND,
        learners={"crash": crash},
        predictors={
            "boom": singular,
            "short": lambda pb, train, y: np.zeros((3, pb.n)),
            "nan": lambda pb, train, y: np.full((pb.T, pb.n), np.nan),
            "ok": lambda pb, train, y: np.tile(pb.x0, (pb.T, 1)),
        },
        solve=solve,
    )
    status = {r["method"]: r["status"] for r in rep.rows}
    assert "ZeroDivisionError: oops" in status["crash"]
    assert "LinAlgError: singular matrix" in status["boom"]
    assert "predictors['short']" in status["short"] and "shape (3, 7)" in status["short"]
    assert "predictors['nan']" in status["nan"] and "NaN" in status["nan"]
    assert rep.aggregate["ok"]["failed"] == 0 and rep.aggregate["boom"]["failed"] == 1


def test_cross_validation_checks_every_demonstration_first(problem, demos) -> None:
    """A demonstration of another duration is refused up front, named (it failed every fold
    that trained on it, then raised on its own fold)."""
    calls = []

    def counting(pb, train):
        calls.append(1)
        return THETA

    long = demos[0].copy(x=np.vstack([demos[0].x, demos[0].x[-2:]]), name="long")
    with pytest.raises(ikkt.DemonstrationError, match=r"cross_validate.*long.*T=12"):
        ikkt.cross_validate(problem, demos[1:] + [long], frame=HAND, learners={"c": counting})
    assert not calls


def test_cross_validation_counts_the_folds_a_learner_failed(problem, demos) -> None:
    """A learner failing in some folds: its aggregate says how many (the table said 'scenes 4'
    with a mean over the folds that ran)."""
    calls = []

    def flaky(pb, train):
        calls.append(1)
        if len(calls) % 2 == 0:
            raise RuntimeError("simulated failure")
        return THETA

    rep = ikkt.cross_validate(problem, demos, frame=HAND, learners={"flaky": flaky}, solve=solve)
    agg = rep.aggregate["flaky"]
    assert agg["scenes"] == 4 and agg["failed"] == 2 and agg["success_count"] == 2
    assert "RuntimeError: simulated failure" in rep.rows[1]["status"]
    assert rep.summary().splitlines()[2].split()[:3] == ["flaky", "4", "2"]


def test_cross_validation_warns_once_per_violated_term_not_per_fold(problem, demos, caplog):
    """Two demonstrations beyond a joint limit, learned anyway: one line for the term over
    the folds (it was a line per fold and training demonstration: 6 here, 11 in a user's
    audit, their sizes differing in the third digit)."""
    opts = ikkt.LearnOptions(constraint_violations="report")
    with caplog.at_level("WARNING"):
        ikkt.cross_validate(
            problem, beyond_a_joint_limit(problem, demos), frame=HAND,
            learners={"k": kkt_learner(opts)}, solve=solve,
        )  # fmt: skip
    lines = [r.getMessage() for r in caplog.records if "violate" in r.getMessage()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("in 4 of 4 folds, 2 training demonstrations violate")
    assert (
        "term 'joint_limits' (ineq) by 0.01–0.012; demonstration 'b', demonstration 'a';"
        in (lines[0])
    )


def test_a_failed_learner_says_why_where_its_theta_would_be(problem, demos) -> None:
    """``report.thetas`` has no θ for a learner that failed (a loop over the methods met a
    KeyError): ``report.failed`` and ``report.theta(name)`` say why; the JSON has both."""

    def broken(pb, train):
        raise RuntimeError("no luck")

    rep = ikkt.cross_validate(
        problem, demos[:2], frame=HAND, learners={"broken": broken, "ok": lambda pb, t: THETA},
        solve=solve,
    )  # fmt: skip
    assert "broken/0" not in rep.thetas and set(rep.failed) == {"broken/0", "broken/1"}
    assert rep.failed["broken/1"] == "learning failed: RuntimeError: no luck"
    with pytest.raises(LearningError, match=r"broken/0 has no θ: learning failed: .*no luck"):
        rep.theta("broken/0")
    assert rep.theta("ok/1") == rep.thetas["ok/1"]
    with pytest.raises(InvalidInputError, match=r"'nope' is not in the report.*ok/0, ok/1"):
        rep.theta("nope")
    assert json.loads(json.dumps(rep.to_json()))["failed"] == rep.failed
    # the planned motions per fold, for plots and plans files (keyed as thetas)
    assert set(rep.motions) == {"ok/0", "ok/1"} and set(rep.motions["ok/1"]) == {"b"}


def test_the_cross_validation_and_the_report_are_still_importable_from_heldout() -> None:
    """``cross_validate`` lives in ``learning.crossval``, ``HeldoutReport`` in
    ``learning.heldout_report``; the old paths (scripts, docs) give the same objects."""
    from ikkt.learning import crossval, heldout, heldout_report

    assert heldout.cross_validate is crossval.cross_validate is ikkt.cross_validate
    assert heldout.HeldoutReport is heldout_report.HeldoutReport is ikkt.learning.HeldoutReport
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        heldout.nope  # noqa: B018


def test_cross_validation_says_a_learner_failure_once_per_cause_not_per_fold(
    problem, demos, caplog
) -> None:
    """A learner failing in several folds: one warning per learner and cause over the folds,
    with the fold count and the left-out demonstrations (it was a line per fold, the same
    cause repeated; the table's ``failed`` column and ``report.failed`` carry it per fold)."""
    calls: list[int] = []

    def flaky(pb, train):
        calls.append(1)
        if len(calls) == 4:
            raise ValueError("another cause")
        if len(calls) % 2 == 0:
            raise RuntimeError("simulated failure")
        return THETA

    def broken(pb, train):
        raise RuntimeError("no luck")

    with caplog.at_level("WARNING"):
        rep = ikkt.cross_validate(
            problem, demos, frame=HAND, learners={"flaky": flaky, "broken": broken}, solve=solve
        )
    lines = [r.getMessage() for r in caplog.records if "failed" in r.getMessage()]
    assert lines == [  # in order of first appearance
        "learner broken failed in 4 of 4 folds (left out: a, b, c, d): RuntimeError: no luck",
        "learner flaky failed in 1 of 4 folds (left out: b): RuntimeError: simulated failure",
        "learner flaky failed in 1 of 4 folds (left out: d): ValueError: another cause",
    ], lines
    assert set(rep.failed) == {"flaky/1", "flaky/3", *(f"broken/{i}" for i in range(4))}
    assert rep.failed["flaky/3"] == "learning failed: ValueError: another cause"
    # one evaluation on its own still says it where it happens
    caplog.clear()
    with caplog.at_level("WARNING"):
        ikkt.evaluate_generalisation(
            problem, demos[:2], demos[2:], frame=HAND, learners={"broken": broken}, solve=solve
        )
    said = [r.getMessage() for r in caplog.records]
    assert said == ["learner broken failed: RuntimeError: no luck"], said
