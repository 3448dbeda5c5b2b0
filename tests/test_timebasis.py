"""Time bases for cost weights: values, the parameter matrix, learning, task files, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.errors import InvalidInputError, TaskError
from ikkt.experiments import keytimes as ek
from ikkt.features import FramePosition, JointAcceleration
from ikkt.learning import learn, max_relative_error
from ikkt.task import load_task
from ikkt.timebasis import TimeBasis, basis_from_spec, hat_basis, piecewise_basis, rbf_basis

TCP = "panda_hand_tcp"


@pytest.fixture(scope="module")
def rbf_case():
    """The rbf case at T = 20 with 3 optimal demonstrations."""
    pb = ek.rbf_problem(20)
    theta = ek.rbf_theta()
    demos = ek.optimal_demos(pb, theta, ek.rbf_scenes(pb, 3))
    return pb, theta, demos


def test_basis_values() -> None:
    t = np.arange(3, 13)
    rbf = rbf_basis(3, 2.0).values(t)
    assert rbf.shape == (10, 3)
    assert np.argmax(rbf[:, 0]) == 0 and np.argmax(rbf[:, 2]) == 9  # centres at both ends
    assert rbf[0, 0] == pytest.approx(1.0)
    pw = piecewise_basis(4).values(t)
    assert np.all(pw.sum(axis=1) == 1.0) and set(np.unique(pw)) == {0.0, 1.0}
    assert np.all(np.diff(np.argmax(pw, axis=1)) >= 0) and np.argmax(pw[-1]) == 3
    hat = hat_basis(4).values(t)
    np.testing.assert_allclose(hat.sum(axis=1), 1.0)
    knots = np.linspace(3, 12, 4)
    np.testing.assert_allclose(
        hat @ np.array([1.0, 2.0, 3.0, 4.0]), np.interp(t, knots, [1, 2, 3, 4])
    )
    assert np.all(hat_basis(1).values(t) == 1.0)


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda: TimeBasis("rbf", 0, 1.0), "count must be an integer ≥ 1"),
        (lambda: TimeBasis("rbf", 2.5, 1.0), "count must be an integer"),  # type: ignore[arg-type]
        (lambda: rbf_basis(3, 0.0), "width must be a finite number > 0"),
        (lambda: rbf_basis(3, -1.0), "width must be"),
        (lambda: rbf_basis(3, float("nan")), "width must be"),
        (lambda: TimeBasis("piecewise", 2, 1.0), "has no width"),
        (lambda: TimeBasis("spline", 2), "kind must be"),  # type: ignore[arg-type]
        (lambda: basis_from_spec({"kind": "rbf", "count": 2, "widht": 1}), "unknown time basis"),
        (lambda: basis_from_spec({"kind": "rbf"}), "needs 'kind' and 'count'"),
        (lambda: basis_from_spec(3), "is a table"),
    ],
)
def test_bad_bases_are_named_errors(make, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        make()


def test_more_basis_functions_than_steps_is_an_error() -> None:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=10)
    with pytest.raises(InvalidInputError, match="count 5 exceeds its 3 time step"):
        pb.add_cost(JointAcceleration(rob), range(1, 4), param="acc", basis=piecewise_basis(5))


def test_parameter_matrix_and_gradient_matrix_follow_the_basis(rbf_case) -> None:
    pb, theta, demos = rbf_case
    names = [f"via[{j}]" for j in range(5)]
    assert [p for p in pb.parameters if p.startswith("via")] == names
    term = pb.term("via")
    A = pb.param_matrix().toarray()
    B = term.effective_weight * rbf_basis(5, 20 / 8).values(term.times)
    off = sum(t.rows for t in pb.terms[: pb.terms.index(term)] if t.kind == "cost")
    rows = A[off : off + term.rows]
    for j, name in enumerate(names):
        np.testing.assert_allclose(rows[:, pb.parameters.index(name)], np.repeat(B[:, j], 3))
    # ∇f = 2 M θ with M's basis columns
    ev = pb.evaluate(demos[0].x, demos[0].y, prefix=demos[0].prefix)
    th = pb.theta_vector(theta)
    np.testing.assert_allclose(
        2 * ev.cost_gradient_matrix() @ th, ev.cost_gradient(theta), atol=1e-9
    )
    # the term's weights per time step are w_t = Σ θ_j s b_j(t)
    w = pb.cost_weights(theta)[[t.name for t in pb.terms if t.kind == "cost"].index("via")]
    np.testing.assert_allclose(w[:, 0], B @ np.array([theta[n] for n in names]))


def test_time_varying_weight_is_recovered_and_plotted(rbf_case, tmp_path: Path) -> None:
    pb, theta, demos = rbf_case
    res = learn(pb, demos)
    assert max_relative_error(res.theta, theta) <= 1e-6
    assert all(res.identifiability.identifiable[f"via[{j}]"] for j in range(5))
    png = ek.plot_weight_profile(
        pb,
        "via",
        theta,
        {"learned": res.theta},
        tmp_path / "w.png",
        std={"learned": {k: 0.01 for k in theta}},
    )
    assert png.stat().st_size > 1000
    t, w = ek.weight_profile(pb, "via", theta)
    assert t.size == 20 and 8 <= int(np.argmax(w)) <= 11  # peaks in the middle


def test_basis_round_trips_through_a_task_file(tmp_path: Path) -> None:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=12, tau=0.1)
    pb.add_cost(JointAcceleration(rob), "all", param="acc", basis=hat_basis(3))
    pb.add_cost(
        FramePosition(rob, TCP, target=[0.4, 0.1, 0.4]), "all", param="pos", basis=rbf_basis(4, 2.0)
    )
    path = pb.to_task().save(tmp_path / "b.toml")
    assert "basis" in path.read_text()
    back = ikkt.MotionProblem.from_task(path)
    assert back.parameters == pb.parameters
    np.testing.assert_allclose(back.param_matrix().toarray(), pb.param_matrix().toarray())


def test_task_file_basis_errors_name_the_term(tmp_path: Path) -> None:
    text = """
name = "reach"
[robot]
bundled = "panda"
[horizon]
T = 10
tau = 0.1
[[terms]]
name = "acc"
feature = "JointAcceleration"
basis = {{ kind = "rbf", count = {count}, width = {width} }}
"""
    p = tmp_path / "t.toml"
    p.write_text(text.format(count=4, width=2.0))
    assert load_task(p).problem().parameters == ("acc[0]", "acc[1]", "acc[2]", "acc[3]")
    for count, width, match in ((0, 2.0, "count must be"), (3, 0.0, "width must be")):
        p.write_text(text.format(count=count, width=width))
        with pytest.raises(TaskError, match=match):
            load_task(p)
