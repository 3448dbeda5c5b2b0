"""What a newcomer scripting ikkt in Python meets first (session 25's audit of the Python API):
demonstrations made from their own numpy arrays, and the fixes the messages propose, which
must work as written."""

from __future__ import annotations

import re

import numpy as np
import pytest

import ikkt
from ikkt.demos.recordings import Recording
from ikkt.learning import learn_timed, max_relative_error
from reach_cases import GOALS, THETA, optimal_demos, reach_problem


@pytest.fixture(scope="module")
def reach():
    pb = reach_problem()
    return pb, optimal_demos(pb)


def test_an_array_with_the_start_first_is_told_to_drop_it(reach) -> None:
    """A recorder's array (and ``ikkt plan``'s CSV) holds x₀ first: T + 1 rows. The message
    said to resample it onto T steps (a motion shifted by a step, time-scaled); it now says
    that a first row at the start is not a step of the motion, and its fix learns θ*."""
    pb, demos = reach
    arrays = [np.vstack([pb.x0, d.x]) for d in demos]
    as_given = [ikkt.Demonstration(a, d.y, name=d.name) for a, d in zip(arrays, demos, strict=True)]
    with pytest.raises(ikkt.DemonstrationError) as info:
        ikkt.learn(pb, as_given)
    message = str(info.value)
    assert "x has T=9 time steps but the problem has T=8" in message, message
    assert "if its first row is the start x₀, it is not a step of the motion" in message
    assert "Recording(t, x, joint_names).to_demonstration(problem, y)" in message
    assert "prefix=np.repeat(x[:1], 2, axis=0)" in message
    fixed = [
        Recording(np.arange(len(a)) * pb.tau, a, pb.robot.joint_names).to_demonstration(
            pb, d.y, name=d.name
        )
        for a, d in zip(arrays, demos, strict=True)
    ]
    for f, d in zip(fixed, demos, strict=True):
        np.testing.assert_allclose(f.x, d.x, atol=1e-12)
    by_prefix = [
        ikkt.Demonstration(a[1:], d.y, prefix=np.repeat(a[:1], 2, axis=0))
        for a, d in zip(arrays, demos, strict=True)
    ]
    for result in (ikkt.learn(pb, fixed), ikkt.learn(pb, by_prefix)):
        assert max_relative_error(result.theta, THETA) < 1e-5, result.theta


def test_a_demonstration_on_another_horizon_is_told_how_to_learn_it(reach) -> None:
    """``ikkt.learn`` takes one problem: the message names the per-demonstration learners
    (it said "build the problem with this demonstration's T and tau", and then one problem
    per demonstration is what the Python API needs), and that fix learns θ*."""
    pb, demos = reach
    long = reach_problem(T=10)
    y = {"goal": np.array(GOALS["a"])}
    other = ikkt.Demonstration.from_solution(long, ikkt.optimize(long, THETA, y), y, name="long")
    with pytest.raises(ikkt.DemonstrationError) as info:
        ikkt.learn(pb, [*demos, other])
    message = str(info.value)
    assert "demonstration 'long': x has T=10 time steps" in message, message
    assert "ikkt.learning.learn_timed(build, demos)" in message, message
    assert "ikkt.learn_robust([problem_1, problem_2, ...], demos)" in message, message
    assert "first row" not in message, message  # T + 2: not one start row more
    result, problems = learn_timed(lambda d: reach_problem(T=d.T), [*demos, other])
    assert [p.T for p in problems] == [8, 8, 8, 10]
    assert max_relative_error(result.theta, THETA) < 1e-5, result.theta


