"""Evaluation: every KKT quantity against an independent computation (dense or differences)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import ikkt
from ikkt.features import (
    FrameLinearVelocity,
    FramePosition,
    HalfSpace,
    JointAcceleration,
    JointLimits,
    JointVelocity,
)
from ikkt.linalg.banded import banded_to_dense

HAND = "panda_hand_tcp"


@pytest.fixture(scope="module")
def case() -> tuple[ikkt.MotionProblem, np.ndarray, dict, dict]:
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=6, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(robot), "all", param="acc", weight=0.01)
    pb.add_cost(JointVelocity(robot), "all", param="vel", weight=0.5)
    pb.add_cost(FramePosition(robot, HAND, target="via"), [2, 3], param="via", weight=3.0)
    pb.add_eq(FramePosition(robot, HAND, target="goal"), "final", name="reach")
    pb.add_ineq(HalfSpace(robot, HAND, normal=[0, 0, 1], offset="floor"), "all", name="floor")
    pb.add_ineq(JointLimits(robot), "all")
    rng = np.random.default_rng(0)
    x = robot.home + 0.05 * rng.standard_normal((pb.T, robot.n))
    z = robot.frame_kinematics(x, [HAND]).position[:, 0, 2]
    y = {
        "via": np.array([0.4, 0.1, 0.5]),
        "goal": np.array([0.5, 0.2, 0.3]),
        "floor": np.array([float(np.median(z))]),  # about half of the floor rows violated
    }
    theta = {"acc": 0.7, "vel": 0.2, "via": 0.1}
    return pb, x, y, theta


def test_cost_gradient_matches_differences_and_M(case) -> None:
    pb, x, y, theta = case
    ev = pb.evaluate(x, y)
    g = ev.cost_gradient(theta)
    h = 1e-6
    fd = np.zeros(pb.N)
    for i in range(pb.N):
        d = np.zeros(pb.N)
        d[i] = h
        fd[i] = (
            pb.evaluate(x + d.reshape(x.shape), y).cost(theta)
            - pb.evaluate(x - d.reshape(x.shape), y).cost(theta)
        ) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    M = ev.cost_gradient_matrix()
    np.testing.assert_allclose(2 * M @ pb.theta_vector(theta), g, rtol=1e-12, atol=1e-12)
    # column j of M is Jᵀ(Φ ∘ A[:, j])
    A = pb.param_matrix().toarray()
    J = ev.jacobian("cost")
    np.testing.assert_allclose(M, J.T @ (ev.values("cost")[:, None] * A), atol=1e-10)


def test_cost_terms_sum_to_cost(case) -> None:
    pb, x, y, theta = case
    ev = pb.evaluate(x, y)
    parts = ev.cost_terms(theta)
    assert set(parts) == {"acc", "vel", "via"}
    assert sum(parts.values()) == pytest.approx(ev.cost(theta), rel=1e-12)
    w = pb.weights(theta)
    phi = ev.values("cost")
    assert ev.cost(theta) == pytest.approx(float(w @ phi**2), rel=1e-12)


def test_violations_and_report(case) -> None:
    pb, x, y, _ = case
    ev = pb.evaluate(x, y)
    per = ev.violations()
    assert set(per) == {"reach", "floor", "joint_limits"}
    assert per["reach"] == pytest.approx(np.abs(ev.term("reach").value).max())
    assert per["floor"] == pytest.approx(max(ev.term("floor").value.max(), 0.0))
    assert ev.max_violation() == max(per.values())
    rep = {r.term: r for r in ev.constraint_report(active_tol=1e-4)}
    floor = ev.term("floor").value[:, 0]
    worst = int(np.argmax(floor))
    assert rep["floor"].time == worst + 1 and rep["floor"].max_violation == pytest.approx(
        floor[worst]
    )
    assert rep["floor"].active_rows == int(np.sum(floor >= -1e-4))
    assert rep["reach"].active_rows == 3


def test_active_rows_are_sorted_by_time_and_match_the_jacobians(case) -> None:
    pb, x, y, _ = case
    ev = pb.evaluate(x, y)
    act = ev.active_rows(tol=0.01)
    floor = ev.term("floor").value[:, 0]
    n_floor = int(np.sum(floor >= -0.01))
    assert act.size == 3 + n_floor  # no joint limit is near here
    times = np.array([pb.terms[t].times[s] for t, s in zip(act.term, act.step, strict=True)])
    assert np.all(np.diff(times) >= 0)
    assert act.inequality.sum() == n_floor
    for i in range(act.size):
        te = ev.terms[act.term[i]]
        assert act.values[i] == te.value[act.step[i], act.row[i]]
    # the rows equal the corresponding rows of the kind's full Jacobian
    J_eq, J_in = ev.jacobian("eq").toarray(), ev.jacobian("ineq").toarray()
    dense = act.jacobian.toarray()
    eq_rows = np.flatnonzero(~act.inequality)
    np.testing.assert_array_equal(dense[eq_rows], J_eq)
    floor_rows = np.flatnonzero(act.inequality)
    np.testing.assert_array_equal(dense[floor_rows], J_in[np.flatnonzero(floor >= -0.01)])
    sub = act.subset(act.inequality)
    assert sub.size == n_floor and np.all(sub.inequality)


def test_active_rows_with_prefix_windows_and_mixed_widths_match_a_dense_reference() -> None:
    """Order-2 constraint rows at t = 1, 2 reach into the prefix (those columns dropped), blocks
    of widths 7 to 21 are mixed, and rows come from five terms: at every tolerance the active
    set is each active row of the kind's full Jacobian, in (time, term, row) order, as a
    canonical int32 CSR without stored zeros."""
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=8, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(robot), "all", param="acc")
    pb.add_eq(JointVelocity(robot), "final", name="rest")
    pb.add_ineq(JointAcceleration(robot), [1, 2, 5], name="jacc")
    pb.add_ineq(FrameLinearVelocity(robot, HAND, order=2), "all", name="hand_acc")
    pb.add_ineq(HalfSpace(robot, HAND, normal=[0, 0, 1], offset=0.3), "all", name="floor")
    pb.add_ineq(JointLimits(robot), "all")
    rng = np.random.default_rng(4)
    ev = pb.evaluate(robot.home + 0.3 * rng.standard_normal((pb.T, robot.n)))
    full = {kind: ev.jacobian(kind).toarray() for kind in ("eq", "ineq")}
    for tol in (0.0, 0.1, 1.0, 1e3):
        ref, keys = [], []
        off = {"eq": 0, "ineq": 0}
        for i, te in enumerate(ev.terms):
            kind = te.term.kind
            if kind == "cost":
                continue
            val = te.value
            mask = np.ones(val.shape, bool) if kind == "eq" else val >= -tol
            for s, r in zip(*np.nonzero(mask), strict=True):
                keys.append((te.term.times[s], i, r, s, kind == "ineq", val[s, r]))
                ref.append(full[kind][off[kind] + s * val.shape[1] + r])
            off[kind] += val.size
        order = sorted(range(len(keys)), key=lambda k: keys[k][:3])
        act = ev.active_rows(tol)
        assert act.size == len(keys) > 0
        np.testing.assert_array_equal(act.jacobian.toarray(), np.array(ref)[order])
        for field, col in (("term", 1), ("row", 2), ("step", 3), ("inequality", 4)):
            np.testing.assert_array_equal(getattr(act, field), [keys[k][col] for k in order])
        np.testing.assert_array_equal(act.values, [keys[k][5] for k in order])
        jc = act.jacobian
        assert jc.has_canonical_format and np.all(jc.data != 0)
        assert jc.indices.dtype == jc.indptr.dtype == np.int32
    assert ev.active_rows(1e3).size == sum(te.value.size for te in ev.terms[1:])


def test_lagrangian_gradient_and_stationarity(case) -> None:
    pb, x, y, theta = case
    ev = pb.evaluate(x, y)
    rng = np.random.default_rng(1)
    lam = {t.name: rng.random((t.times.size, t.feature.dim)) for t in pb.terms if t.kind != "cost"}
    gl = ev.lagrangian_gradient(theta, lam)
    ref = ev.cost_gradient(theta)
    for kind in ("eq", "ineq"):
        J = ev.jacobian(kind)
        mult = np.concatenate([lam[te.term.name].ravel() for te in ev.of_kind(kind)])
        ref = ref + J.T @ mult
    np.testing.assert_allclose(gl, ref, rtol=1e-12, atol=1e-10)
    st = ev.stationarity(theta, lam)
    assert st.residual == pytest.approx(np.abs(gl).max())
    assert st.cost_gradient == pytest.approx(np.abs(ev.cost_gradient(theta)).max())
    assert st.relative == pytest.approx(st.residual / st.scale)
    assert st.scale >= st.cost_gradient
    # terms without multipliers count as 0
    np.testing.assert_allclose(ev.lagrangian_gradient(theta, {}), ev.cost_gradient(theta))


def test_gauss_newton_matrix_and_transpose_product(case) -> None:
    pb, x, y, _ = case
    ev = pb.evaluate(x, y)
    rng = np.random.default_rng(2)
    weights = [rng.random(te.value.shape) for te in ev.terms]
    ab = ev.gauss_newton_matrix(weights)
    assert ab.shape == (pb.bandwidth + 1, pb.N)
    J = sp.vstack([te.blocks.to_sparse(pb.extended_size, pb.first_free) for te in ev.terms])
    w = np.concatenate([wt.ravel() for wt in weights])
    dense = (J.T @ sp.diags(w) @ J).toarray()
    np.testing.assert_allclose(banded_to_dense(ab), dense, atol=1e-9 * np.abs(dense).max())
    r = [rng.standard_normal(te.value.shape) for te in ev.terms]
    np.testing.assert_allclose(
        ev.transpose_product(r), J.T @ np.concatenate([v.ravel() for v in r]), atol=1e-10
    )


def test_unknown_term_is_named(case) -> None:
    pb, x, y, _ = case
    with pytest.raises(ikkt.InvalidInputError, match="no term 'rach'.*reach"):
        pb.evaluate(x, y).term("rach")
