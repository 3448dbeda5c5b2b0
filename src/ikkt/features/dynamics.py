"""Dynamics features: joint torques from inverse dynamics (RNEA)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..robot import Robot
from .base import Array, Context, Feature, Target, difference_coefficients, joint_indices


class JointTorques(Feature):
    """Joint torques needed to follow the trajectory, minus a target, order 2.

    ``φ = RNEA(x_t, v_t, a_t)[joints] − target`` [N·m or N] with the finite-difference velocity
    ``v_t = (x_t − x_{t−1})/τ`` and acceleration ``a_t = (x_t − 2x_{t−1} + x_{t−2})/τ²``.
    The Jacobian chains pinocchio's RNEA derivatives ``∂τ/∂x, ∂τ/∂v, ∂τ/∂a`` with the
    difference coefficients; for continuous joints pinocchio's tangent-space ``∂τ/∂x`` is the
    derivative w.r.t. the plain angle.

    Args:
        robot: the robot.
        joints: names of the joints whose torques are returned (default: all).
        target: ``(len(joints),)`` torques, the name of an environment value, or ``None`` (0).
        name: label for reports.
    """

    order = 2

    def __init__(
        self,
        robot: Robot,
        *,
        joints: Sequence[str] | str | None = None,
        target: str | ArrayLike | None = None,
        name: str = "joint_torques",
    ) -> None:
        self.idx: NDArray[np.intp] = joint_indices(robot, joints)
        self.n = robot.n
        self.dim = int(self.idx.size)
        self.target = Target(target, self.dim, "JointTorques target")
        self.name = name

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        c1 = difference_coefficients(1, ctx.tau)
        c2 = difference_coefficients(2, ctx.tau)
        x0, x1, x2 = ctx.x[rows - 2], ctx.x[rows - 1], ctx.x[rows]
        v = c1[0] * x1 + c1[1] * x2
        a = c2[0] * x0 + c2[1] * x1 + c2[2] * x2
        nt = rows.size
        tau = np.empty((nt, self.n))
        dq = np.empty((nt, self.n, self.n))
        dv = np.empty((nt, self.n, self.n))
        da = np.empty((nt, self.n, self.n))
        for i in range(nt):  # pinocchio evaluates one configuration at a time
            tau[i], dq[i], dv[i], da[i] = ctx.robot.inverse_dynamics_derivatives(x2[i], v[i], a[i])
        jac = np.empty((nt, self.n, 3, self.n))
        jac[:, :, 0] = c2[0] * da
        jac[:, :, 1] = c1[0] * dv + c2[1] * da
        jac[:, :, 2] = dq + c1[1] * dv + c2[2] * da
        return tau[:, self.idx] - self.target.resolve(ctx), jac[:, self.idx]
