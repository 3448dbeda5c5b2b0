"""The forward solver against problems with known answers, KKT checks and error handling."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import ikkt
from ikkt.experiments.reach import HAND, reach_problem
from ikkt.features import (
    FramePosition,
    JointAcceleration,
    JointLimits,
    JointPosition,
    JointVelocity,
)
from ikkt.robots import panda, pr2_right_arm

TIGHT = ikkt.OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-9)


@pytest.fixture(scope="module")
def robot() -> ikkt.Robot:
    return panda()


def second_difference(T: int, n: int, k: int, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """Dense D (T·n × (k+T)·n) with (D x_ext)_t = (x_t − 2x_{t−1} + x_{t−2})/τ²."""
    D = np.zeros((T * n, (T + k) * n))
    eye = np.eye(n)
    for t in range(T):
        r = t + k  # row of x_{t+1} in the extended vector
        for j, c in enumerate((1.0, -2.0, 1.0)):
            D[t * n : (t + 1) * n, (r - 2 + j) * n : (r - 1 + j) * n] = c * eye / tau**2
    return D[:, k * n :], D[:, : k * n]


def check_kkt(problem: ikkt.MotionProblem, sol: ikkt.Solution, y=None, theta=None) -> None:
    """Recompute ∇f + J_hᵀκ + J_gᵀλ independently of the solver and check signs."""
    ev = problem.evaluate(sol.x, y)
    w = problem.weights(theta)
    grad_f = 2 * ev.jacobian("cost").T @ (w * ev.values("cost"))
    grad_l = grad_f.copy()
    for kind in ("eq", "ineq"):
        mult = [sol.multipliers[te.term.name].ravel() for te in ev.of_kind(kind)]
        if mult:
            grad_l += ev.jacobian(kind).T @ np.concatenate(mult)
    for name, lam in sol.multipliers.items():
        if problem.term(name).kind == "ineq":
            assert np.all(lam >= 0), name
            # complementarity: multipliers only on (nearly) active rows
            g = sol.constraint_values[name]
            assert np.all(lam[g < -1e-4] == 0), name
    assert np.max(np.abs(grad_l)) <= 1e-6 * np.max(np.abs(grad_f))
    assert np.isclose(np.max(np.abs(grad_l)), sol.kkt_residual, rtol=1e-6, atol=1e-9)


def test_equality_constrained_quadratic_matches_closed_form(robot: ikkt.Robot) -> None:
    """min Σ‖acc‖² + θ_p Σ‖x − x̄‖² s.t. x_T = x_goal: a linear KKT system."""
    T, tau, n, k = 12, 0.1, robot.n, 2
    rng = np.random.default_rng(0)
    posture = robot.home + 0.1 * rng.standard_normal(n)
    goal = robot.home + 0.3
    pb = ikkt.MotionProblem(robot, T=T, tau=tau, order=k)
    pb.add_cost(JointAcceleration(robot), param="acc")
    pb.add_cost(JointPosition(robot, target=posture), param="posture")
    pb.add_eq(JointPosition(robot, target=goal), "final", name="goal")
    theta = {"acc": 1.0, "posture": 0.5}
    sol = ikkt.optimize(pb, theta, options=TIGHT)
    assert sol.converged, sol.reason

    D, Dp = second_difference(T, n, k, tau)
    prefix = np.tile(robot.home, k)
    H = 2 * (D.T @ D + 0.5 * np.eye(T * n))
    g = 2 * (D.T @ (Dp @ prefix) - 0.5 * np.tile(posture, T))
    C = np.zeros((n, T * n))
    C[:, -n:] = np.eye(n)
    kkt = np.block([[H, C.T], [C, np.zeros((n, n))]])
    sol_ref = np.linalg.solve(kkt, np.concatenate([-g, goal]))
    np.testing.assert_allclose(sol.x.ravel(), sol_ref[: T * n], atol=1e-7)
    np.testing.assert_allclose(
        sol.multipliers["goal"].ravel(), sol_ref[T * n :], rtol=1e-5, atol=1e-6
    )
    check_kkt(pb, sol, theta=theta)


def test_active_joint_limit_matches_independent_qp(robot: ikkt.Robot) -> None:
    """A posture target beyond joint 4's upper limit: bound-constrained least squares."""
    T, tau, n, k = 10, 0.1, robot.n, 2
    target = robot.home.copy()
    target[3] = robot.upper[3] + 0.3  # joint 4 upper limit is -0.0698
    target[0] = 0.4
    pb = ikkt.MotionProblem(robot, T=T, tau=tau, order=k)
    pb.add_cost(JointAcceleration(robot), param="acc", weight=1e-2)
    pb.add_cost(JointPosition(robot, target=target), param="posture")
    pb.add_ineq(JointLimits(robot), name="limits")
    sol = ikkt.optimize(pb, options=TIGHT)
    assert sol.converged, sol.reason
    assert sol.active["limits"].any()

    D, Dp = second_difference(T, n, k, tau)
    prefix = np.tile(robot.home, k)
    A = np.vstack([0.1 * D, np.eye(T * n)])
    b = np.concatenate([-0.1 * (Dp @ prefix), np.tile(target, T)])
    ref = lsq_linear(
        A, b, bounds=(np.tile(robot.lower, T), np.tile(robot.upper, T)), method="bvls", tol=1e-14
    )
    np.testing.assert_allclose(sol.x.ravel(), ref.x, atol=1e-6)
    check_kkt(pb, sol)