def test_a_result_or_model_given_as_theta_says_which_theta_to_take(reach, tmp_path) -> None:
    """``ikkt.optimize(problem, model, y)`` said "theta must be numeric, got LearnedModel";
    a result or a model holds θ without being one, and the message now names the θ it plans
    with (which then plans)."""
    pb, demos = reach
    result = ikkt.learn(pb, demos)
    model = ikkt.LearnedModel.load(result.model("reach").save(tmp_path / "reach.json"))
    robust = ikkt.learn_robust(pb, demos)
    y = demos[0].y
    for given, fix in ((model, "model.theta_for(problem)"), (result, "result.planning_theta()")):
        with pytest.raises(ikkt.InvalidInputError) as info:
            ikkt.optimize(pb, given, y)
        assert str(info.value) == (
            f"theta is a {type(given).__name__}, not θ; pass {fix}, the θ it plans with (by "
            "name, every parameter)"
        )
    with pytest.raises(ikkt.InvalidInputError, match="^theta is a RobustResult, not θ; pass res"):
        ikkt.optimize(pb, robust, y)
    with pytest.raises(ikkt.InvalidInputError, match="is a LearnedModel, not θ"):
        ikkt.evaluate_generalisation(
            pb, demos[:2], demos[2:], frame="panda_hand_tcp", thetas={"learned": model}
        )
    for theta in (model.theta_for(pb), result.planning_theta(), robust.planning_theta()):
        assert ikkt.optimize(pb, theta, y).converged


def test_robust_learning_that_fails_on_an_impossible_scene_names_it() -> None:
    """A demonstration given another scene's values (here a goal out of reach) is far inside
    the problem's constraints: no motion of the problem comes near it, and robust learning
    fails. Its error named only "no θ in this feature family" and the noise as causes; it now
    names the demonstration, the constraint and the amount first."""
    from ikkt.features import FramePosition

    pb = reach_problem()
    pb.add_eq(FramePosition(pb.robot, "panda_hand_tcp", target="goal"), "final", name="at_goal")
    demos = optimal_demos(pb)
    wrong = demos[1].copy(y={"goal": np.array([1.6, 0.0, 0.4])}, name="wrong_scene")
    with pytest.raises(ikkt.LearningError) as info:
        ikkt.learn_robust(pb, [demos[0], wrong, demos[2]])
    message = str(info.value)
    assert "demonstration 'wrong_scene' violates constraint 'at_goal' (eq) by 1." in message
    assert "far beyond the noise (more than 0.01): no motion of the problem comes near" in message
    assert "check the scene's values y and the constraint; else no θ" in message
    assert "demonstration 'a'" not in message and "demonstration 'c'" not in message, message


def test_a_custom_feature_in_float32_is_refused_not_its_jacobian_blamed() -> None:
    """A feature computed in float32 (a torch model, ``np.float32`` arrays) has values exact
    to 1e-7: their finite differences with step 1e-6 are off by ~0.1, and the Jacobian check
    said "the CustomFeature returns a wrong Jacobian" of a correct one. Such values are now
    refused, naming the dtype; in float64 the same feature passes. ``None`` is named as what
    it is, not as "NaN or inf"."""
    from ikkt.features import CustomFeature

    rob = ikkt.robots.panda()

    def height(window, env):
        return rob.frame_pose(window[-1], "panda_hand")[0][2:]

    def jac(window, env):
        return rob.frame_jacobian(window[-1], "panda_hand")[2].reshape(1, 1, -1)

    def feature(fn):
        return CustomFeature(rob, fn, dim=1, jacobian=jac, frames=["panda_hand"], name="h")

    assert feature(height).check_jacobian().passed
    single = feature(lambda w, e: height(w, e).astype(np.float32))
    with pytest.raises(ikkt.InvalidInputError) as info:
        single.check_jacobian()
    assert str(info.value).startswith(
        "custom feature 'h': fn returned float32 values (relative precision 1e-07): finite "
        "differences of them"
    ), info.value
    assert "return float64" in str(info.value)
    with pytest.raises(ikkt.InvalidInputError, match="fn returned NoneType, expected a numeric"):
        feature(lambda w, e: None).check_jacobian()
    f32_jacobian = CustomFeature(
        rob,
        height,
        dim=1,
        jacobian=lambda w, e: jac(w, e).astype(np.float32),
        frames=["panda_hand"],
    )
    assert f32_jacobian.check_jacobian().passed  # a float32 Jacobian is within the tolerance


