"""The motions of the random θ draws that the table shows (its median and best draw) are kept
in ``HeldoutReport.draw_motions``: the plans file of ``ikkt evaluate --plans`` and the figures
took them by re-running ``evaluate_generalisation`` per draw and fold. ``motions`` is as it was
(the figures draw every key of it)."""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.demos import Demonstration
from ikkt.learning import dirichlet_thetas, uniform_theta
from ikkt.learning.heldout import chosen_motions, draw_motions_collected
from ikkt.learning.heldout_stats import chosen_draws
from reach_cases import HAND, optimal_demos, reach_problem


@pytest.fixture(scope="module")
def problem() -> ikkt.MotionProblem:
    return reach_problem(limits=False)


@pytest.fixture(scope="module")
def demos(problem) -> list[Demonstration]:
    return optimal_demos(problem)


def _replanned(problem, demo, theta) -> np.ndarray:
    """What the plans file did per draw and fold before: plan the draw's θ again."""
    rep = ikkt.evaluate_generalisation(problem, [], [demo], frame=HAND, thetas={"x": theta})
    return rep.motions["x"][demo.name]


def test_chosen_draws_are_the_tables_median_and_best() -> None:
    agg = {"random": {"draws": 3, "median": {"draw": 2}, "best": {"draw": 0}}, "uniform": {}}
    assert chosen_draws(agg, "random") == {"median": 2, "best": 0}
    assert chosen_draws(agg, "uniform") == {} and chosen_draws(agg, "nope") == {}
    drawn = {f"random/{j}": {"a": np.zeros(1)} for j in range(3)}
    assert set(chosen_motions(drawn, agg)) == {"random/0", "random/2"}


def test_an_evaluation_keeps_the_median_and_best_draws_motions(problem, demos) -> None:
    thetas = {"uniform": uniform_theta(problem), "random": dirichlet_thetas(problem, 4, seed=3)}
    with draw_motions_collected() as every:
        rep = ikkt.evaluate_generalisation(problem, demos[:1], demos[1:], frame=HAND, thetas=thetas)
    chosen = chosen_draws(rep.aggregate, "random")
    assert set(rep.draw_motions) == {f"random/{j}" for j in chosen.values()}
    assert set(every) == {f"random/{j}" for j in range(4)}  # inside the scope: every draw's
    assert set(rep.motions) == {"uniform"}  # no draw among the figures' keys
    for j in chosen.values():
        for d in demos[1:]:
            x = rep.draw_motions[f"random/{j}"][d.name]
            assert x is every[f"random/{j}"][d.name]
            np.testing.assert_array_equal(x, _replanned(problem, d, thetas["random"][j]))


def test_cross_validation_keeps_the_draws_chosen_over_all_folds(problem, demos) -> None:
    thetas = {"random": dirichlet_thetas(problem, 5, seed=1)}
    rep = ikkt.cross_validate(problem, demos, frame=HAND, learners={}, thetas=thetas)
    chosen = set(chosen_draws(rep.aggregate, "random").values())
    want = {f"random/{j}/{i}" for j in chosen for i in range(len(demos))}
    assert set(rep.draw_motions) == want and rep.motions == {}
    for j in chosen:
        for i, d in enumerate(demos):
            x = rep.draw_motions[f"random/{j}/{i}"][d.name]
            np.testing.assert_array_equal(x, _replanned(problem, d, rep.thetas[f"random/{j}/{i}"]))