def test_panda_reach_with_active_obstacle(robot: ikkt.Robot) -> None:
    pb, y = reach_problem(T=40, robot=robot)
    sol = ikkt.optimize(pb, y=y)
    assert sol.converged, sol.reason
    p, _ = robot.frame_pose(sol.x[-1], HAND)
    assert np.linalg.norm(p - y["target"]) <= 1e-4
    assert sol.max_violation <= 1e-5
    assert sol.active["obstacle"].any(), "the obstacle constraint should become active"
    assert sol.multipliers["obstacle"].max() > 0
    check_kkt(pb, sol, y)
    # without the obstacle the path goes through it: the constraint matters
    free = ikkt.MotionProblem(robot, T=40, tau=pb.tau)
    free.add_cost(JointAcceleration(robot), param="transition")
    free.add_eq(FramePosition(robot, HAND, target="target"), "final")
    sol_free = ikkt.optimize(free, y=y)
    g = pb.evaluate(sol_free.x, y).of_kind("ineq")[0].value
    assert g.max() > 1e-2


def test_warm_start_converges_immediately(robot: ikkt.Robot) -> None:
    pb, y = reach_problem(T=30, robot=robot)
    sol = ikkt.optimize(pb, y=y, options=TIGHT)
    again = ikkt.optimize(pb, y=y, init=sol.x, multipliers=sol.multipliers, options=TIGHT)
    assert again.converged
    assert again.iterations <= 3 < sol.iterations
    np.testing.assert_allclose(again.x, sol.x, atol=1e-5)


def test_pr2_arm_with_continuous_joints() -> None:
    robot = pr2_right_arm()
    pb = ikkt.MotionProblem(robot, T=20, tau=0.1)
    pb.add_cost(JointAcceleration(robot))
    target = robot.frame_pose(robot.home + 0.3, "r_gripper_tool_frame")[0]
    pb.add_eq(FramePosition(robot, "r_gripper_tool_frame", target=target), "final")
    pb.add_ineq(JointLimits(robot))
    sol = ikkt.optimize(pb, options=TIGHT)
    assert sol.converged, sol.reason
    p, _ = robot.frame_pose(sol.x[-1], "r_gripper_tool_frame")
    assert np.linalg.norm(p - target) < 1e-6
    check_kkt(pb, sol)


