"""The solver's speed-ups give the same numbers as the plain computations they replace.

* lazy trajectory kinematics = the eager per-frame kinematics;
* ``Feature.values`` = the values of ``Feature.compute``; a values-only evaluation completed
  later = the full evaluation;
* ``Feature.curvature`` = finite differences of the weighted Jacobian;
* cached constant bands and skipped zero-weight rows = the rebuilt Gauss–Newton matrix;
* the whole solver with every speed-up on = with every one off.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ikkt
import ikkt.speedups as speedups
from fdcheck import PREFIX, ROWS, TAU, make_context, random_trajectory  # noqa: E402
from ikkt.errors import IkktError, InvalidInputError
from ikkt.experiments.reach import reach_problem
from ikkt.features import AxisCoordinates, BoxClearance, Context, Feature
from ikkt.robot import Robot
from test_features import CASES, build, random_env  # noqa: E402
from test_hostile import urdf_text  # noqa: E402

CURVED = [
    "frame_position_env",
    "frame_position_offset",
    "plane_distance_env",
    "half_space",
    "half_space_env_offset_point",
    "sphere_point_env",
    "sphere_frames",
    "sphere_list",
    "linear_velocity_env",
    "linear_acceleration",
    "frame_orientation_env",
    "frame_orientation_const",
    "alignment_env",
    "alignment_scalar",
]


def lazy_context(robot: Robot, x_ext: np.ndarray, feature: Feature, env: dict) -> Context:
    frames = feature.frames()
    ids = [robot.frame_id(f) for f in frames]
    kin = robot.trajectory_kinematics(x_ext, ids, frames) if frames else None
    return Context(robot, x_ext, prefix_len=PREFIX, tau=TAU, env=env, kinematics=kin)


def contact_feature(robot: Robot, which: str) -> Feature:
    tip = "panda_hand_tcp"
    if which == "axis":
        return AxisCoordinates(
            robot, tip, origin="o", axis=[1.0, 0.2, 0.0], offset_point=[0, 0, 0.1]
        )
    return BoxClearance(
        robot,
        [(tip, 0.03), ("panda_link6", 0.05, [0.0, 0.1, 0.0])],
        center=[0.5, 0.0, 0.3],
        rotation=np.eye(3),
        half_extents=[0.1, 0.2, 0.05],
    )


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("robot_name", ["panda", "pr2"])
def test_lazy_kinematics_and_values_match_compute(robot_name: str, case: str) -> None:
    robot, feature = build(robot_name, case)
    x = random_trajectory(robot, seed=3)
    env = random_env(robot, feature, x, seed=3)
    val, jac = feature.compute(make_context(robot, x, feature, env), ROWS)
    lazy = lazy_context(robot, x, feature, env)
    val_l, jac_l = feature.compute(lazy, ROWS)
    assert np.allclose(val_l, val, rtol=0, atol=1e-12)
    assert np.allclose(jac_l, jac, rtol=0, atol=1e-12)
    # a fresh context: values() must not rely on what compute() cached
    values = feature.values(lazy_context(robot, x, feature, env), ROWS)
    assert np.array_equal(values, val_l)


@pytest.mark.parametrize("which", ["axis", "box"])
def test_contact_features_values_match_compute(which: str) -> None:
    robot = ikkt.robots.panda()
    feature = contact_feature(robot, which)
    x = random_trajectory(robot, seed=5)
    env = {"o": np.array([0.3, 0.0, 0.4])}
    val, jac = feature.compute(make_context(robot, x, feature, env), ROWS)
    lazy = lazy_context(robot, x, feature, env)
    assert np.array_equal(feature.values(lazy, ROWS), feature.compute(lazy, ROWS)[0])
    assert np.allclose(feature.compute(lazy, ROWS)[1], jac, rtol=0, atol=1e-12)


def curvature_error(robot: Robot, feature: Feature, x: np.ndarray, env: dict, lazy: bool) -> float:
    """Largest relative difference between ``curvature`` and central differences of the
    weighted Jacobian over each row's window ``x_{t−o..t}``."""
    ctx_of = lazy_context if lazy else make_context
    o, n = feature.order, robot.n
    weights = np.random.default_rng(7).normal(size=(ROWS.size, feature.dim))
    hess = feature.curvature(ctx_of(robot, x, feature, env), ROWS, weights)
    W = (o + 1) * n
    assert hess is not None and hess.shape == (ROWS.size, W, W)
    assert np.allclose(hess, np.swapaxes(hess, 1, 2), atol=1e-12)
    h, fd = 1e-6, np.zeros_like(hess)
    for i, row in enumerate(ROWS):
        for col in range(W):
            jw = []
            for sign in (1.0, -1.0):
                xp = x.copy()
                xp[row - o + col // n, col % n] += sign * h
                _, jac = feature.compute(ctx_of(robot, xp, feature, env), ROWS)
                jw.append(np.einsum("d,dw->w", weights[i], jac[i].reshape(feature.dim, W)))
            fd[i, :, col] = (jw[0] - jw[1]) / (2 * h)
    return float(np.max(np.abs(hess - fd)) / max(1.0, float(np.max(np.abs(fd)))))


@pytest.mark.parametrize("lazy", [True, False])
@pytest.mark.parametrize("case", CURVED)
@pytest.mark.parametrize("robot_name", ["panda", "pr2"])
def test_curvature_matches_finite_differences(robot_name: str, case: str, lazy: bool) -> None:
    robot, feature = build(robot_name, case)
    x = random_trajectory(robot, seed=11)
    env = random_env(robot, feature, x, seed=11)
    assert curvature_error(robot, feature, x, env, lazy) < 1e-6


def test_axis_coordinates_curvature_matches_finite_differences() -> None:
    robot = ikkt.robots.panda()
    feature = contact_feature(robot, "axis")
    x = random_trajectory(robot, seed=2)
    assert curvature_error(robot, feature, x, {"o": np.array([0.3, 0.0, 0.4])}, True) < 1e-6


@pytest.mark.parametrize("seed", [2, 4])
def test_box_clearance_curvature_matches_finite_differences(seed: int) -> None:
    robot = ikkt.robots.panda()
    feature = contact_feature(robot, "box")
    x = random_trajectory(robot, seed=seed)
    assert curvature_error(robot, feature, x, {}, True) < 1e-6


@pytest.mark.parametrize("region", ["inside", "face", "edge", "corner"])
def test_box_distance_hessian_matches_finite_differences(region: str) -> None:
    robot = ikkt.robots.panda()
    feature = contact_feature(robot, "box")
    assert isinstance(feature, BoxClearance)
    e = feature.half_extents
    rng = np.random.default_rng(3)
    beyond = {"inside": 0, "face": 1, "edge": 2, "corner": 3}[region]
    q = rng.uniform(0.2, 0.8, size=(5, 3)) * e * rng.choice([-1.0, 1.0], size=(5, 3))
    q[:, :beyond] = np.sign(q[:, :beyond]) * (e[:beyond] + rng.uniform(0.01, 0.05, (5, beyond)))
    hess = feature.distance_hessian(q)
    h, fd = 1e-6, np.zeros_like(hess)
    for a in range(3):
        dq = np.zeros(3)
        dq[a] = h
        fd[:, :, a] = (feature.signed_distance(q + dq)[1] - feature.signed_distance(q - dq)[1]) / (
            2 * h
        )
    assert np.allclose(hess, fd, rtol=0, atol=1e-6)
    assert (np.max(np.abs(hess)) > 1.0) == (beyond >= 2)  # flat inside and beyond one face


def test_curvature_check_can_fail() -> None:
    robot, feature = build("panda", "sphere_point_env")

    class Wrong(type(feature)):  # type: ignore[misc]
        def curvature(self, ctx, rows, weights):  # type: ignore[no-untyped-def]
            return 1.01 * super().curvature(ctx, rows, weights)

    wrong = Wrong(robot, ("panda_hand_tcp", 0.05), center="obstacle", radius_b=0.1, margin=0.02)
    x = random_trajectory(robot, seed=11)
    env = random_env(robot, wrong, x, seed=11)
    assert curvature_error(robot, wrong, x, env, True) > 1e-4


def test_values_only_evaluation_completes_to_the_full_one() -> None:
    pb, y = reach_problem(20)
    x = pb.initial_trajectory() + 0.05 * np.random.default_rng(0).normal(size=(pb.T, pb.n))
    full = pb.evaluate(x, y)
    partial = pb.evaluate(x, y, jacobians=False)
    assert full.has_jacobians and not partial.has_jacobians
    with pytest.raises(IkktError, match="without Jacobians"):
        _ = partial.terms[1].blocks
    assert all(
        np.array_equal(a.value, b.value) for a, b in zip(full.terms, partial.terms, strict=True)
    )
    done = partial.complete()
    assert done.has_jacobians and done.complete() is done
    for a, b in zip(full.terms, done.terms, strict=True):
        assert np.array_equal(a.value, b.value)
        assert np.allclose(a.blocks.jac, b.blocks.jac, rtol=0, atol=1e-14)
        assert np.array_equal(a.blocks.col0, b.blocks.col0)


def test_some_rows_kinematics_equal_all_rows(tmp_path: Path) -> None:
    """The Jacobians of a few rows, computed for them alone, are those of all rows, taken."""
    mixed = tmp_path / "mixed.urdf"  # a prismatic joint and an axis off the coordinate axes
    joints = [
        {"name": "a"},
        {"name": "b", "type": "prismatic", "axis": "1 0 0"},
        {"name": "c", "axis": "0.6 0.8 0"},
    ]
    mixed.write_text(urdf_text(joints))
    for robot in (ikkt.robots.panda(), ikkt.Robot.from_urdf(mixed)):
        frames = tuple(robot.model.frames[i].name for i in (5, len(robot.model.frames) - 1))
        ids = [robot.frame_id(f) for f in frames]
        xs = np.random.default_rng(3).normal(size=(24, robot.n))
        rows = np.array([2, 11, 23])
        pts = np.random.default_rng(4).normal(size=(3, 3))
        few, whole = (robot.trajectory_kinematics(xs, ids, frames) for _ in range(2))
        whole._linear_all(), whole._angular_all(), whole._joint_frames()
        for col in range(2):
            for name, args in (
                ("linear_jacobians", ()),
                ("angular_jacobians", ()),
                ("point_jacobians", (pts,)),
            ):
                a, b = getattr(few, name)(col, rows, *args), getattr(whole, name)(col, rows, *args)
                # the same bits in the same memory layout (einsum rounds by layout)
                assert np.array_equal(a, b) and a.strides == b.strides, name
        assert few._lin is None and few._ang is None  # the Jacobians of all rows: not made
        # joint axes for the rows alone along coordinate axes only (the Panda's), see
        # TrajectoryKinematics._joint_frames_at
        assert (few._axes is None) == (robot._chain.fused().axis_column is not None)


def test_accepted_points_get_the_jacobians_of_weighted_rows_only() -> None:
    """The merit's completion computes the obstacle's Jacobian rows where they have a weight
    only; its ∇F and Gauss–Newton matrix are those of the full evaluation, and the
    evaluation says it is partial until completed."""
    from ikkt.solve.augmented_lagrangian import start_state

    pb, y = reach_problem(40)
    sol = ikkt.optimize(pb, y=y)
    env = pb.check_env(y)
    state, _ = start_state(
        pb, pb.theta_vector(None), env, sol.x, ikkt.OptimizerOptions(), sol.multipliers
    )
    merit = state.trial(sol.x).complete()
    with speedups.switched_off("active_jacobians"):
        ref = state.trial(sol.x).complete()
    assert ref.ev.has_jacobians and not merit.ev.has_jacobians
    obstacle = merit.ev.term("obstacle")
    steps = obstacle.jacobian_steps
    assert steps is not None and 0 < steps.size < 10  # a few active steps of 40
    with pytest.raises(IkktError, match="some time steps only"):
        _ = obstacle.blocks
    full = ref.ev.term("obstacle").blocks.jac
    assert np.array_equal(obstacle.weighted_blocks.jac[steps], full[steps])
    others = np.setdiff1d(np.arange(full.shape[0]), steps)
    assert not obstacle.weighted_blocks.jac[others].any()
    g, scale = merit.gradient()
    g_ref, scale_ref = ref.gradient()
    assert np.allclose(g, g_ref, rtol=0, atol=1e-13 * scale_ref) and scale == scale_ref
    assert np.allclose(merit.gauss_newton_matrix(), ref.gauss_newton_matrix(), rtol=1e-14, atol=0)
    done = merit.ev.complete()
    assert done.has_jacobians and np.array_equal(done.term("obstacle").blocks.jac, full)


def _weights(ev: ikkt.Evaluation, seed: int) -> list[np.ndarray]:
    """Random weights with whole time steps at zero (inactive rows)."""
    rng = np.random.default_rng(seed)
    out = []
    for te in ev.terms:
        w = rng.uniform(0.5, 2.0, size=te.value.shape)
        w[rng.uniform(size=w.shape[0]) < 0.7] = 0.0
        out.append(w)
    return out


def test_cached_bands_and_skipped_rows_give_the_same_matrix() -> None:
    pb, y = reach_problem(30)
    x = pb.initial_trajectory() + 0.05 * np.random.default_rng(1).normal(size=(pb.T, pb.n))
    with speedups.switched_off(*speedups.NAMES):
        ev_plain = pb.evaluate(x, y)
        w1, w2 = _weights(ev_plain, 1), _weights(ev_plain, 2)
        ref1, ref2 = ev_plain.gauss_newton_matrix(w1), ev_plain.gauss_newton_matrix(w2)
        grad_ref = ev_plain.transpose_product(w1)
    ev = pb.evaluate(x, y)
    assert ev.terms[0].blocks.constant and not ev.terms[1].blocks.constant
    assert pb.evaluate(x + 0.01, y).terms[0].blocks is ev.terms[0].blocks  # reused
    for w, ref in ((w1, ref1), (w1, ref1), (w2, ref2), (w1, ref1)):  # hits and misses
        assert np.allclose(ev.gauss_newton_matrix(w), ref, rtol=1e-14, atol=1e-9)
    assert np.allclose(ev.transpose_product(w1), grad_ref, rtol=1e-14, atol=1e-9)
    for name in ("cached_bands", "active_rows"):
        with speedups.switched_off(name):
            assert np.allclose(ev.gauss_newton_matrix(w2), ref2, rtol=1e-14, atol=1e-9)
    zero = [np.zeros_like(w) for w in w1]
    assert np.array_equal(ev.gauss_newton_matrix(zero), np.zeros_like(ref1))


def test_constant_jacobians_follow_the_environment() -> None:
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=5, tau=0.1)
    pb.add_cost(ikkt.features.JointPosition(robot, target="q"), "all", param="q")
    x = pb.initial_trajectory()
    e1 = pb.evaluate(x, {"q": np.zeros(robot.n)})
    e2 = pb.evaluate(x, {"q": np.ones(robot.n)})
    assert e1.terms[0].blocks is not e2.terms[0].blocks  # another environment: recomputed
    assert np.array_equal(e1.terms[0].blocks.jac, e2.terms[0].blocks.jac)
    assert np.allclose(e1.terms[0].value - e2.terms[0].value, 1.0)


