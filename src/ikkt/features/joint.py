"""Joint-space features: posture, velocity, acceleration (transition costs), joint limits."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidInputError
from ..robot import Robot
from .base import Array, Context, Feature, Target, difference_coefficients, joint_indices


class JointDerivative(Feature):
    """``Δ^o x_t / τ^o − target`` on all joints or a subset.

    ``order`` 0 is a posture feature, 1 a joint velocity, 2 a joint acceleration (the usual
    transition cost). With a robot given, ``joints`` selects coordinates by name.

    Args:
        robot: the robot (to resolve joint names and the dimension).
        order: 0, 1 or 2.
        joints: names of the joints to include (default: all).
        target: constant ``(len(joints),)`` vector or the name of an environment value.
        name: label for reports.
    """

    def __init__(
        self,
        robot: Robot,
        order: int,
        joints: Sequence[str] | None = None,
        target: str | ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        if order not in (0, 1, 2):
            raise InvalidInputError(f"joint feature order must be 0, 1 or 2, got {order}")
        self.order = order
        self.joints = (
            None if joints is None else [joints] if isinstance(joints, str) else list(joints)
        )
        self.idx: NDArray[np.intp] = joint_indices(robot, self.joints)
        self.n = robot.n
        self.dim = int(self.idx.size)
        self.target = Target(target, self.dim, f"{type(self).__name__} target")
        self.name = name or ("joint_position", "joint_velocity", "joint_acceleration")[order]

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return self.target.env_spec()

    def bind(self, robot: Robot) -> None:
        if robot.n != self.n:
            raise InvalidInputError(
                f"{self.name}: built for a robot with n={self.n}, not {robot.n}"
            )

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        o = self.order
        c = difference_coefficients(o, ctx.tau)
        nt = rows.size
        val = np.zeros((nt, self.dim))
        for j in range(o + 1):
            val += c[j] * ctx.x[rows - o + j][:, self.idx]
        val -= self.target.resolve(ctx)
        jac = np.zeros((nt, self.dim, o + 1, self.n))
        ar = np.arange(self.dim)
        for j in range(o + 1):
            jac[:, ar, j, self.idx] = c[j]
        return val, jac

    def describe(self) -> dict[str, object]:
        return {
            "type": type(self).__name__,
            "name": self.name,
            "order": self.order,
            "joints": self.joints,
            "target": self.target.describe(),
        }


class JointPosition(JointDerivative):
    """Posture feature ``x_t[joints] − target`` (order 0)."""

    def __init__(
        self,
        robot: Robot,
        target: str | ArrayLike | None = None,
        joints: Sequence[str] | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(robot, 0, joints, target, name)


class JointVelocity(JointDerivative):
    """Joint velocity ``(x_t − x_{t−1})/τ − target`` (order 1)."""

    def __init__(
        self,
        robot: Robot,
        joints: Sequence[str] | None = None,
        target: str | ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(robot, 1, joints, target, name)


class JointAcceleration(JointDerivative):
    """Joint acceleration ``(x_t − 2x_{t−1} + x_{t−2})/τ² − target`` (order 2): transition cost."""

    def __init__(
        self,
        robot: Robot,
        joints: Sequence[str] | None = None,
        target: str | ArrayLike | None = None,
        name: str | None = None,
    ) -> None:
        super().__init__(robot, 2, joints, target, name)


class JointLimits(Feature):
    """Joint limits as inequality rows ``g ≤ 0``.

    For every bounded joint ``i``: ``x_i − (upper_i − margin) ≤ 0`` and
    ``(lower_i + margin) − x_i ≤ 0``. Unbounded (continuous) joints have no rows.

    Args:
        robot: the robot whose limits are used.
        margin: distance [rad or m] kept from each limit.
        joints: restrict to these joints (default: all bounded joints).
    """

    def __init__(
        self,
        robot: Robot,
        margin: float = 0.0,
        joints: Sequence[str] | None = None,
        name: str = "joint_limits",
    ) -> None:
        idx = joint_indices(robot, joints)
        lo, hi = robot.lower[idx], robot.upper[idx]
        if np.any(hi - lo < 2 * margin):
            raise InvalidInputError(f"joint limit margin {margin} leaves no room for some joint")
        self.n = robot.n
        self.margin = float(margin)
        self.joints = None if joints is None else list(joints)
        up = np.isfinite(hi)
        dn = np.isfinite(lo)
        self.upper_idx = idx[up]
        self.upper = hi[up] - margin
        self.lower_idx = idx[dn]
        self.lower = lo[dn] + margin
        self.dim = int(self.upper_idx.size + self.lower_idx.size)
        self.name = name

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        x = ctx.x[rows]
        val = np.concatenate(
            [x[:, self.upper_idx] - self.upper, self.lower - x[:, self.lower_idx]], axis=1
        )
        jac = np.zeros((rows.size, self.dim, 1, self.n))
        nu = self.upper_idx.size
        jac[:, np.arange(nu), 0, self.upper_idx] = 1.0
        jac[:, nu + np.arange(self.lower_idx.size), 0, self.lower_idx] = -1.0
        return val, jac

    def describe(self) -> dict[str, object]:
        return {
            "type": "JointLimits",
            "name": self.name,
            "margin": self.margin,
            "joints": self.joints,
        }