def test_prefix_with_initial_velocity(robot: ikkt.Robot) -> None:
    v0 = np.full(robot.n, 0.05)
    prefix = np.stack([robot.home - v0, robot.home])
    pb = ikkt.MotionProblem(robot, T=8, tau=0.1, prefix=prefix)
    pb.add_cost(JointAcceleration(robot))
    sol = ikkt.optimize(pb, options=TIGHT)
    # with only an acceleration cost the robot keeps its velocity: x_t = home + t·v0
    expect = robot.home + np.arange(1, 9)[:, None] * v0
    np.testing.assert_allclose(sol.x, expect, atol=1e-8)


def test_velocity_order_one(robot: ikkt.Robot) -> None:
    pb = ikkt.MotionProblem(robot, T=10, tau=0.1, order=1)
    pb.add_cost(JointVelocity(robot))
    goal = robot.home + 0.2
    pb.add_eq(JointPosition(robot, target=goal), "final")
    sol = ikkt.optimize(pb, options=TIGHT)
    assert sol.converged
    # minimum-velocity path between fixed ends is a straight line
    expect = robot.home + np.linspace(0.1, 1.0, 10)[:, None] * 0.2
    np.testing.assert_allclose(sol.x, expect, atol=1e-8)


def test_infeasible_problem_is_reported_not_raised(robot: ikkt.Robot) -> None:
    pb = ikkt.MotionProblem(robot, T=5, tau=0.1)
    pb.add_cost(JointAcceleration(robot))
    pb.add_eq(JointPosition(robot, target=robot.home), "final", name="here")
    pb.add_eq(JointPosition(robot, target=robot.home + 0.5), "final", name="there")
    sol = ikkt.optimize(
        pb, options=ikkt.OptimizerOptions(termination=ikkt.Termination(max_outer=20))
    )
    assert not sol.converged
    assert "here" in sol.reason and "there" in sol.reason
    assert sol.max_violation > 0.1


def test_an_infeasible_stop_says_what_is_known(robot: ikkt.Robot) -> None:
    """The penalties at their cap with constraints violated is a local dead end, not a proof
    that no feasible point exists: the reason says so and what to try, names the violated
    terms, and still starts with "infeasible" (what programs read)."""
    pb = ikkt.MotionProblem(robot, T=5, tau=0.1)
    pb.add_cost(JointAcceleration(robot))
    pb.add_eq(JointPosition(robot, target=robot.home), "final", name="here")
    pb.add_eq(JointPosition(robot, target=robot.home + 0.5), "final", name="there")
    sol = ikkt.optimize(pb)
    assert not sol.converged
    assert sol.reason.startswith("infeasible: no feasible point found (locally infeasible: ")
    assert "the penalties reached their cap" in sol.reason
    assert "may still have feasible points elsewhere" in sol.reason
    assert "try another start (init)" in sol.reason
    assert "violated constraint terms: " in sol.reason and "here (violation" in sol.reason
    assert sol.summary().startswith(f"NOT converged: {sol.reason}")


def test_solution_reports_terms(robot: ikkt.Robot) -> None:
    pb, y = reach_problem(T=20, robot=robot)
    sol = ikkt.optimize(pb, y=y)
    assert set(sol.cost_terms) == {"transition"}
    assert set(sol.multipliers) == {"reach", "obstacle", "joint_limits"}
    assert sol.multipliers["reach"].shape == (1, 3)
    assert sol.multipliers["obstacle"].shape == (20, 4)
    assert sol.x.shape == (20, 7)
    assert "converged" in sol.summary()
    s = pb.structure()
    assert s.N == 140 and s.bandwidth == 20
    assert s.rows == {"cost": 140, "eq": 3, "ineq": 20 * 4 + 20 * 14}