def test_switches_are_checked_and_restored() -> None:
    with pytest.raises(InvalidInputError, match="unknown speed-up"):
        with speedups.switched_off("warp_drive"):
            pass
    with speedups.switched_off("values_first") as sw:
        assert not sw.values_first and speedups.current().cached_bands
    assert speedups.current() == speedups.Speedups()


def test_solver_gives_the_same_solution_with_and_without_speedups() -> None:
    pb, y = reach_problem(30)
    opts = ikkt.OptimizerOptions(endgame=ikkt.Endgame(enabled=False))
    on = ikkt.optimize(pb, y=y, options=opts)
    with speedups.switched_off(*speedups.NAMES):
        off = ikkt.optimize(pb, y=y, options=opts)
    assert on.converged and off.converged
    # the same steps; rounding (which differs between CPUs' BLAS kernels) may move the last
    # inner test by one iteration: 42 against 43 at T = 30 on one machine, equal on another
    assert [h["outer"] for h in on.history] == [h["outer"] for h in off.history]
    assert abs(on.iterations - off.iterations) <= 1
    assert np.max(np.abs(on.x - off.x)) < 1e-6  # rounding only, amplified by the conditioning


def test_triangular_banded_solves_match_dense() -> None:
    from ikkt.linalg.banded import (
        banded_to_dense,
        cholesky_banded_lower,
        solve_banded_cholesky,
        solve_banded_triangular,
    )

    rng = np.random.default_rng(4)
    n, b = 30, 4
    ab = rng.normal(size=(b + 1, n)) * 0.1
    ab[0] = 2.0 + rng.uniform(size=n)
    ab[:, n - b :] = np.where(
        np.arange(b + 1)[:, None] + np.arange(n - b, n) >= n, 0.0, ab[:, n - b :]
    )
    L = cholesky_banded_lower(ab)
    dense_l = np.tril(banded_to_dense(L))
    rhs = rng.normal(size=(n, 3))
    assert np.allclose(solve_banded_triangular(L, rhs), np.linalg.solve(dense_l, rhs))
    assert np.allclose(
        solve_banded_triangular(L, rhs[:, 0], transpose=True), np.linalg.solve(dense_l.T, rhs[:, 0])
    )
    twice = solve_banded_triangular(L, solve_banded_triangular(L, rhs), transpose=True)
    assert np.allclose(twice, solve_banded_cholesky(L, rhs))


