"""Held-out judgement of demonstrations on their own horizons: one problem per demonstration.

Demonstrations of one task at different durations each have their own problem (their ``T``:
``ikkt import --duration keep``, :func:`ikkt.learn_robust` with one problem per
demonstration). :func:`ikkt.cross_validate` and :func:`ikkt.evaluate_generalisation` take
such a list in place of one problem: each held-out scene is planned, predicted and judged on
its own problem, the learners get the training demonstrations' problems, and a learner that
plans on one horizon only fails by name, not on a silently wrong horizon.

Four optimal reaches of the Panda at T = 8, 10, 12 and 10 (τ = 0.1 s, the goal cost at the
last step): the robust and plain rows recover θ* (held-out distance ≈ 0 on exact data, of the
order of the noise at σ = 1e-4 rad), uniform and random θ are farther; two workers give the
report of one; one problem given as a list of the same one is the one-problem report.
"""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.demos import Demonstration, add_noise
from ikkt.errors import InvalidInputError
from ikkt.learning import dirichlet_thetas, kkt_learner, refine_learner, uniform_theta
from reach_cases import HAND, THETA, reach_problem

OPTS = ikkt.OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-10)
GOALS = {
    "a": (0.45, 0.10, 0.40),
    "b": (0.40, -0.15, 0.45),
    "c": (0.55, 0.05, 0.30),
    "d": (0.35, 0.20, 0.35),
}
#: each demonstration's horizon (two share one problem object)
HORIZONS = {"a": 8, "b": 10, "c": 12, "d": 10}


def solve(pb: ikkt.MotionProblem, theta, y) -> ikkt.Solution:
    return ikkt.optimize(pb, theta, y, options=OPTS)


@pytest.fixture(scope="module")
def problems() -> list[ikkt.MotionProblem]:
    built = {T: reach_problem(T) for T in sorted(set(HORIZONS.values()))}
    return [built[HORIZONS[name]] for name in GOALS]


@pytest.fixture(scope="module")
def demos(problems) -> list[Demonstration]:
    out = []
    for pb, (name, goal) in zip(problems, GOALS.items(), strict=True):
        y = {"goal": np.array(goal)}
        out.append(Demonstration.from_solution(pb, solve(pb, THETA, y), y, name=name))
    return out


def _kw(pb: ikkt.MotionProblem) -> dict:
    return {
        "frame": HAND,
        "learners": {"robust": ikkt.learning.robust_learner(), "plain": kkt_learner()},
        "thetas": {"uniform": uniform_theta(pb), "random": dirichlet_thetas(pb, 3, seed=1)},
        "solve": solve,
    }


def _rms(rep, method: str, key: str = "rms_joint") -> list[float]:
    return [r[key] for r in rep.rows if r["method"] == method]


@pytest.fixture(scope="module")
def exact(problems, demos):
    return ikkt.cross_validate(problems, demos, workers=1, **_kw(problems[0]))


def test_learned_theta_plans_each_scene_on_its_own_horizon(problems, demos, exact) -> None:
    assert [d.T for d in demos] == [8, 10, 12, 10]
    for method in ("robust", "plain"):
        assert all(r["status"] == "converged" for r in exact.rows if r["method"] == method)
        assert max(_rms(exact, method)) < 1e-5  # θ* recovered: the held-out motions
        for i, d in enumerate(demos):  # planned on the scene's own T
            assert exact.motions[f"{method}/{i}"][d.name].shape == (d.T, problems[0].n)
    uniform = _rms(exact, "uniform")
    assert min(uniform) > 1e-3  # a guess plans farther from every held-out scene
    random = [r["rms_joint"] for r in exact.rows if r["method"] == "random"]
    assert min(random) > 1e-3
    th = exact.thetas["plain/0"]
    assert th == pytest.approx(THETA, abs=1e-6)


def test_two_workers_give_the_report_of_one(problems, demos, exact) -> None:
    two = ikkt.cross_validate(problems, demos, workers=2, **_kw(problems[0]))
    assert two.rows == exact.rows and two.aggregate == exact.aggregate
    assert two.thetas == exact.thetas and two.failed == exact.failed
    for key, per in exact.motions.items():
        for scene, x in per.items():
            assert np.array_equal(two.motions[key][scene], x)