# ---------------------------------------------------------------- errors
def test_bad_solve_arguments(robot: ikkt.Robot) -> None:
    pb, y = reach_problem(T=10, robot=robot)
    with pytest.raises(ikkt.MissingEnvironmentError, match="obstacle"):
        ikkt.optimize(pb, y={"target": y["target"]})
    with pytest.raises(ikkt.InvalidInputError, match="target"):
        ikkt.optimize(pb, y={**y, "target": [0.1, np.nan, 0.2]})
    with pytest.raises(ikkt.InvalidInputError, match="shape"):
        ikkt.optimize(pb, y={**y, "target": [0.1, 0.2]})
    with pytest.raises(ikkt.InvalidInputError, match="numeric"):
        ikkt.optimize(pb, y={**y, "target": "the cup"})
    with pytest.raises(ikkt.InvalidInputError, match="mapping"):
        ikkt.optimize(pb, y=[0.1, 0.2, 0.3])  # type: ignore[arg-type]
    assert ikkt.optimize(pb, y={**y, "unused": "label"}).converged  # extras are ignored
    with pytest.raises(ikkt.UnknownParameterError, match="trans"):
        ikkt.optimize(pb, theta={"trans": 1.0}, y=y)
    with pytest.raises(ikkt.InvalidInputError, match="init"):
        ikkt.optimize(pb, y=y, init=np.zeros((9, 7)))
    with pytest.raises(ikkt.InvalidInputError, match="theta must be"):
        ikkt.optimize(pb, theta=[-1.0], y=y)
    with pytest.raises(ikkt.UnknownJointError, match="panda_joint9"):
        JointPosition(robot, joints=["panda_joint9"])


def test_an_all_zero_theta_is_refused(robot: ikkt.Robot) -> None:
    """θ = 0 on every parameter leaves no cost: optimize reported "converged", cost 0, for any
    motion meeting the constraints. The API refuses it, as the CLI does; a problem without
    cost parameters (a constraint-only solve) still solves."""
    pb, y = reach_problem(T=10, robot=robot)
    pb.add_cost(JointPosition(robot, target=robot.home), "all", param="posture")
    said = r"theta is zero for every parameter \(transition, posture\), so nothing is optimised"
    for zero in ({"transition": 0.0, "posture": 0.0}, [0.0, 0.0], np.zeros(2)):
        with pytest.raises(ikkt.InvalidInputError, match=said):
            ikkt.optimize(pb, zero, y)
    with pytest.raises(ikkt.InvalidInputError, match=said):
        ikkt.optimize_multistart(pb, [0.0, 0.0], y, [None])
    assert ikkt.optimize(pb, {"transition": 0.0, "posture": 1.0}, y).converged  # one is enough
    demo = ikkt.Demonstration.from_solution(pb, ikkt.optimize(pb, None, y), y, name="d")
    with pytest.raises(ikkt.InvalidInputError, match=r"thetas\['zero'\]: theta is zero"):
        ikkt.evaluate_generalisation(pb, [demo], [demo], frame=HAND, thetas={"zero": [0.0, 0.0]})
    bare = ikkt.MotionProblem(robot, T=10, tau=0.1, order=2)
    bare.add_eq(FramePosition(robot, HAND, target="target"), "final", name="reach")
    assert bare.parameters == () and ikkt.optimize(bare, None, y).converged


def test_multistart_keeps_the_lowest_cost_converged_run(robot: ikkt.Robot) -> None:
    pb, y = reach_problem(T=20, robot=robot)
    far = np.tile(robot.home + np.array([2.0, 0, 0, 0, 0, 0, 0]), (20, 1))
    runs = [ikkt.optimize(pb, y=y), ikkt.optimize(pb, y=y, init=far)]
    best = ikkt.optimize_multistart(pb, None, y, [None, far])
    assert best.converged
    assert best.cost == pytest.approx(min(r.cost for r in runs if r.converged))
    with pytest.raises(ikkt.InvalidInputError, match="at least one start"):
        ikkt.optimize_multistart(pb, None, y, [])