def test_bench_forward_reports_the_floor_and_every_ablation_variant() -> None:
    from ikkt.bench.forward import measure

    row = measure(20, runs=1, ablation=True)
    assert row["floor_s_per_iteration"] == pytest.approx(sum(row["floor_parts"].values()))
    assert set(row["floor_parts"]) == {"kinematics_s", "cholesky_s", "solve_s"}
    assert row["floor_ratio"] == pytest.approx(
        row["per_iteration_s"] / row["floor_s_per_iteration"]
    )
    assert row["bare_ratio"] == pytest.approx(
        row["bare_iteration_s"] / row["floor_s_per_iteration"]
    )
    names = {"all_on", "no_endgame", "cap_at_release", "none"}
    names |= {f"no_{n}" for n in speedups.NAMES}
    assert set(row["ablation"]) == names
    for variant in row["ablation"].values():
        assert variant["converged"] and variant["max_dx_rad"] < 1e-6
    assert row["ablation"]["all_on"]["time_ratio"] == 1.0


def test_bare_iteration_is_one_accepted_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """The benchmark's bare iteration evaluates one trial point (values, then its Jacobians)
    at the solution and solves one damped system there."""
    from ikkt.bench.forward import bare_iteration
    from ikkt.solve import gauss_newton

    pb, y = reach_problem(20)
    sol = ikkt.optimize(pb, y=y)
    calls: list[str] = []
    trial, direction = gauss_newton.SolverState.trial, gauss_newton.damped_direction

    def counted_trial(self: gauss_newton.SolverState, x: np.ndarray) -> gauss_newton.Merit:
        calls.append("trial")
        merit = trial(self, x)
        assert np.array_equal(merit.ev.x, sol.x)
        return merit

    def counted_direction(*args):  # type: ignore[no-untyped-def]
        calls.append("direction")
        dx = direction(*args)
        assert dx is not None and np.all(np.isfinite(dx))
        return dx

    monkeypatch.setattr(gauss_newton.SolverState, "trial", counted_trial)
    monkeypatch.setattr(gauss_newton, "damped_direction", counted_direction)
    bare_iteration(pb, y, sol)()
    assert calls == ["trial", "direction"]