def test_held_out_methods_given_in_the_wrong_form_are_named(reach) -> None:
    """A learner given alone or in a list raised ``AttributeError: 'list' object has no
    attribute 'items'`` (``TypeError: object of type 'function' has no len()`` from
    ``cross_validate``) from inside the evaluation; a value that is not callable failed in
    every fold; no method at all gave an empty table. Each is now refused up front."""
    from ikkt.learning import kkt_learner, uniform_theta

    pb, demos = reach
    train, held = demos[:2], demos[2:]
    frame = "panda_hand_tcp"
    cases = [
        ({"learners": [kkt_learner()]}, "learners must map method names to learners, got list"),
        ({"learners": {"plain": 3}}, "learners['plain'] is a int, not callable; e.g. learners="),
        ({"predictors": kkt_learner()}, "predictors must map method names to predictors, got "),
        ({}, "nothing to evaluate: give learners, thetas or predictors"),
    ]
    for kwargs, expected in cases:
        with pytest.raises(ikkt.InvalidInputError, match=f"^{re.escape(expected)}"):
            ikkt.evaluate_generalisation(pb, train, held, frame=frame, **kwargs)
    for kwargs, expected in cases[:3]:
        given = {"learners": {}, **kwargs}
        with pytest.raises(ikkt.InvalidInputError, match=f"^{re.escape(expected)}"):
            ikkt.cross_validate(pb, demos, frame=frame, **given)
    report = ikkt.cross_validate(
        pb, demos, frame=frame, learners={"plain": kkt_learner()}, thetas={"u": uniform_theta(pb)}
    )
    assert report.aggregate["plain"]["scenes"] == 3 and report.aggregate["plain"]["failed"] == 0


def test_a_recording_made_from_arrays_is_told_fixes_for_arrays(reach, caplog) -> None:
    """A ``Recording`` made from a notebook's arrays: values in degrees were told to "read
    the file with degrees=True" (there is no file, and no such option here), a NaN sample
    got no fix, and one joint name given as a string became one name per letter ("for 41
    times and 12 joint names")."""
    from ikkt.demos.recordings import RecordingError

    pb, demos = reach
    q = np.vstack([pb.x0, demos[0].x])
    t = np.arange(len(q)) * pb.tau
    names = pb.robot.joint_names
    with caplog.at_level("WARNING", logger="ikkt.recordings"):
        Recording(t, np.degrees(q), names).to_demonstration(pb, demos[0].y)
    said = [r.getMessage() for r in caplog.records if "look like degrees" in r.getMessage()]
    assert len(said) == 1 and said[0].endswith(
        "give the values in radians: Recording(t, np.radians(q), joint_names), or read the "
        "file with degrees=True"
    ), said
    gap = q.copy()
    gap[3, 1] = np.nan
    with pytest.raises(RecordingError) as info:
        Recording(t, gap, names)
    assert "keep = np.isfinite(q).all(axis=1) & np.isfinite(t)" in str(info.value)
    keep = np.isfinite(gap).all(axis=1) & np.isfinite(t)
    assert Recording(t[keep], gap[keep], names).K == len(q) - 1  # the fix as written
    assert info.value.cli_message().endswith("; cut or fill the samples not recorded")
    with pytest.raises(RecordingError, match="joint_names must be a sequence of names, got the s"):
        Recording(t, q[:, :1], names[0])


