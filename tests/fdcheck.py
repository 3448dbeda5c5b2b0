"""Finite-difference checking of feature Jacobians, shared by the feature test files.

A feature is evaluated on a short extended trajectory (2 prefix rows + 3 time steps); every
entry of every row is perturbed, the kinematics recomputed, and the analytic window Jacobian
compared with central differences row by row: ``‖J − J_fd‖ / max(‖J_fd‖, 1)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache

import numpy as np

from ikkt.features import Context, Feature
from ikkt.robot import Robot
from ikkt.robots import panda, pr2_right_arm

TAU = 0.1
PREFIX = 2
K_ROWS = 5  # 2 prefix rows + 3 time steps
ROWS = np.arange(PREFIX, K_ROWS)
FD_STEP = 1e-6
TOL = 1e-5


@cache
def get_robot(name: str) -> Robot:
    return panda() if name == "panda" else pr2_right_arm()


def make_context(
    robot: Robot, x_ext: np.ndarray, feature: Feature, env: Mapping[str, np.ndarray]
) -> Context:
    frames = feature.frames()
    kin = robot.frame_kinematics(x_ext, frames) if frames else None
    return Context(robot, x_ext, prefix_len=PREFIX, tau=TAU, env=env, kinematics=kin)


def evaluate(
    robot: Robot, feature: Feature, x_ext: np.ndarray, env: Mapping[str, np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    return feature.compute(make_context(robot, x_ext, feature, env), ROWS)


def random_trajectory(robot: Robot, seed: int, spread: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0 = robot.random_configuration(rng, margin=0.1)
    return x0 + spread * rng.standard_normal((K_ROWS, robot.n))


def jacobian_error(
    robot: Robot,
    feature: Feature,
    x_ext: np.ndarray,
    env: Mapping[str, np.ndarray],
    h: float = FD_STEP,
) -> float:
    """Largest row-wise ``‖J − J_fd‖ / max(‖J_fd‖, 1)`` over all time steps and feature rows."""
    val, jac = evaluate(robot, feature, x_ext, env)
    nt, (n_rows, n), o = ROWS.size, x_ext.shape, feature.order
    assert val.shape == (nt, feature.dim)
    assert jac.shape == (nt, feature.dim, o + 1, n)
    assert np.all(np.isfinite(val)) and np.all(np.isfinite(jac))
    dense = np.zeros((nt, feature.dim, n_rows, n))
    for i, r in enumerate(ROWS):
        for j in range(o + 1):
            dense[i, :, r - o + j] += jac[i, :, j]
    fd = np.zeros_like(dense)
    for m in range(n_rows):
        for k in range(n):
            xp = x_ext.copy()
            xp[m, k] += h
            vp, _ = evaluate(robot, feature, xp, env)
            xp[m, k] -= 2 * h
            vm, _ = evaluate(robot, feature, xp, env)
            fd[:, :, m, k] = (vp - vm) / (2 * h)
    dense = dense.reshape(nt, feature.dim, -1)
    fd = fd.reshape(nt, feature.dim, -1)
    err = np.linalg.norm(dense - fd, axis=2) / np.maximum(np.linalg.norm(fd, axis=2), 1.0)
    return float(err.max())
