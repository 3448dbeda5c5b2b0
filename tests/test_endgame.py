"""The constrained endgame (:class:`ikkt.Endgame`) reaches the Augmented Lagrangian's solution.

With the endgame switched off the solver is the plain Augmented Lagrangian loop; with it on,
it must converge to the same point and multipliers in fewer iterations, fall back where it
cannot help (no curvature, too many rows, infeasible problems), and report the floating-point
floor like the outer loop does.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ikkt
from ikkt.experiments.reach import ROBOT_SPHERES, reach_problem
from ikkt.features import FramePosition, JointAcceleration, JointLimits, SphereDistance

OFF = ikkt.OptimizerOptions(endgame=ikkt.Endgame(enabled=False))


def _endgame_steps(sol: ikkt.Solution) -> int:
    return int(sum(h.get("endgame_steps", 0) for h in sol.history))


@pytest.fixture(scope="module")
def reach40() -> tuple[ikkt.MotionProblem, dict, ikkt.Solution, ikkt.Solution]:
    pb, y = reach_problem(40)
    return pb, y, ikkt.optimize(pb, y=y), ikkt.optimize(pb, y=y, options=OFF)


def test_endgame_gives_the_same_solution_in_fewer_iterations(reach40) -> None:  # type: ignore[no-untyped-def]
    _, _, on, off = reach40
    assert on.converged and off.converged
    assert on.reason == "feasible and stationary"
    assert _endgame_steps(on) > 0 and _endgame_steps(off) == 0
    assert on.iterations < off.iterations
    assert np.max(np.abs(on.x - off.x)) < 1e-6
    assert on.max_violation <= 1e-6 and on.kkt_residual_rel <= 1e-7


def test_endgame_multipliers_are_the_kkt_multipliers(reach40) -> None:  # type: ignore[no-untyped-def]
    pb, y, on, off = reach40
    for name in ("reach", "obstacle"):
        a, b = on.multipliers[name], off.multipliers[name]
        assert np.max(np.abs(a - b)) <= 1e-3 * np.max(np.abs(b))
    assert np.all(on.multipliers["obstacle"] >= 0) and np.all(on.multipliers["joint_limits"] >= 0)
    # independently: the reported residual is the residual of the reported multipliers
    st = pb.evaluate(on.x, y).stationarity(None, on.multipliers)
    assert st.relative == pytest.approx(on.kkt_residual_rel, rel=1e-6, abs=1e-14)


class FlatSphereDistance(SphereDistance):
    """SphereDistance without second derivatives: the endgame uses Gauss–Newton curvature."""

    def curvature(self, ctx, rows, weights):  # type: ignore[no-untyped-def]
        return None


def test_endgame_without_feature_curvature_still_converges() -> None:
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=30, tau=2.0 / 30, order=2)
    pb.add_cost(JointAcceleration(robot), "all", param="transition")
    pb.add_eq(FramePosition(robot, "panda_hand_tcp", target="target"), "final", name="reach")
    spheres = list(ROBOT_SPHERES)
    pb.add_ineq(FlatSphereDistance(robot, spheres, center="obstacle", radius_b=0.08), "all")
    pb.add_ineq(JointLimits(robot), "all")
    _, y = reach_problem(30)
    on = ikkt.optimize(pb, y=y)
    off = ikkt.optimize(pb, y=y, options=OFF)
    assert on.converged and off.converged
    assert np.max(np.abs(on.x - off.x)) < 1e-6


def test_endgame_is_skipped_beyond_max_rows() -> None:
    pb, y = reach_problem(20)
    few = ikkt.OptimizerOptions(endgame=ikkt.Endgame(max_rows=1))
    sol, off = ikkt.optimize(pb, y=y, options=few), ikkt.optimize(pb, y=y, options=OFF)
    assert _endgame_steps(sol) == 0
    assert sol.iterations == off.iterations and np.array_equal(sol.x, off.x)


def test_infeasible_problem_stays_infeasible() -> None:
    pb, y = reach_problem(20)
    far = {**y, "target": np.array([1.6, 0.0, 0.5])}
    sol = ikkt.optimize(pb, y=far)
    assert not sol.converged and "reach" in sol.reason


def test_endgame_reports_the_floating_point_floor() -> None:
    pb, y = reach_problem(30)
    unreachable = ikkt.OptimizerOptions(
        termination=ikkt.Termination(tol_stationarity=1e-15, acceptable_stationarity=1e-6)
    )
    on = ikkt.optimize(pb, y=y, options=unreachable)
    off = ikkt.optimize(pb, y=y, options=dataclasses.replace(unreachable, endgame=OFF.endgame))
    assert on.converged and "stalled at the floating-point limit" in on.reason
    assert on.iterations < off.iterations
    assert np.max(np.abs(on.x - off.x)) < 1e-9


def test_endgame_is_scale_invariant() -> None:
    pb, y = reach_problem(25)
    base = ikkt.optimize(pb, [1.0], y)
    for scale in (1e-4, 1e4):
        sol = ikkt.optimize(pb, [scale], y)
        assert sol.converged and np.max(np.abs(sol.x - base.x)) < 1e-7


def test_cost_residual_curvature_is_the_cost_hessian_beyond_gauss_newton() -> None:
    """``_curvature`` with the cost weights is ``∇²f − 2 Σ JᵀWJ`` (``f = Σ w φ²``), against
    central differences of the analytic cost gradient, on box-slide (positions, orientations,
    frame velocities and a plane distance keep residuals)."""
    from ikkt.experiments import box_slide as bs
    from ikkt.linalg.banded import banded_to_dense
    from ikkt.solve import endgame

    pb = bs.box_slide_problem(T=8, C=4)
    y = bs.scene_env(bs.default_placements()[0])
    rng = np.random.default_rng(3)
    x = bs.initial_trajectory(pb, y) + 0.05 * rng.normal(size=(pb.T, pb.n))
    theta = pb.theta_vector(bs.THETA_TRUE)
    ev = pb.evaluate(x, y)
    weights = pb.cost_weights(theta)
    residual = endgame._curvature(ev, None, weights)
    assert residual is not None
    it = iter(weights)
    base = [2.0 * next(it) if te.term.kind == "cost" else 0.0 * te.value for te in ev.terms]
    gn = ev.gauss_newton_matrix(base)
    H = banded_to_dense(gn + residual)
    h, N = 1e-6, pb.N
    fd = np.empty((N, N))
    for k in range(N):
        dx = np.zeros(N)
        dx[k] = h
        up = pb.evaluate(x + dx.reshape(x.shape), y).cost_gradient(theta)
        down = pb.evaluate(x - dx.reshape(x.shape), y).cost_gradient(theta)
        fd[:, k] = (up - down) / (2 * h)
    fd = 0.5 * (fd + fd.T)
    assert np.max(np.abs(H - fd)) <= 1e-5 * np.max(np.abs(fd))
    # and the residuals' part is not negligible here: Gauss–Newton alone misses it
    assert np.max(np.abs(banded_to_dense(gn) - fd)) > 1e-3 * np.max(np.abs(fd))


def test_endgame_converges_fast_where_costs_keep_residuals() -> None:
    """Box-slide (soft position, orientation and velocity costs that keep residuals at the
    solution): with the residuals' curvature the endgame converges in a few steps; Gauss–Newton
    curvature alone took 172 steps on this scene (linear rate ≈ 0.92)."""
    from ikkt.experiments import box_slide as bs

    pb = bs.box_slide_problem(T=20)
    scene = next(p for p in bs.heldout_placements() if p.name == "new forward-right")
    sol = ikkt.optimize(pb, bs.THETA_TRUE, bs.scene_env(scene), options=bs.DEMO_OPTIONS)
    assert sol.converged and sol.reason == "feasible and stationary"
    assert _endgame_steps(sol) <= 12
    assert sol.iterations <= 30


def test_an_unreachable_target_converges_by_newton_steps_without_active_rows() -> None:
    """A target 3 m from a Panda, no constraint active: Gauss–Newton crawls (the reach cost
    keeps a 2 m residual; it stalled after 1600 iterations with a KKT residual of 0.9). When
    an inner solve uses all its steps at a feasible point the endgame takes Newton steps
    without active rows: the same notes, converged in a few more iterations."""
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=20, tau=0.1, scaling="auto")
    pb.add_cost(JointAcceleration(rob), "all", param="transition")
    pb.add_cost(FramePosition(rob, "panda_hand_tcp", target="target"), "final", param="reach")
    pb.add_ineq(JointLimits(rob), "all")
    y = {"target": [3.0, 0.0, 0.5]}
    on = ikkt.optimize(pb, y=y)
    assert on.converged and on.reason == "feasible and stationary", on.reason
    inner = ikkt.OptimizerOptions().termination.max_inner
    assert inner < on.iterations <= inner + 20 and _endgame_steps(on) > 0
    assert any("'reach' ends far from its target" in n and "out of reach" in n for n in on.notes)
    term = dataclasses.replace(OFF.termination, max_iterations=2 * inner)
    off = ikkt.optimize(pb, y=y, options=dataclasses.replace(OFF, termination=term))
    assert not off.converged and on.cost <= off.cost  # the plain loop: still crawling