def test_a_wildcard_path_is_told_that_it_is_not_expanded(reach, tmp_path) -> None:
    """``ikkt.learn(problem, "demos/*.npz")`` in a notebook (no shell expands it) said only
    "does not exist"; it now says that ikkt reads paths as given and gives the Python that
    expands the pattern, which then learns."""
    pb, demos = reach
    for d in demos:
        d.save(tmp_path / f"{d.name}.npz")
    pattern = str(tmp_path / "*.npz")
    expands = f"sorted(pathlib.Path({str(tmp_path)!r}).glob('*.npz'))"
    with pytest.raises(ikkt.DemonstrationError) as info:
        ikkt.learn(pb, pattern)
    assert str(info.value) == (
        f"demonstration file {pattern!r} does not exist: no file matches the pattern, and ikkt "
        f"reads paths as given, not as patterns (in Python: {expands})"
    )
    with pytest.raises(ikkt.DemonstrationError, match="no file matches the pattern"):
        ikkt.Demonstration.from_csv(tmp_path / "run_?.csv")
    with pytest.raises(ikkt.InvalidInputError, match="no file matches the pattern"):
        ikkt.LearnedModel.load(tmp_path / "models" / "*.json")
    with pytest.raises(ikkt.DemonstrationError, match=r"elsewhere\.npz' does not exist$"):
        ikkt.Demonstration.load(tmp_path / "elsewhere.npz")  # no wildcard: as before
    with pytest.raises(ikkt.DemonstrationError, match=r"does not exist \(did you mean .*/b\.npz'"):
        ikkt.Demonstration.load(tmp_path / "bb.npz")  # a close name: the file that exists
    import pathlib  # noqa: F401  (the message's Python, as written)

    found = eval(expands)  # noqa: S307
    assert max_relative_error(ikkt.learn(pb, found).theta, THETA) < 1e-5


def test_a_demonstration_from_an_unconverged_solution_is_warned_about(caplog) -> None:
    """The README makes demonstrations with ``Demonstration.from_solution(pb, sol, y)``; a
    solution that stopped early is no optimal motion of its θ, and it was wrapped without a
    word (learning then fits θ to it). It now warns with the solver's reason and records
    ``metadata["converged"]``."""
    pb = reach_problem()
    y = {"goal": np.array(GOALS["a"])}
    short = ikkt.OptimizerOptions(termination=ikkt.Termination(max_iterations=1))
    early, done = ikkt.optimize(pb, THETA, y, options=short), ikkt.optimize(pb, THETA, y)
    assert not early.converged and done.converged
    with caplog.at_level("WARNING", logger="ikkt"):
        kept = ikkt.Demonstration.from_solution(pb, done, y, name="done")
    assert not caplog.records and kept.metadata["converged"] is True
    with caplog.at_level("WARNING", logger="ikkt"):
        wrapped = ikkt.Demonstration.from_solution(pb, early, y, name="early")
    assert wrapped.metadata["converged"] is False
    assert [r.getMessage() for r in caplog.records] == [
        f"demonstration 'early' is a solution that did not converge ({early.reason}): not an "
        "optimal motion of its θ, so inverse KKT on it is biased"
    ]
    caplog.clear()
    with caplog.at_level("WARNING", logger="ikkt"):
        said = ikkt.Demonstration.from_solution(pb, early, y, name="plan", warn=False)
    assert not caplog.records and said.metadata["converged"] is False  # ikkt plan says it


def test_exact_demonstrations_of_an_unconstrained_optimum_are_not_called_inconsistent(
    reach, caplog
) -> None:
    """A reach with a soft goal and joint limits that no motion touches: its optimal
    demonstrations have ∇f = 0, and the relative KKT residual ‖P∇f‖/‖∇f‖ was rounding over
    rounding (1.15, 1.04, 1.06; the unexplained fraction 1.07 > 1), so ``ikkt.learn`` and
    every fold of ``cross_validate`` warned "NOT OPTIMAL" about demonstrations it had learned
    θ* from exactly. The residual is now relative to the parameters' own gradients where
    they cancel (as ``Solution.kkt_residual_rel``); noisy demonstrations are still named."""
    pb, demos = reach
    with caplog.at_level("WARNING", logger="ikkt"):
        result = ikkt.learn(pb, demos)
    assert max_relative_error(result.theta, THETA) < 1e-6
    assert all(d.n_active == 0 for d in result.demos)
    assert result.inconsistent == [] and not caplog.records, caplog.records
    assert "NOT OPTIMAL" not in result.summary()
    assert max(d.kkt_relative_after for d in result.demos) < 1e-6
    assert min(d.kkt_relative_before for d in result.demos) > 0.1  # uniform θ: not optimal
    assert result.objective_relative < 1e-10
    noisy = ikkt.learn(pb, ikkt.add_noise(demos, 1e-3, np.random.default_rng(0)))
    assert sorted(noisy.inconsistent) == ["a", "b", "c"], noisy.summary()
