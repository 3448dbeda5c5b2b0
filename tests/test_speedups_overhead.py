"""The forward solver's overhead cuts give bit-identical numbers to the code they replace.

* frame positions of :class:`~ikkt.robot.trajectory.TrajectoryKinematics` (one matrix-vector
  product over the stacked joint poses) = the batched per-configuration product;
* :func:`~ikkt.robot.kinematics.point_hessians` (one cached mask) = ``triu(m) + triu(m, 1)ᵀ``;
* the endgame's small SPD solves (LAPACK directly) = scipy's ``cho_factor``/``cho_solve``, and
  the least-squares fallback when the matrix is not positive definite;
* ``MotionProblem.extended`` (``concatenate``) = ``vstack``;
* the solver = the recorded iterates of the code before these changes (reach, T = 30).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

import ikkt
from ikkt.experiments.reach import reach_problem
from ikkt.robot.kinematics import point_hessians
from ikkt.solve.endgame import _spd_solve


def test_trajectory_positions_equal_the_batched_product() -> None:
    pb, _ = reach_problem(40)
    lay = pb.layout()
    rng = np.random.default_rng(5)
    xe = pb.extended(pb.initial_trajectory() + 0.3 * rng.normal(size=(pb.T, pb.n)))
    kin = pb.robot.trajectory_kinematics(xe, lay.frame_ids, lay.frames)
    c = pb.robot._chain.fused()
    for f, fid in enumerate(lay.frame_ids):
        joint_poses = np.ascontiguousarray(kin._T[c.frame_parent[fid], :, :3])
        batched = np.matmul(joint_poses, c.frame_point[fid])
        assert np.array_equal(kin.positions(f, np.arange(xe.shape[0])), batched)


def test_point_hessians_equal_the_triangle_sum() -> None:
    rng = np.random.default_rng(6)
    u, w, v = rng.normal(size=(9, 3, 7)), rng.normal(size=(9, 3, 7)), rng.normal(size=(9, 3))
    w[:, :, 2] = 0.0  # a prismatic joint: zero angular column, so some entries are ±0.0
    got = point_hessians(u, w, v)
    vv = v[:, :, None]
    a = np.stack(
        [
            vv[:, 1] * w[:, 2] - vv[:, 2] * w[:, 1],
            vv[:, 2] * w[:, 0] - vv[:, 0] * w[:, 2],
            vv[:, 0] * w[:, 1] - vv[:, 1] * w[:, 0],
        ],
        axis=1,
    )
    m = np.einsum("tci,tcj->tij", a, u)
    ref = np.triu(m) + np.swapaxes(np.triu(m, 1), 1, 2)
    assert np.array_equal(got, ref)
    assert np.array_equal(np.signbit(got), np.signbit(ref))  # the same signed zeros too


def test_spd_solve_equals_scipy_and_falls_back_to_least_squares() -> None:
    rng = np.random.default_rng(7)
    B = rng.normal(size=(6, 6))
    A, b = B @ B.T + 0.1 * np.eye(6), rng.normal(size=6)
    ref = cho_solve(cho_factor(A, lower=True, check_finite=False), b)
    assert np.array_equal(_spd_solve(A, b), ref)
    singular = np.outer(B[0], B[0])  # rank one: Cholesky fails, least squares answers
    assert np.array_equal(_spd_solve(singular, b), np.linalg.lstsq(singular, b, rcond=None)[0])
    assert _spd_solve(np.zeros((0, 0)), np.zeros(0)).shape == (0,)


def test_extended_equals_vstack() -> None:
    pb, _ = reach_problem(10)
    x = pb.initial_trajectory() + 0.1
    assert np.array_equal(pb.extended(x), np.vstack([pb.prefix, x]))
    assert np.array_equal(pb.extended(x.tolist()), np.vstack([pb.prefix, x]))


def test_solver_iterates_are_unchanged() -> None:
    pb, y = reach_problem(30)
    sol = ikkt.optimize(pb, y=y)
    assert sol.converged and sol.iterations == REFERENCE_ITERATIONS
    assert abs(float(sol.x.sum()) - REFERENCE_SUM) < 1e-8


# reach_problem(30) solved by the code before the overhead cuts (commit bf87794)
REFERENCE_ITERATIONS = 12
REFERENCE_SUM = 10.792902977446678
