"""The box-sliding scene (paper §5.1), reduced: T = 20, four placements.

The quick ``ikkt reproduce box-slide`` run (its result, piped output and figures) is checked in
test_box_slide_quick_run.py, where it is made once.
"""

from __future__ import annotations

import numpy as np
import pytest

from ikkt.errors import InvalidInputError
from ikkt.experiments import box_slide as bs
from ikkt.learning import learn, max_relative_error, refine_theta, trajectory_sensitivity
from ikkt.solve import optimize

T = 20


@pytest.fixture(scope="module")
def problem():
    return bs.box_slide_problem(T=T)


@pytest.fixture(scope="module")
def demos(problem):
    return bs.generate_demos(problem, bs.default_placements()[:4])


def test_scene_geometry() -> None:
    for pl in bs.default_placements() + bs.heldout_placements():
        y = bs.scene_env(pl)
        d = pl.direction
        R = y["hand_rotation"]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)  # fingers down
        assert abs(abs(R[:, 0] @ d) - 1) < 1e-12  # flat side of the fingers faces the push
        assert R[0, 0] >= 0  # the half turn nearer the home wrist angle
        box_bottom = np.array([*pl.box, bs.TABLE_Z])
        rel = y["contact_point"] - box_bottom
        # behind the back face by the fingertip radius, at mid-height
        assert np.isclose(rel @ d, -(bs.BOX_SIZE[0] / 2 + bs.TIP_RADIUS))
        assert np.isclose(rel[2], bs.CONTACT_HEIGHT)
        np.testing.assert_allclose(y["final_point"] - y["contact_point"], pl.distance * d)
        np.testing.assert_allclose(y["box_rotation"][:, 0], d)
    with pytest.raises(InvalidInputError, match="coincide"):
        _ = bs.Placement((0.4, 0.1), (0.4, 0.1)).direction


def test_problem_structure(problem) -> None:
    assert problem.parameters == bs.PARAMETERS
    assert bs.contact_time(problem) == T // 2
    kinds = {t.name: t.kind for t in problem.terms}
    assert kinds["touch"] == "eq"
    assert {kinds[k] for k in ("on_face", "table", "box_clear", "joint_limits")} == {"ineq"}
    s = problem.structure()
    assert s.bandwidth == 3 * problem.n - 1
    with pytest.raises(InvalidInputError, match="contact time"):
        bs.box_slide_problem(T=10, C=9)


def test_demonstrations_push_the_box_to_the_target(problem, demos) -> None:
    demo_list, sols = demos
    C = bs.contact_time(problem)
    for d, sol, pl in zip(demo_list, sols, bs.default_placements(), strict=False):
        assert sol.converged, sol.reason
        assert sol.max_violation <= 1e-8
        box = bs.box_trajectory(problem, sol.x, d.y)
        np.testing.assert_allclose(box[: C - 1], np.tile(box[0], (C - 1, 1)))  # at rest
        assert np.linalg.norm(box[-1, :2] - np.array(pl.target)) < 5e-3
        np.testing.assert_allclose(box[:, 2], bs.TABLE_Z)
        rep = bs.motion_report(problem, sol, d.y, pl)
        assert rep["contact_height_deviation_m"] < 0.01
        # the fingertip comes down behind the box: the clearance constraint holds
        assert sol.violations["box_clear"] <= 1e-8


def test_noise_free_inverse_kkt_recovers_theta(problem, demos) -> None:
    res = learn(problem, demos[0], bs.learn_options(noisy=False))
    assert res.inconsistent == [] and "NOT OPTIMAL" not in res.summary()  # optimal demos
    assert max(d.kkt_relative_after for d in res.demos) < 1e-6
    assert res.unidentifiable == ["pos C"]  # fixed by the touch equality
    ident = [k for k in problem.parameters if k != "pos C"]
    assert max_relative_error(res.theta, bs.THETA_TRUE, ident) <= 1e-6