OPTION_GROUPS = {
    ikkt.Termination: {
        "max_iterations": [0, 1.5, True],
        "max_outer": [0],
        "max_inner": [-1],
        "stall_outer": [0],
        "tol_violation": [0.0, -1.0, float("nan"), float("inf"), "1e-6"],
        "tol_stationarity": [0.0, float("nan")],
        "acceptable_stationarity": [0.0],
        "inner_tol_max": [-1.0],
        "tol_step": [0.0],
    },
    ikkt.Penalty: {
        "init": [0.0, float("nan")],
        "growth": [1.0, 0.5],
        "shrink_ratio": [0.0, 1.0],
        "max": [0.0, 1e-4],  # below the default init (3e-3)
    },
    ikkt.Damping: {"init": [0.0, 1e9], "min": [0.0, -1.0], "max": [float("inf"), 1e-13]},
    ikkt.LineSearch: {
        "armijo": [0.0, 1.0],
        "max_backtracks": [0],
        "max_extrapolation": [0.5, float("nan")],
        "cap_at_release": [1, "yes"],
    },
    ikkt.Endgame: {
        "enabled": [1, "yes"],
        "max_rows": [0, 2.5],
        "patience": [0],
        "stall_step": [0.0, float("nan")],
        "retry_shrink": [0.0, 1.5],
    },
    ikkt.OptimizerOptions: {"active_tol": [0.0, -1.0], "termination": [{"max_outer": 3}]},
}


@pytest.mark.parametrize(
    "group,field,value",
    [(g, f, v) for g, fields in OPTION_GROUPS.items() for f, vals in fields.items() for v in vals],
    ids=lambda v: getattr(v, "__name__", repr(v)),
)
def test_every_option_field_is_validated(group: type, field: str, value: object) -> None:
    with pytest.raises(ikkt.InvalidInputError, match=f"{group.__name__}.{field}|{field}"):
        group(**{field: value})


def test_every_option_field_is_covered() -> None:
    import dataclasses

    for group, cases in OPTION_GROUPS.items():
        names = {f.name for f in dataclasses.fields(group)}
        if group is ikkt.OptimizerOptions:
            names -= {"penalty", "damping", "line_search", "endgame"}  # as termination
        assert names == set(cases), group.__name__


def test_options_are_frozen_and_replaceable() -> None:
    import dataclasses

    opt = ikkt.OptimizerOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.active_tol = 1.0  # type: ignore[misc]
    tight = ikkt.OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-9)
    assert tight.termination.tol_violation == 1e-10
    assert tight.termination.tol_stationarity == 1e-9
    with pytest.raises(ikkt.InvalidInputError, match="options must be OptimizerOptions"):
        ikkt.optimize(
            ikkt.MotionProblem(ikkt.robots.panda(), T=3),
            options={"max_outer": 3},  # type: ignore[arg-type]
        )


def test_extrapolation_stops_where_an_active_row_is_released(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``LineSearch(cap_at_release=True)``: an extrapolated step never goes beyond the length
    at which an obstacle row active at the full step leaves the active set (linear model
    between α = 0 and 1). Extrapolating past it carries contact points off the obstacle, and
    the next full step drives them back in: on the reaching problem from rest at T = 200 the
    cap saves iterations, to the same solution (from other starts it can cost iterations,
    hence off by default)."""
    from ikkt.solve import gauss_newton

    seen: list[float] = []
    release = gauss_newton._release

    def recorded(*args: object) -> float:
        seen.append(release(*args))  # type: ignore[arg-type]
        return seen[-1]

    accepted: list[tuple[float, float]] = []
    search = gauss_newton.line_search

    def searched(*args):  # type: ignore[no-untyped-def]
        before = len(seen)
        out = search(*args)
        if out is not None and out[1] > 1.0 and len(seen) > before:
            accepted.append((out[1], seen[-1]))
        return out

    monkeypatch.setattr(gauss_newton, "_release", recorded)
    monkeypatch.setattr(gauss_newton, "line_search", searched)
    pb, y = reach_problem(200)
    capped = ikkt.optimize(
        pb, y=y, options=ikkt.OptimizerOptions(line_search=ikkt.LineSearch(cap_at_release=True))
    )
    assert capped.converged
    assert accepted and all(a <= r for a, r in accepted)
    assert any(a == r for a, r in accepted)  # the cap decided some extrapolated steps
    free = ikkt.optimize(pb, y=y)  # the default: no cap
    assert free.converged and np.max(np.abs(free.x - capped.x)) < 1e-6
    assert capped.iterations < free.iterations  # 38 against 44 when written
