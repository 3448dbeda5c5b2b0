"""The Cramér–Rao bound: no finite bound without information, and proportional to σ.

Two parameters weighting one feature: only their sum moves an optimal motion, so their
difference is not determined at all. A pseudo-inverse of the tangent Fisher matrix dropped
that direction silently and reported both at ±1.3e-7 (robust learning printed
``transition = 0.000492 ± 1.3e-07`` where the truth was 0.000246 and 0.000246); the bound
of the parameters outside that direction is the one of the problem with the two merged.
"""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.features import FramePosition, JointAcceleration

SCENES = [
    {"target": [0.45, 0.35, 0.25], "via": [0.50, 0.10, 0.50]},
    {"target": [0.40, -0.30, 0.35], "via": [0.45, -0.10, 0.55]},
]


def _problem(split: bool) -> ikkt.MotionProblem:
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=10, tau=0.2)
    pb.add_cost(JointAcceleration(robot), "all", param="a")
    if split:
        pb.add_cost(JointAcceleration(robot), "all", param="b")  # the same feature again
    pb.add_cost(FramePosition(robot, "panda_hand_tcp", target="via"), 5, param="via")
    pb.add_eq(FramePosition(robot, "panda_hand_tcp", target="target"), "final", name="reach")
    return pb


@pytest.fixture(scope="module")
def demos() -> list[ikkt.Demonstration]:
    pb = _problem(split=False)
    out = []
    for i, y in enumerate(SCENES):
        sol = ikkt.optimize(pb, {"a": 2.0, "via": 500.0}, y=y)
        assert sol.converged, sol.reason
        out.append(ikkt.Demonstration.from_solution(pb, sol, y, name=f"d{i}"))
    return out


def test_two_parameters_on_one_feature_have_no_finite_bound(demos) -> None:
    split = ikkt.cramer_rao(_problem(True), demos, {"a": 1.0, "b": 1.0, "via": 500.0}, 1e-4)
    merged = ikkt.cramer_rao(_problem(False), demos, {"a": 2.0, "via": 500.0}, 1e-4)
    assert np.isinf(split.std["a"]) and np.isinf(split.std["b"])
    assert np.isinf(split.rms)
    cov = np.asarray(split.covariance)
    assert np.isinf(cov[0]).all() and np.isinf(cov[:, 1]).all()
    # via/(a + b + via) depends on a + b only: its bound is the merged problem's
    assert np.isfinite(split.std["via"]) and split.std["via"] > 0
    assert split.std["via"] == pytest.approx(merged.std["via"], rel=1e-6)
    assert cov[2, 2] == pytest.approx(merged.std["via"] ** 2, rel=1e-6)


def test_robust_learning_does_not_report_an_undetermined_parameter_as_learned(demos) -> None:
    noisy = ikkt.add_noise(demos, 1e-4, np.random.default_rng(0))
    res = ikkt.learn_robust(_problem(True), noisy)
    assert np.isinf(res.std["a"]) and np.isinf(res.std["b"])
    assert np.isfinite(res.std["via"])
    text = res.summary()
    line_a = next(ln for ln in text.splitlines() if ln.strip().startswith("a ="))
    assert "±" not in line_a and "NOT identifiable" in line_a
    assert res.theta["a"] + res.theta["b"] == pytest.approx(2 / 502, rel=1e-2)


def test_the_bound_is_proportional_to_sigma() -> None:
    """The benchmark evaluates the bound at σ = 1 and scales it: the noise level must not pick
    the inequality rows (10σ of candidates at σ = 1 rad made table-press's bound 1.9 % larger
    than at σ = 1e-4, where it equals finite differences of the forward solver)."""
    from ikkt.bench import learn as bench_learn
    from ikkt.bench.robust import EXACT

    pb = bench_learn.bench_problem(20)
    demos, _ = bench_learn.generate(pb, bench_learn.environments(8, seed=1), options=EXACT)
    one = ikkt.cramer_rao(pb, demos, bench_learn.THETA_STAR, 1.0)
    small = ikkt.cramer_rao(pb, demos, bench_learn.THETA_STAR, 1e-4)
    assert small.rms / 1e-4 == pytest.approx(one.rms, rel=1e-9)