def test_sensitivity_matches_finite_differences(problem, demos) -> None:
    demo_list, sols = demos
    sol, y = sols[1], demo_list[1].y
    S = trajectory_sensitivity(problem, sol, y)
    theta = problem.theta_vector(sol.theta)
    for name in ("transition", "rot F", "contact"):
        j = problem.parameters.index(name)
        h = 1e-3 * theta[j]  # the solves are accurate to ~1e-10: a smaller step is noise
        xs = []
        for sgn in (1.0, -1.0):
            tv = theta.copy()
            tv[j] += sgn * h
            s = optimize(problem, tv, y, init=sol.x, options=bs.DEMO_OPTIONS)
            xs.append(s.x.ravel())
        fd = (xs[0] - xs[1]) / (2 * h)
        assert np.linalg.norm(S[:, j] - fd) <= 1e-3 * np.linalg.norm(fd), name


def test_refine_recovers_theta_from_a_wrong_start(problem, demos) -> None:
    demo_list, _ = demos
    free = [k for k in problem.parameters if k != "pos C"]
    start = {k: 1.0 for k in problem.parameters}
    ref = refine_theta(problem, demo_list[:2], start, free=free)
    assert ref.converged
    assert ref.rms < 1e-6
    assert max_relative_error(ref.theta, bs.THETA_TRUE, free) <= 1e-4


def test_refine_rejects_a_trial_whose_motion_is_not_a_strict_minimum(
    problem, demos, monkeypatch
) -> None:
    """A trial θ that fits better but whose motion has no sensitivity (the Lagrangian's
    Hessian singular on the constraints' null space: seen under mismatched demonstrations,
    where refinement drove a weight to ≈ 0) is rejected like one that fits worse; the fit goes
    on from the last good θ (it failed before: the next iteration could not linearise)."""
    import ikkt.learning.refine as refine_mod
    from ikkt.errors import LearningError

    demo_list, _ = demos
    free = [k for k in problem.parameters if k != "pos C"]
    start = {k: 1.0 for k in problem.parameters}
    calls = {"n": 0}
    exact = refine_mod.trajectory_sensitivity

    def first_trial_degenerate(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:  # the first accepted trial's first demonstration (2 at the start)
            raise LearningError("not a strict local minimum (made so by the test)")
        return exact(*args, **kwargs)

    monkeypatch.setattr(refine_mod, "trajectory_sensitivity", first_trial_degenerate)
    monkeypatch.setattr(refine_mod.parallel, "ordered_map", lambda f, xs: map(f, xs))
    ref = refine_theta(problem, demo_list[:2], start, free=free)
    assert calls["n"] > 3
    assert ref.converged
    assert ref.rms < 1e-6
    assert max_relative_error(ref.theta, bs.THETA_TRUE, free) <= 1e-4


def test_noisy_demonstrations_say_once_why_they_violate_the_constraints(
    problem, demos, caplog
) -> None:
    """ikkt reproduce box-slide: a note that σ-level violations are expected, then each
    violation once, although two learners read the same noisy demonstrations."""
    from ikkt.demos import add_noise
    from ikkt.learning import violations_warned_once

    assert bs.note_noise_violations(problem, demos[0], 1e-3) < 1e-6  # exact: no note
    noisy = add_noise(demos[0], 5e-3, np.random.default_rng(0))
    with caplog.at_level("WARNING", logger="ikkt"), violations_warned_once():
        worst = bs.note_noise_violations(problem, noisy, 5e-3)
        for _ in range(2):
            learn(problem, noisy, bs.learn_options(noisy=True))
    lines = [r.getMessage() for r in caplog.records]
    assert worst > 1e-3
    assert sum("about the noise level, as expected" in m for m in lines) == 1
    violations = [m for m in lines if "violates the problem's constraints" in m]
    assert violations and len(violations) == len(set(violations))
