"""The box-sliding scene (paper §5.1), reduced: T = 20, four placements."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ikkt.errors import InvalidInputError
from ikkt.experiments import box_slide as bs
from ikkt.experiments import heldout_tables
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


def test_reproduce_quick_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "box.json"
    figs = tmp_path / "figs"
    rc = bs.main(["--quick", "--json", str(out), "--plots", str(figs), "--robot-figures", "stick"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "pos C" in text and "not identifiable" in text
    r = json.loads(out.read_text())
    for key in (
        "features",
        "theta_true",
        "theta_learned",
        "identifiable",
        "max_rel_error",
        "learn_seconds",
        "demos",
    ):
        assert key in r
    assert r["features"] == list(bs.PARAMETERS)
    assert r["demos"] == 4
    ident = r["identifiable"]
    assert ident == [k != "pos C" for k in bs.PARAMETERS]
    assert r["theta_learned"][1] is None
    vals = [v for v, ok in zip(r["theta_learned"], ident, strict=True) if ok]
    assert abs(sum(vals) - 1) < 1e-9
    assert r["max_rel_error"] <= 1e-3
    assert r["noisy"]["max_rel_error"] <= 0.05  # σ = 1e-3 rad, refined
    assert r["noisy"]["max_rel_error_robust"] <= 0.05  # σ = 1e-3 rad, robust (σ estimated)
    assert r["noisy"]["max_rel_error_kkt"] > 0.5  # plain inverse KKT on noisy data: biased
    assert "noise explains" in r["noisy"]["robust_verdict"]
    heldout_tables.check_rows(r["heldout"])
    agg = r["heldout_aggregate"]
    assert agg["learned"]["rms_joint_max"] <= 1e-4  # reproduces the held-out θ* motions
    assert agg["theta_star"]["rms_joint_max"] <= 1e-9
    assert agg["uniform"]["rms_joint_mean"] > 100 * agg["learned"]["rms_joint_max"]
    assert agg["random"]["draws"] == 3
    rows = [x for x in r["heldout"] if x["method"] == "uniform"]
    assert all("box_final_error_m" in x for x in rows)  # the box: a task measure only
    noisy = r["noisy"]["heldout_aggregate"]
    assert noisy["refine"]["rms_joint_mean"] < noisy["uniform"]["rms_joint_mean"]
    assert r["acceptance"]["accepted"]
    for name in ("weights", "paths", "robot", "heldout"):
        png = Path(r["plots"][name])
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(figs.glob(".*tmp"))  # atomic writes leave no temporary files