def test_checked_environment_target_is_rechecked_when_it_changes() -> None:
    """``Target.resolve`` reuses its check for the same unchanged array, and checks again
    when the array is replaced or modified in place (a non-rotation then raises)."""
    from ikkt.features import FrameOrientation

    robot = ikkt.robots.panda()
    feature = FrameOrientation(robot, "panda_hand", target="R")
    x = random_trajectory(robot, seed=1)
    rot = np.eye(3)
    env = {"R": rot}
    ctx = lazy_context(robot, x, feature, env)
    first = feature.values(ctx, ROWS)
    np.testing.assert_array_equal(feature.values(ctx, ROWS), first)
    rot[0, 0] = 2.0  # in place: no longer a rotation
    with pytest.raises(InvalidInputError, match="rotation"):
        feature.values(ctx, ROWS)
    env["R"] = np.eye(3)[[1, 0, 2]]  # a new array: a reflection
    with pytest.raises(InvalidInputError, match="rotation"):
        feature.values(lazy_context(robot, x, feature, env), ROWS)


def test_predicted_backtracking_accepts_the_halving_lengths_in_fewer_trials(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``skip_halvings`` starts the backtracking at the length its activation model predicts:
    the accepted lengths, hence the iterates, are those of halving from 1 (bit for bit on the
    reaching problem, whose rejected full steps drive rows deep into the obstacle), in fewer
    line-search trials."""
    from ikkt.solve import gauss_newton

    trials = [0]
    trial = gauss_newton.SolverState.trial

    def counted(self: gauss_newton.SolverState, x: np.ndarray) -> gauss_newton.Merit:
        trials[0] += 1
        return trial(self, x)

    monkeypatch.setattr(gauss_newton.SolverState, "trial", counted)
    pb, y = reach_problem(100)
    on = ikkt.optimize(pb, y=y)
    predicted, trials[0] = trials[0], 0
    with speedups.switched_off("skip_halvings"):
        off = ikkt.optimize(pb, y=y)
    assert on.converged and off.converged
    assert on.iterations == off.iterations and np.array_equal(on.x, off.x)
    assert predicted <= 0.75 * trials[0]  # 40 against 61 when written
