"""The new forward peers are the same problem as ikkt's and reach the same solution.

KOMO in rai's tutorial form (needs ``robotic``), crocoddyl + mim-solvers (needs crocoddyl
3.2.1 with the pinocchio its wheel is built against, pin 4.0.0: otherwise a named skip),
CasADi + IPOPT (needs ``casadi``), the least-squares KKT measure and the status rules.
Small horizons (T = 10), one run each; no wall-clock assertions.
"""

from __future__ import annotations

import numpy as np
import pytest

from ikkt import optimize
from ikkt.bench import peer_rows
from ikkt.bench.peer_kkt import kkt_ls, least_squares_multipliers
from ikkt.bench.peers import PeerDependencyError, kkt_measures
from ikkt.experiments.reach import reach_problem

T = 10


@pytest.fixture(scope="module")
def reach() -> tuple:
    pb, y = reach_problem(T=T)
    return pb, y, optimize(pb, None, y)


def test_least_squares_kkt_matches_ikkts_own_multipliers(reach: tuple) -> None:
    pb, y, sol = reach
    own = kkt_measures(pb, y, sol.x, sol.multipliers)
    ls = kkt_ls(pb, y, sol.x)
    # the best multipliers can only make the residual smaller (∞- vs 2-norm: allow 2×)
    assert ls["kkt_rel_ls"] <= 2 * own["kkt_rel"] + 1e-12
    assert ls["kkt_rel_ls"] < 1e-6
    assert ls["max_violation"] == pytest.approx(own["max_violation"])
    mult = least_squares_multipliers(pb, y, sol.x)
    assert np.all(mult["obstacle"] >= 0) and np.any(mult["obstacle"] > 0)
    # a feasible point that is not a minimum fails the measure
    bent = sol.x.copy()
    bent[T // 2] += 0.05
    assert kkt_ls(pb, y, bent)["kkt_rel_ls"] > 1e-2


def test_status_rules() -> None:
    ok = peer_rows.set_status({"ratio_to_ikkt": 4.0}, True, 1e-6)
    assert ok["status"] == "ok" and ok["ikkt_over_peer"] == pytest.approx(0.25)
    failed = peer_rows.set_status({"ratio_to_ikkt": 400.0}, False, 1e-6)
    assert failed["status"] == "failed" and failed["ratio_to_ikkt"] is None
    other = peer_rows.set_status({"ratio_to_ikkt": 2.0}, True, 3.0)
    assert other["status"] == "other_minimum" and other["ratio_to_ikkt"] is None


def test_komo_convergence_rule() -> None:
    pytest.importorskip("robotic", reason="KOMO needs `pip install -e '.[bench]'` and liblapack3")
    from ikkt.bench.peer_komo_tutorial import KOMO_STOP_EVALS, komo_converged

    assert komo_converged(True, 90, 1e-9)
    assert not komo_converged(True, KOMO_STOP_EVALS, 1e-9)  # stopped on its budget
    assert not komo_converged(True, 90, 0.03)  # "feasible" with a 3 cm violation
    assert not komo_converged(False, 90, 1e-9)


def test_missing_peer_gives_a_skipped_row(monkeypatch: pytest.MonkeyPatch) -> None:
    from ikkt.bench import peer_casadi, peer_crocoddyl, peer_komo_tutorial

    def missing(*args: object, **kwargs: object) -> list:
        raise PeerDependencyError("no such peer here; install it with pip")

    monkeypatch.setattr(peer_komo_tutorial, "forward_komo_configs", lambda *a, **k: [])
    monkeypatch.setattr(peer_crocoddyl, "forward_crocoddyl", missing)
    monkeypatch.setattr(peer_casadi, "forward_casadi", missing)
    rows = peer_rows.peer_rows(quick=True)
    assert {r["tool"] for r in rows} == {"crocoddyl-csqp", "casadi-ipopt"}
    for r in rows:
        assert r["status"] == "skipped" and r["median_s"] is None
        assert "install it" in r["reason"]


def test_trajectory_mapping_to_crocoddyl_is_eulers(reach: tuple) -> None:
    from ikkt.bench.peer_crocoddyl import from_crocoddyl, to_crocoddyl

    pb, y, sol = reach
    xs, us = to_crocoddyl(pb, sol.x)
    assert len(xs) == T + 1 and len(us) == T
    np.testing.assert_allclose(from_crocoddyl(xs, pb.n), sol.x)
    for k in range(T):  # semi-implicit Euler: v+ = v + τu, q+ = q + τv+
        v1 = xs[k][pb.n :] + pb.tau * us[k]
        np.testing.assert_allclose(xs[k + 1][pb.n :], v1, atol=1e-9)
        np.testing.assert_allclose(xs[k + 1][: pb.n], xs[k][: pb.n] + pb.tau * v1, atol=1e-12)
    ev = pb.evaluate(sol.x, y)
    acc = next(te.value for te in ev.terms if te.term.kind == "cost")
    np.testing.assert_allclose(np.array(us), acc, atol=1e-8)  # u_k = a_{k+1}


def test_komo_tutorial_is_the_same_problem(reach: tuple) -> None:
    pytest.importorskip("robotic", reason="KOMO needs `pip install -e '.[bench]'` and liblapack3")
    from ikkt.bench import peer_komo_tutorial as kt
    from ikkt.bench import peers

    pb, y, sol = reach
    kp = kt.komo_tutorial(pb, y)
    c = kt.cost_factor(pb, kp)
    assert c == pytest.approx(16.0 / T)  # (√τ_K (τ/τ_K)²)² with τ = 2/T, τ_K = 1/T
    x = pb.initial_trajectory() + 0.1 * np.random.default_rng(1).standard_normal((T, pb.n))
    assert peers.komo_cost(kp, x) == pytest.approx(c * pb.evaluate(x, y).cost(), rel=1e-12)
    align = peers.komo_alignment(pb, y, kp, x)  # constraint rows compared as 10 × ikkt's
    assert align["alignment_value_diff"] < 1e-9 and align["alignment_jacobian_diff"] < 1e-9
    kr = kt.solve_komo_configured(kp, pb.initial_trajectory(), 1e-8, kt.TUTORIAL_OPTIONS, 10 / c)
    assert np.max(np.abs(kr.x - sol.x)) <= 1e-4
    assert kkt_ls(pb, y, kr.x)["kkt_rel_ls"] < 1e-5
    # KOMO's duals, rescaled by 10/c, are ikkt's multipliers
    np.testing.assert_allclose(kr.multipliers["reach"], sol.multipliers["reach"], rtol=1e-3)


def test_crocoddyl_is_the_same_problem_and_reaches_the_same_solution(reach: tuple) -> None:
    from ikkt.bench import peer_crocoddyl as pc

    try:
        pc.import_crocoddyl()
    except PeerDependencyError as exc:
        pytest.skip(f"crocoddyl peer unavailable: {exc}")
    pb, y, sol = reach
    cp = pc.crocoddyl_reach(pb, y)
    assert cp.cost_factor == pytest.approx(pb.tau / 2)
    x = pb.initial_trajectory() + 0.1 * np.random.default_rng(2).standard_normal((T, pb.n))
    al = pc.alignment(pb, y, cp, x)
    assert al["alignment_cost_total_rel"] < 1e-12
    assert al["alignment_gap"] < 1e-12  # the Euler mapping is exact
    for key in ("obstacle", "reach", "limits"):
        assert al[f"alignment_{key}_diff"] < 1e-12, key
    x_init = pc.interpolated_init(pb, y)
    r = pc.solve_csqp(cp, pc.to_crocoddyl(pb, x_init), pc.CSQP_CONFIGS["tight"])
    s_init = optimize(pb, None, y, init=x_init)
    assert r.converged
    assert np.max(np.abs(r.x - s_init.x)) <= 1e-4
    assert kkt_ls(pb, y, r.x)["kkt_rel_ls"] < 1e-5


def test_ipopt_is_the_same_problem_and_reaches_the_same_solution(reach: tuple) -> None:
    ca = pytest.importorskip("casadi", reason="the IPOPT peer needs `pip install -e '.[bench]'`")
    from ikkt.bench import peer_casadi as pk

    pb, y, sol = reach
    q = ca.SX.sym("q", pb.n)
    frames = ["panda_hand_tcp", "panda_link5", "panda_link7"]
    fk = ca.Function("fk", [q], pk.frame_positions(ca, pb.robot.model, q, frames))
    x = pb.robot.home + 0.3
    for i, f in enumerate(frames):
        p = np.asarray(fk(x)[i]).ravel()
        np.testing.assert_allclose(p, pb.robot.frame_pose(x, f)[0], atol=1e-12)
    # at T = 10 IPOPT (like SLSQP) ends in another local minimum from rest; at T = 25 in ikkt's
    pb, y = reach_problem(T=25)
    sol = optimize(pb, None, y)
    cr = pk.casadi_reach(pb, y)
    r = pk.solve_ipopt(cr, pb.initial_trajectory())
    assert r.success
    assert np.max(np.abs(r.x - sol.x)) <= 1e-4
    assert kkt_ls(pb, y, r.x)["kkt_rel_ls"] < 1e-5