def test_noisy_recordings_are_judged_within_the_noise(problems, demos) -> None:
    noisy = add_noise(demos, 1e-4, rng=3)
    rep = ikkt.cross_validate(problems, noisy, workers=1, **_kw(problems[0]))
    robust, plain, uniform = (_rms(rep, m) for m in ("robust", "plain", "uniform"))
    # the held-out recordings' own noise (measured 0.92e-4–1.11e-4 rad), not a wrong horizon
    assert max(robust) < 2e-4
    assert min(uniform) > 10 * max(robust)  # a guess: 4.8e-3–1.3e-2 rad
    # plain inverse KKT is biased by the noise (1.6e-3–7.1e-3 rad) but closer than uniform θ
    assert all(p < u for p, u in zip(plain, uniform, strict=True))


def test_one_problem_as_a_list_is_the_one_problem_report(demos) -> None:
    pb = reach_problem(10)
    same = [d for d in demos if d.T == 10]
    kw = {"frame": HAND, "learners": {"plain": kkt_learner()}, "solve": solve}
    one = ikkt.cross_validate(pb, same, **kw)
    listed = ikkt.cross_validate([pb, pb], same, **kw)
    assert one.rows == listed.rows and one.thetas == listed.thetas


def test_learners_of_one_horizon_fail_by_name(problems, demos) -> None:
    def one_problem(problem, train):
        return ikkt.learn(problem, train)

    def attribute(problem, train):
        return {k: 1.0 for k in problem.parameters}

    rep = ikkt.cross_validate(
        problems,
        demos,
        frame=HAND,
        learners={"refine": refine_learner(), "learn": one_problem, "mine": attribute},
        thetas={"uniform": uniform_theta(problems[0])},
        solve=solve,
    )
    assert "refine_learner matches motions on one problem's horizon" in rep.failed["refine/0"]
    assert "learn needs a MotionProblem first, got list" in rep.failed["learn/0"]
    assert "learn_multi(problems, demos)" in rep.failed["learn/0"]  # its hint: the fix
    assert "one problem per training demonstration" in rep.failed["mine/0"]
    assert all(r["rms_joint"] is not None for r in rep.rows if r["method"] == "uniform")


def test_predictors_get_the_scenes_own_problem(problems, demos) -> None:
    seen = []

    def hold(problem, train, y):
        seen.append(problem.T)
        return np.tile(problem.x0, (problem.T, 1))

    order = [*problems[1:], problems[0]]  # train, then held-out
    rep = ikkt.evaluate_generalisation(
        order, demos[1:], demos[:1], frame=HAND, predictors={"hold": hold}
    )
    assert seen == [8] and rep.motions["hold"]["a"].shape == (8, problems[0].n)
    fold = ikkt.cross_validate(
        problems, demos, frame=HAND, learners={}, predictors={"hold": hold}, workers=1
    )
    assert seen[1:] == [8, 10, 12, 10]
    assert [r["scene"] for r in fold.rows] == list(GOALS)


def test_problems_must_be_one_per_demonstration(problems, demos) -> None:
    kw = {"frame": HAND, "thetas": {"uniform": uniform_theta(problems[0])}, "learners": {}}
    with pytest.raises(InvalidInputError, match="one problem per demonstration: 3 problems"):
        ikkt.cross_validate(problems[:3], demos, **kw)
    with pytest.raises(InvalidInputError, match=r"train, heldout.*3 problems for 4"):
        ikkt.evaluate_generalisation(problems[:3], demos[1:], demos[:1], **kw)
    with pytest.raises(ikkt.errors.DemonstrationError, match="T=8"):
        ikkt.cross_validate(problems[::-1], demos, **kw)  # the wrong horizon: refused
    with pytest.raises(InvalidInputError, match="got str"):
        ikkt.cross_validate("reach", demos, **kw)


@pytest.mark.parametrize("given", [None, "reach", 5])
def test_what_is_no_problem_is_named_by_every_function_that_takes_problems(
    problems, demos, given
) -> None:
    """One check for all: ``cross_validate``, ``evaluate_generalisation`` and
    ``learn_robust`` name themselves and what they got (``learn_robust(None, ...)`` raised a
    bare ``TypeError: 'NoneType' object is not iterable``)."""
    kw = {"frame": HAND, "thetas": {"uniform": uniform_theta(problems[0])}, "learners": {}}
    got = f"needs a MotionProblem, or one per demonstration, got {type(given).__name__}$"
    with pytest.raises(InvalidInputError, match="^cross_validate " + got):
        ikkt.cross_validate(given, demos, **kw)
    with pytest.raises(InvalidInputError, match=r"^evaluate_generalisation \(train, heldout\) "):
        ikkt.evaluate_generalisation(given, demos[1:], demos[:1], **kw)
    with pytest.raises(InvalidInputError, match="^learn_robust " + got):
        ikkt.learn_robust(given, demos)
