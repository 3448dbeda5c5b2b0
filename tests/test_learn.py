"""Inverse KKT learning: recovery of θ*, identifiability, QP variants, noise, bad input, models."""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize

import ikkt
from ikkt.demos import Demonstration
from ikkt.errors import DemonstrationError, InvalidInputError, LearningError, UnknownParameterError
from ikkt.features import (
    CustomFeature,
    FrameLinearVelocity,
    FrameOrientation,
    FramePosition,
    FrameVectorAlignment,
    HalfSpace,
    JointAcceleration,
    JointLimits,
    JointPosition,
    JointVelocity,
    PlaneDistance,
)
from ikkt.learning import LearnedModel, LearnOptions, kkt_system, learn, relative_error
from ikkt.learning.qp import normalised_nnls, simplex_qp, sphere_qp
from ikkt.problem import MotionProblem

HAND = "panda_hand_tcp"
TIGHT = ikkt.OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-10)


# ------------------------------------------------------------------------- synthetic problems
def _pool(rob: ikkt.Robot, T: int) -> list[tuple[str, Callable[[MotionProblem], object]]]:
    """Candidate cost terms (name, adder); fixed weights balance their magnitudes."""
    J = rob.joint_names
    return [
        ("acc", lambda pb: pb.add_cost(JointAcceleration(rob), "all", param="acc", weight=1e-3)),
        ("vel", lambda pb: pb.add_cost(JointVelocity(rob), "all", param="vel", weight=0.1)),
        (
            "posture",
            lambda pb: pb.add_cost(
                JointPosition(rob, target=rob.home), "all", param="posture", weight=0.1
            ),
        ),
        (
            "wrist",
            lambda pb: pb.add_cost(
                JointPosition(rob, target=[0.5, 1.0], joints=J[5:7]), "all", param="wrist"
            ),
        ),
        (
            "via",
            lambda pb: pb.add_cost(
                FramePosition(rob, HAND, target="via"),
                range(T // 3, 2 * T // 3),
                param="via",
                weight=30,
            ),
        ),
        (
            "align",
            lambda pb: pb.add_cost(
                FrameVectorAlignment(rob, HAND, axis=[0, 0, 1], target=[0, 0, -1]),
                "all",
                param="align",
            ),
        ),
        (
            "orient",
            lambda pb: pb.add_cost(
                FrameOrientation(rob, HAND, target="R_goal"), "final", param="orient", weight=3.0
            ),
        ),
        (
            "hand_vel",
            lambda pb: pb.add_cost(
                FrameLinearVelocity(rob, HAND), "all", param="hand_vel", weight=0.3
            ),
        ),
        (
            "elbow",
            lambda pb: pb.add_cost(
                PlaneDistance(rob, "panda_link4", normal=[0, 0, 1], offset=1.0),
                "all",
                param="elbow",
            ),
        ),
        (
            "shoulder_vel",
            lambda pb: pb.add_cost(
                JointVelocity(rob, joints=J[:2]), "all", param="shoulder_vel", weight=0.3
            ),
        ),
    ]


def synthetic_problem(
    seed: int,
    T: int = 20,
    tau: float = 0.1,
    n_params: int | None = None,
    bogus: bool = False,
    rest_at_end: bool = False,
) -> MotionProblem:
    """A random Panda problem: 4–10 cost parameters, final-position equality (and optionally
    rest at the end), a floor the via-point cost pushes into (active inequality), joint limits.

    ``bogus`` adds a cost on the final hand position, which the equality fixes: unidentifiable.
    """
    rng = np.random.default_rng(seed)
    rob = ikkt.robots.panda()
    pb = MotionProblem(rob, T=T, tau=tau, order=2, name=f"synthetic{seed}")
    pool = _pool(rob, T)
    k = n_params or int(rng.integers(4, 11))
    chosen = [0, 4] + [int(i) for i in rng.permutation(np.arange(1, len(pool))) if i != 4]
    for i in sorted(chosen[:k]):
        pool[i][1](pb)
    if bogus:
        pb.add_cost(FramePosition(rob, HAND, target="other"), "final", param="bogus")
    pb.add_eq(FramePosition(rob, HAND, target="target"), "final", name="reach")
    if rest_at_end:
        pb.add_eq(JointVelocity(rob), "final", name="rest")
    pb.add_ineq(HalfSpace(rob, HAND, normal=[0, 0, 1], offset="floor"), "all", name="floor")
    pb.add_ineq(JointLimits(rob), "all")
    return pb


def environments(pb: MotionProblem, rng: np.random.Generator, D: int) -> list[dict]:
    """D environments: targets on the floor, via points below it, goal orientations."""
    p0, R0 = pb.robot.frame_pose(pb.robot.home, HAND)
    ys = []
    for _ in range(D):
        a = rng.uniform(-0.6, 0.6)
        rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        ys.append(
            {
                "target": p0 + np.array([rng.uniform(0, 0.15), rng.uniform(-0.3, 0.3), -0.22]),
                "via": p0 + np.array([rng.uniform(0.05, 0.2), rng.uniform(-0.15, 0.15), -0.8]),
                "floor": np.array([p0[2] - 0.22]),
                "other": p0 + rng.normal(size=3) * 0.2,
                "R_goal": rz @ R0,
            }
        )
    return ys


def make_demos(
    pb: MotionProblem, theta: dict[str, float], ys: list[dict], options=TIGHT
) -> tuple[list[Demonstration], list[ikkt.Solution]]:
    demos, sols = [], []
    for i, y in enumerate(ys):
        sol = ikkt.optimize(pb, theta, y, options=options)
        assert sol.converged, sol.reason
        sols.append(sol)
        demos.append(Demonstration.from_solution(pb, sol, y, name=f"demo{i}"))
    return demos, sols


def random_theta(pb: MotionProblem, rng: np.random.Generator) -> dict[str, float]:
    return dict(zip(pb.parameters, rng.uniform(0.3, 1.0, len(pb.parameters)), strict=True))


@pytest.fixture(scope="module")
def basic():
    """A 7-parameter problem with the unidentifiable ``bogus`` term, and 4 exact demos."""
    pb = synthetic_problem(1, n_params=7, bogus=True)
    rng = np.random.default_rng(11)
    theta = random_theta(pb, rng)
    demos, sols = make_demos(pb, theta, environments(pb, rng, 4))
    return pb, theta, demos, sols


# ------------------------------------------------------------------------- acceptance: recovery
@pytest.mark.parametrize(
    ("seed", "bogus", "rest"),
    [(0, True, True), (2, False, False), (3, False, True), (5, True, False)],
)
def test_recovers_theta_on_random_problems(seed: int, bogus: bool, rest: bool) -> None:
    pb = synthetic_problem(seed, bogus=bogus, rest_at_end=rest)
    assert 4 <= len(pb.parameters) - bogus <= 10
    rng = np.random.default_rng(100 + seed)
    theta = random_theta(pb, rng)
    demos, sols = make_demos(pb, theta, environments(pb, rng, 4))
    assert all(s.active["floor"].sum() >= 2 for s in sols), "the floor must be active"
    res = learn(pb, demos)
    if bogus:
        assert res.unidentifiable == ["bogus"]
    else:
        assert res.unidentifiable == []
    learned = res.theta_identifiable()
    assert set(learned) == set(pb.parameters) - {"bogus"}
    err = relative_error(learned, theta, list(learned))
    assert max(err.values()) <= 1e-4, err
    for d in res.demos:
        assert d.kkt_relative_after < 1e-6 < d.kkt_relative_before
        assert d.n_active >= 3 + 2
        if rest:  # the floor row at T is implied by reach + rest: redundant
            assert d.n_redundant >= 1


def test_unidentifiable_parameter_named_and_not_fitted(basic) -> None:
    pb, theta, demos, _ = basic
    res = learn(pb, demos)
    rep = res.identifiability
    assert res.unidentifiable == ["bogus"]
    assert res.identifiable["bogus"] is False
    assert "constraints explain" in rep.reasons["bogus"]
    assert rep.excitation["bogus"] < 1e-9
    assert res.theta["bogus"] == 0.0
    assert "bogus" not in rep.fitted
    assert "NOT identifiable" in res.summary() and "bogus" in rep.summary()
    err = relative_error(res.theta_identifiable(), theta, list(res.theta_identifiable()))
    assert max(err.values()) <= 1e-4


@pytest.fixture(scope="module")
def twins():
    """A problem with two parameters on the same feature, and demos for a random θ*."""
    pb = synthetic_problem(2, n_params=5)
    pb.add_cost(JointVelocity(pb.robot), "all", param="vel_twin_a", weight=0.1)
    pb.add_cost(JointVelocity(pb.robot), "all", param="vel_twin_b", weight=0.1)
    rng = np.random.default_rng(5)
    theta = random_theta(pb, rng)
    demos, _ = make_demos(pb, theta, environments(pb, rng, 4))
    return pb, theta, demos


def test_tradeoff_between_identical_terms_is_reported(twins) -> None:
    """Two parameters on the same feature: only their sum is determined."""
    pb, theta, demos = twins
    res = learn(pb, demos)
    assert set(res.unidentifiable) >= {"vel_twin_a", "vel_twin_b"}
    direction = res.identifiability.directions[0]
    assert direction["vel_twin_a"] == pytest.approx(-direction["vel_twin_b"], rel=1e-6)
    learned = res.theta_identifiable()
    assert "vel_twin_a" not in learned
    err = relative_error(learned, theta, list(learned))
    assert max(err.values()) <= 1e-4
    # the sum of the twins is determined (ratios to the identifiable parameters)
    ref = next(iter(learned))
    twin_sum = (res.theta["vel_twin_a"] + res.theta["vel_twin_b"]) / res.theta[ref]
    true_sum = (theta["vel_twin_a"] + theta["vel_twin_b"]) / theta[ref]
    assert twin_sum == pytest.approx(true_sum, rel=1e-4)


# ------------------------------------------------------------------------- the KKT data
def test_kkt_system_matches_dense_formulas(basic) -> None:
    """Q_d = 4(MᵀM − (UᵀM)ᵀ(UᵀM)) with U an orthonormal basis of range(J_cᵀ), M = Jᵀdiag(Φ)A."""
    pb, theta, demos, _ = basic
    d = demos[0]
    kk = kkt_system(pb, d, LearnOptions())
    assert kk.phi is not None and kk.jacobian is not None and kk.M is not None
    A = pb.param_matrix()
    M_ref = kk.jacobian.T @ (kk.phi[:, None] * A.toarray())
    np.testing.assert_allclose(kk.M, M_ref, rtol=1e-12, atol=1e-12 * np.abs(M_ref).max())
    # ∇f = 2 M θ equals the optimizer's cost gradient
    ev = pb.evaluate(d.x, d.y)
    w = pb.weights(theta)
    grad = 2 * ev.jacobian("cost").T @ (w * ev.values("cost"))
    np.testing.assert_allclose(2 * kk.M @ pb.theta_vector(theta), grad, rtol=1e-10, atol=1e-12)
    assert kk.jc is not None
    U = sla.orth(kk.jc.T.toarray(), rcond=1e-8)
    UM = U.T @ kk.M
    Q_ref = 4 * (kk.M.T @ kk.M - UM.T @ UM)
    scale = np.abs(kk.gram).max()
    np.testing.assert_allclose(kk.Q, Q_ref, atol=1e-9 * scale)
    dense = kkt_system(pb, d, LearnOptions(projection="dense"))
    np.testing.assert_allclose(dense.Q, kk.Q, atol=1e-10 * scale)


def test_redundant_rows_give_the_same_projection() -> None:
    """Reach + rest make the floor row at T redundant: the banded path drops it."""
    pb = synthetic_problem(3, rest_at_end=True)
    rng = np.random.default_rng(3)
    theta = random_theta(pb, rng)
    demos, _ = make_demos(pb, theta, environments(pb, rng, 1))
    kk = kkt_system(pb, demos[0])
    assert kk.redundant.sum() >= 1
    dense = kkt_system(pb, demos[0], LearnOptions(projection="dense"))
    assert int((~dense.redundant).sum()) == int((~kk.redundant).sum())
    np.testing.assert_allclose(dense.Q, kk.Q, atol=1e-10 * np.abs(kk.gram).max())


def test_multipliers_match_the_optimizer(basic) -> None:
    """λ_d(θ̂) equals the forward solver's multipliers (θ scaled to Σθ = 1)."""
    pb, theta, _, _ = basic
    rng = np.random.default_rng(21)
    ys = environments(pb, rng, 3)
    for y in ys:  # target above the floor: no redundant rows, unique multipliers
        y["target"] = y["target"] + np.array([0.0, 0.0, 0.05])
    demos, sols = make_demos(pb, theta, ys)
    res = learn(pb, demos)
    total = sum(theta[p] for p in pb.parameters if p != "bogus")
    scale = res.theta["acc"] / (theta["acc"] / total)
    for d, sol in zip(res.demos, sols, strict=True):
        assert d.n_redundant == 0
        for name, lam in sol.multipliers.items():
            # the solution's bogus weight is absorbed by the reach multiplier: compare floor
            if name == "floor":
                act = d.active[name]
                ref = lam / total * scale
                np.testing.assert_allclose(
                    d.multipliers[name][act], ref[act], rtol=1e-5, atol=1e-8 * np.abs(ref).max()
                )
                assert np.all(d.multipliers[name][~act] == 0)


# ------------------------------------------------------------------------- QP solvers
def _enumerate_simplex(Q: np.ndarray) -> float:
    """Reference: min θᵀQθ on the simplex by enumerating supports (KKT of each face)."""
    p = Q.shape[0]
    best = np.inf
    for k in range(1, p + 1):
        for S in itertools.combinations(range(p), k):
            idx = list(S)
            K = np.zeros((k + 1, k + 1))
            K[:k, :k] = 2 * Q[np.ix_(idx, idx)]
            K[:k, k] = 1
            K[k, :k] = 1
            rhs = np.zeros(k + 1)
            rhs[k] = 1
            sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
            th = sol[:k]
            if np.all(th >= -1e-12):
                full = np.zeros(p)
                full[idx] = th
                best = min(best, float(full @ Q @ full))
    return best


def _enumerate_sphere(Q: np.ndarray) -> float:
    """Reference: min θᵀQθ over θ ≥ 0, ‖θ‖ = 1: best non-negative eigenvector of a face."""
    p = Q.shape[0]
    best = np.inf
    for k in range(1, p + 1):
        for S in itertools.combinations(range(p), k):
            idx = list(S)
            w, V = np.linalg.eigh(Q[np.ix_(idx, idx)])
            for j in range(k):
                v = V[:, j] * np.sign(V[:, j].sum() or 1.0)
                if np.all(v >= -1e-12):
                    full = np.zeros(p)
                    full[idx] = np.maximum(v, 0)
                    full /= np.linalg.norm(full)
                    best = min(best, float(full @ Q @ full))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_simplex_qp_is_exact(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = int(rng.integers(2, 7))
    R = rng.normal(size=(int(rng.integers(1, p + 2)), p))  # possibly rank deficient
    R[:, 0] *= 1e3  # badly scaled columns
    Q = R.T @ R
    th = simplex_qp(R)
    assert np.all(th >= 0) and th.sum() == pytest.approx(1.0, abs=1e-12)
    ref = _enumerate_simplex(Q)
    assert th @ Q @ th <= ref + 1e-9 * np.abs(Q).max()
    slsqp = minimize(
        lambda t: t @ Q @ t,
        np.ones(p) / p,
        jac=lambda t: 2 * Q @ t,
        bounds=[(0, None)] * p,
        constraints=[{"type": "eq", "fun": lambda t: t.sum() - 1}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert th @ Q @ th <= slsqp.fun + 1e-9 * np.abs(Q).max()


def test_normalised_nnls_handles_cones() -> None:
    """z ≥ 0 with only some coordinates normalised (the joint (θ, λ) structure)."""
    rng = np.random.default_rng(0)
    B = rng.normal(size=(6, 5))
    c = np.array([1.0, 1.0, 0.0, 0.0, 0.0])
    z = normalised_nnls(B, c)
    assert np.all(z >= 0) and c @ z == pytest.approx(1.0)
    res = minimize(
        lambda t: np.sum((B @ t) ** 2),
        np.full(5, 0.5),
        bounds=[(0, None)] * 5,
        constraints=[{"type": "eq", "fun": lambda t: c @ t - 1}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    assert np.sum((B @ z) ** 2) <= res.fun + 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_sphere_qp_finds_the_global_minimum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = 5
    X = rng.normal(size=(p, p))
    Q = X @ X.T + rng.normal(size=(p, p)) * 0.1
    Q = 0.5 * (Q + Q.T)
    Q -= min(0.0, np.linalg.eigvalsh(Q)[0]) * np.eye(p)  # PSD
    th = sphere_qp(Q)
    assert np.all(th >= 0) and np.linalg.norm(th) == pytest.approx(1.0)
    assert th @ Q @ th <= _enumerate_sphere(Q) + 1e-9 * np.abs(Q).max()


def test_sphere_variant_recovers_theta(basic) -> None:
    pb, theta, demos, _ = basic
    res = learn(pb, demos, LearnOptions(method="sphere"))
    assert res.method == "sphere" and sum(res.theta.values()) == pytest.approx(1.0)
    err = relative_error(res.theta_identifiable(), theta, list(res.theta_identifiable()))
    assert max(err.values()) <= 1e-4


def test_joint_qp_recovers_theta_with_nonnegative_multipliers(basic) -> None:
    pb, theta, demos, _ = basic
    res = learn(pb, demos, LearnOptions(method="joint"))
    err = relative_error(res.theta_identifiable(), theta, list(res.theta_identifiable()))
    assert max(err.values()) <= 1e-4
    for d in res.demos:
        assert d.negative_multipliers == 0 and d.min_inequality_multiplier >= 0
        assert d.kkt_relative_after < 1e-6


def test_joint_qp_respects_the_sign_where_the_closed_form_does_not(basic) -> None:
    """Noise and a generous active set (rows 0.07 m from contact count as active): the closed
    form gives some λ < 0; the joint QP never does, at a higher loss."""
    pb, _, demos, _ = basic
    rng = np.random.default_rng(2)
    noisy = [d.copy(x=d.x + 3e-4 * rng.normal(size=d.x.shape)) for d in demos]
    opts = {"active_tol": 0.15}
    closed = learn(pb, noisy, LearnOptions(**opts))
    joint = learn(pb, noisy, LearnOptions(method="joint", **opts))
    assert sum(d.negative_multipliers for d in closed.demos) > 0
    assert all(d.negative_multipliers == 0 for d in joint.demos)
    # the joint problem is the closed form with extra constraints: its loss is not lower
    assert joint.objective >= closed.objective * (1 - 1e-9)


# ------------------------------------------------------------------------- noise / imperfection
@pytest.fixture(scope="module")
def slow_problem():
    """τ = 0.2 s (a 4 s motion) and 8 demonstrations, for the noise tests."""
    pb = synthetic_problem(1, T=20, tau=0.2, n_params=7)
    rng = np.random.default_rng(101)
    theta = random_theta(pb, rng)
    demos, _ = make_demos(pb, theta, environments(pb, rng, 8))
    return pb, theta, demos


def _noisy_error(pb, theta, demos, sigma: float, seed: int = 7) -> float:
    rng = np.random.default_rng(seed)
    noisy = [d.copy(x=d.x + sigma * rng.normal(size=d.x.shape)) for d in demos]
    res = learn(pb, noisy, LearnOptions(active_tol=max(1e-4, 3 * sigma)))
    assert res.unidentifiable == []
    return max(relative_error(res.theta, theta).values())


def test_noise_degrades_the_estimate_gradually(slow_problem) -> None:
    pb, theta, demos = slow_problem
    errors = [_noisy_error(pb, theta, demos, s) for s in (1e-6, 1e-5, 1e-4, 1e-3)]
    assert errors[0] < 1e-4  # no cliff at small noise
    assert errors[1] < 1e-3
    assert errors[2] < 2e-2
    assert errors[3] < 0.5  # moderate at σ = 1e-3 rad (measured ≈ 0.2)
    assert errors[0] < errors[2] < errors[3]


def test_demos_from_a_loose_solver_give_a_sensible_theta(basic) -> None:
    """Demonstrations solved to 1e-4 only: the error follows the solver's tolerance."""
    pb, theta, _, _ = basic
    rng = np.random.default_rng(11)
    loose = ikkt.OptimizerOptions.with_tolerances(violation=1e-4, stationarity=1e-4)
    demos, _ = make_demos(pb, theta, environments(pb, rng, 4), options=loose)
    res = learn(pb, demos, LearnOptions(active_tol=1e-3))
    assert res.unidentifiable == ["bogus"]
    err = relative_error(res.theta_identifiable(), theta, list(res.theta_identifiable()))
    assert 1e-7 < max(err.values()) < 2e-3  # measured 1.8e-4
    assert all(d.kkt_relative_after < 0.1 * d.kkt_relative_before for d in res.demos)


# ------------------------------------------------------------------------- bad input
def test_bad_demonstrations_are_named(basic) -> None:
    pb, _, demos, _ = basic
    d = demos[0]
    with pytest.raises(DemonstrationError, match="T=19.*T=20"):
        learn(pb, [demos[1], d.copy(x=d.x[:-1], tau=None)])
    with pytest.raises(DemonstrationError, match="6 columns"):
        learn(pb, [d.copy(x=d.x[:, :6], prefix=None, joint_names=None)])
    bad = d.x.copy()
    bad[3, 2] = np.nan
    with pytest.raises(DemonstrationError, match="NaN"):
        learn(pb, [d.copy(x=bad)])
    y = dict(d.y)
    del y["via"]
    with pytest.raises(DemonstrationError, match="via"):
        learn(pb, [d.copy(y=y)])
    with pytest.raises(LearningError, match="no demonstrations"):
        learn(pb, [])


def test_bad_options_and_parameter_names(basic) -> None:
    pb, _, demos, _ = basic
    with pytest.raises(UnknownParameterError, match="nonexistent"):
        learn(pb, demos, LearnOptions(exclude=("nonexistent",)))
    with pytest.raises(InvalidInputError, match="method"):
        learn(pb, demos, LearnOptions(method="newton"))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="active_tol"):
        learn(pb, demos, LearnOptions(active_tol=float("nan")))


def test_excluded_parameter_is_held_at_zero(basic) -> None:
    pb, _, demos, _ = basic
    res = learn(pb, demos, LearnOptions(exclude=("elbow",)))
    assert res.theta["elbow"] == 0.0 and "elbow" in res.unidentifiable
    assert "excluded" in res.identifiability.reasons["elbow"]


def test_problem_without_cost_parameters() -> None:
    rob = ikkt.robots.panda()
    pb = MotionProblem(rob, T=5, tau=0.1)
    pb.add_eq(JointPosition(rob, target=rob.home), "final")
    demo = Demonstration(np.tile(rob.home, (5, 1)))
    with pytest.raises(LearningError, match="no cost parameters"):
        learn(pb, [demo])


def test_all_zero_features_are_an_error(basic) -> None:
    pb0, _, demos, _ = basic
    pb = synthetic_problem(1, n_params=7, bogus=True)
    zero = CustomFeature(pb.robot, lambda w, env: np.zeros(2), dim=2, name="zero")
    pb.add_cost(zero, "all", param="silent")
    with pytest.raises(LearningError, match="silent"):
        learn(pb, demos)
    res = learn(pb, demos, LearnOptions(zero_features="report"))
    assert "silent" in res.unidentifiable and res.theta["silent"] == 0.0
    assert "zero" in res.identifiability.reasons["silent"]


def test_no_information_is_an_error_not_uniform(basic) -> None:
    """Only a cost the equality fixes: Q = 0, which must not give θ = uniform."""
    _, _, demos, _ = basic
    rob = ikkt.robots.panda()
    pb = MotionProblem(rob, T=20, tau=0.1)
    pb.add_cost(FramePosition(rob, HAND, target="other"), "final", param="bogus")
    pb.add_cost(FramePosition(rob, HAND, target="via"), "final", param="bogus2")
    pb.add_eq(FramePosition(rob, HAND, target="target"), "final", name="reach")
    with pytest.raises(LearningError, match="no information"):
        learn(pb, demos)


# ------------------------------------------------------------------------- learned models
def test_model_save_load_and_optimize(basic, tmp_path) -> None:
    pb, theta, demos, _ = basic
    res = learn(pb, demos)
    model = res.model(name="reach-model")
    path = model.save(tmp_path / "model.json")
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]  # no temporary files left
    data = json.loads(path.read_text())
    assert data["format"] == "ikkt-learned-model" and data["parameters"] == list(pb.parameters)
    assert data["provenance"]["demonstrations"] == [d.name for d in demos]
    assert data["provenance"]["unidentifiable"] == ["bogus"]
    loaded = LearnedModel.load(path)
    assert loaded.theta == pytest.approx(res.theta)
    assert loaded.identifiable == res.identifiable
    th = loaded.theta_for(pb, check_terms=True)
    # a new environment: the learned θ reproduces the true θ's motion
    y = environments(pb, np.random.default_rng(99), 1)[0]
    sol_learned = ikkt.optimize(pb, th, y, options=TIGHT)
    sol_true = ikkt.optimize(pb, theta, y, options=TIGHT)
    assert sol_learned.converged
    np.testing.assert_allclose(sol_learned.x, sol_true.x, atol=1e-4)


def test_model_checks(basic, tmp_path) -> None:
    pb, _, demos, _ = basic
    model = learn(pb, demos).model()
    other = synthetic_problem(2, n_params=5)
    with pytest.raises(UnknownParameterError, match="do not match"):
        model.theta_for(other)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InvalidInputError, match="cannot read"):
        LearnedModel.load(bad)
    bad.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(InvalidInputError, match="not an ikkt model"):
        LearnedModel.load(bad)
    data = model.to_json()
    data["theta"]["acc"] = -1.0
    bad.write_text(json.dumps(data))
    with pytest.raises(InvalidInputError, match="≥ 0"):
        LearnedModel.load(bad)
    with pytest.raises(InvalidInputError, match="does not exist"):
        LearnedModel.load(tmp_path / "missing.json")


def test_learn_reads_demonstration_files(basic, tmp_path) -> None:
    pb, theta, demos, _ = basic
    paths = [d.save(tmp_path / f"{d.name}.npz") for d in demos]
    res = learn(pb, paths)
    assert [d.name for d in res.demos] == [d.name for d in demos]
    err = relative_error(res.theta_identifiable(), theta, list(res.theta_identifiable()))
    assert max(err.values()) <= 1e-4


def test_benchmark_quick_runs_and_reports() -> None:
    """ikkt bench learn in its reduced form: the documented JSON keys."""
    from ikkt.bench import learn as bench_learn

    out = bench_learn.run(quick=True)
    assert [e["sigma"] for e in out["noise"]] == [0.0, 1e-4, 1e-3, 1e-2]
    assert out["noise"][0]["max_rel_error"] < 1e-6
    errs = [e["max_rel_error"] for e in out["noise"]]
    assert errs == sorted(errs)  # grows with σ
    for row in out["scale"]:
        assert {"D", "T", "learn_s", "per_demo_s", "peak_rss_mb"} <= set(row)
        assert row["max_rel_error"] < 1e-6
    assert out["forward_iteration_s"] > 0
    json.dumps(out)


def test_ridge_picks_the_minimum_norm_point_of_a_flat_set(twins) -> None:
    """Twins share their weight evenly under a ridge; identifiable ratios barely move."""
    pb, _, demos = twins
    plain = learn(pb, demos)
    ridged = learn(pb, demos, LearnOptions(ridge=1e-6))
    assert ridged.theta["vel_twin_a"] == pytest.approx(ridged.theta["vel_twin_b"], rel=1e-3)
    for name in plain.theta_identifiable():
        assert ridged.theta[name] / ridged.theta["vel_twin_a"] == pytest.approx(
            plain.theta[name] / (0.5 * (plain.theta["vel_twin_a"] + plain.theta["vel_twin_b"])),
            rel=1e-2,
        )
    with pytest.raises(ikkt.InvalidInputError, match="ridge"):
        learn(pb, demos, LearnOptions(ridge=-1.0))
