"""Robust inverse KKT with one problem per demonstration (learn_robust(problems, demos))."""

from __future__ import annotations

import numpy as np
import pytest

from ikkt.demos import Demonstration, add_noise
from ikkt.errors import InvalidInputError
from ikkt.experiments import box_slide as bs
from ikkt.experiments import keytimes as ek
from ikkt.features import JointAcceleration
from ikkt.learning import (
    KeyTimeOptions,
    RobustOptions,
    cramer_rao,
    learn_multi,
    learn_robust,
    max_relative_error,
    robust_learner,
    scan_key_times,
)
from ikkt.robots import panda

T = 20
CONTACTS = (8, 12)  # two contact steps at T = 20 (the problem's default C is 10)
IDENT = [k for k in bs.PARAMETERS if k != "pos C"]  # pos C: fixed by the touch equality


@pytest.fixture(scope="module")
def two_c() -> tuple[list, list[Demonstration]]:
    """Box slide at T = 20: two demonstrations per contact step, each with its own problem."""
    robot = panda()
    contacts = [c for c in CONTACTS for _ in range(2)]
    demos = ek.box_slide_demos(contacts, T, robot)
    problems = [bs.box_slide_problem(T, C=c, robot=robot) for c in contacts]
    return problems, demos


def _noisy(demos: list[Demonstration], sigma: float, seed: int = 0) -> list[Demonstration]:
    return add_noise(demos, sigma, np.random.default_rng(seed))


def test_per_demo_problems_equal_one_problem_when_they_are_the_same(two_c) -> None:
    problems, demos = two_c
    pb = problems[0]
    same_c = ek.box_slide_demos([CONTACTS[0]] * 3, T, pb.robot)
    noisy = _noisy(same_c, 1e-4, seed=4)
    one = learn_robust(pb, noisy, RobustOptions(sigma=1e-4))
    copies = [bs.box_slide_problem(T, C=CONTACTS[0], robot=pb.robot) for _ in noisy]
    many = learn_robust(copies, noisy, RobustOptions(sigma=1e-4))
    assert not one.exact and one.converged
    np.testing.assert_allclose(many.theta_vector, one.theta_vector, rtol=0, atol=1e-9)
    np.testing.assert_allclose(many.covariance, one.covariance, rtol=1e-6, atol=1e-12)
    assert many.misfit == pytest.approx(one.misfit, rel=1e-8)
    for a, b in zip(many.demos, one.demos, strict=True):
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-10)


def test_two_contact_steps_need_their_own_problems(two_c) -> None:
    problems, demos = two_c
    noisy = _noisy(demos, 1e-4, seed=2)
    res = learn_robust(problems, noisy, RobustOptions(sigma=1e-4))
    plain = learn_multi(problems, noisy, bs.learn_options(noisy=True))
    err = max_relative_error(res.theta, bs.THETA_TRUE, IDENT)
    assert res.converged and res.explained
    assert err < 0.02 < max_relative_error(plain.theta, bs.THETA_TRUE, IDENT)
    assert [f.x.shape for f in res.demos] == [d.x.shape for d in noisy]
    # the error is of the size of the reported uncertainty (Cramér–Rao at the true θ)
    crb = cramer_rao(problems, demos, bs.THETA_TRUE, 1e-4, IDENT)
    assert crb.rms > 0 and np.isfinite(crb.rms)
    assert all(
        abs(res.theta[k] - bs.THETA_TRUE[k] / sum(bs.THETA_TRUE[j] for j in IDENT)) < 5 * crb.std[k]
        for k in IDENT
    )
    # one problem for all: half the demonstrations touch at the wrong step
    wrong = learn_robust(problems[0], noisy[:1] + noisy[2:3], RobustOptions(sigma=1e-4))
    assert not wrong.explained


def test_scan_key_times_with_the_robust_learner(two_c) -> None:
    problems, demos = two_c
    noisy = _noisy(demos[1:3], 1e-4, seed=5)
    opt = KeyTimeOptions(learn_options=bs.learn_options(noisy=True), candidates=range(6, 15))
    res = scan_key_times(
        ek.keyed_box_slide(T, problems[0].robot),
        noisy,
        opt,
        learner=robust_learner(RobustOptions(sigma=1e-4)),
    )
    assert res.found == [8, 12]
    # the contact's constraints leave one feasible candidate: no likelihood refinement
    assert res.criterion == "kkt" and res.solves == 0 and not res.warnings
    assert all(p.determined and p.confidence == 1.0 for p in res.profiles)
    assert res.learned.converged and not res.learned.exact
    assert all(res.learned.std[k] > 0 for k in res.learned.fitted)
    assert max_relative_error(res.theta, bs.THETA_TRUE, IDENT) < 0.05


def test_per_demo_problem_errors(two_c) -> None:
    problems, demos = two_c
    with pytest.raises(InvalidInputError, match="one problem per demonstration"):
        learn_robust(problems[:3], demos)
    other = bs.box_slide_problem(T, C=8, robot=problems[0].robot)
    other.add_cost(JointAcceleration(other.robot), "all", param="extra")
    with pytest.raises(InvalidInputError, match="same cost parameters"):
        learn_robust([*problems[:3], other], demos)


def test_time_basis_parameters_are_learned_robustly() -> None:
    pb = ek.rbf_problem(30)
    theta = ek.rbf_theta()
    clean = ek.optimal_demos(pb, theta, ek.rbf_scenes(pb, 4))
    noisy = _noisy(clean, 1e-4, seed=1)
    res = learn_robust(pb, noisy, RobustOptions(sigma=1e-4))
    crb = cramer_rao(pb, clean, theta, 1e-4)
    true = pb.theta_vector(theta) / pb.theta_vector(theta).sum()
    z = np.abs(res.theta_vector - true) / np.array([crb.std[k] for k in pb.parameters])
    assert res.converged and res.explained
    assert {f"via[{j}]" for j in range(5)} <= set(res.fitted)
    assert np.max(z) < 5.0  # within 5 Cramér–Rao standard deviations, per basis parameter
    assert max_relative_error(res.theta, theta) < 0.03
    exact = learn_robust(pb, clean, RobustOptions(exact_tol=0.0, sigma=1e-6))
    assert not exact.exact and max_relative_error(exact.theta, theta) < 1e-5
