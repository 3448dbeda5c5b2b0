"""Panda reaching a target around a spherical obstacle (the forward-solver example/benchmark).

The hand starts at rest at ``panda.home`` and must reach ``y["target"]`` at the final time
(equality), keeping spheres on the hand and forearm away from the obstacle ``y["obstacle"]``
(inequalities, active along the motion) and the joints within their limits, minimising squared
joint accelerations. The motion lasts ``duration`` seconds whatever ``T``, so ``τ = duration/T``.
"""

from __future__ import annotations

import numpy as np

from ikkt.errors import InvalidInputError
from ikkt.features import FramePosition, JointAcceleration, JointLimits, SphereDistance
from ikkt.problem import MotionProblem
from ikkt.robot import Robot
from ikkt.robots import panda

HAND = "panda_hand_tcp"
#: default scene: target beside and below the start, obstacle on the straight hand path
DEFAULT_TARGET = (0.45, 0.35, 0.25)
DEFAULT_OBSTACLE = (0.42, 0.17, 0.38)
OBSTACLE_RADIUS = 0.08
ROBOT_SPHERES = ((HAND, 0.03), ("panda_hand", 0.06), ("panda_link7", 0.06), ("panda_link5", 0.07))


def reach_problem(
    T: int = 100, duration: float = 2.0, robot: Robot | None = None
) -> tuple[MotionProblem, dict[str, np.ndarray]]:
    """The reaching problem and its default environment ``y``.

    Args:
        T: number of time steps.
        duration: motion duration [s].
        robot: a Panda model (default: :func:`ikkt.robots.panda`).

    Returns:
        ``(problem, y)`` with ``y = {"target": (3,), "obstacle": (3,)}``.
    """
    if not isinstance(T, int) or T < 1:
        raise InvalidInputError(f"horizon T must be an integer ≥ 1, got {T!r}")
    if not duration > 0:
        raise InvalidInputError(f"duration must be > 0 s, got {duration!r}")
    robot = robot or panda()
    pb = MotionProblem(robot, T=T, tau=duration / T, order=2, name="panda_reach")
    pb.add_cost(JointAcceleration(robot), "all", param="transition")
    pb.add_eq(FramePosition(robot, HAND, target="target"), "final", name="reach")
    pb.add_ineq(
        SphereDistance(robot, list(ROBOT_SPHERES), center="obstacle", radius_b=OBSTACLE_RADIUS),
        "all",
        name="obstacle",
    )
    pb.add_ineq(JointLimits(robot), "all")
    y = {"target": np.array(DEFAULT_TARGET), "obstacle": np.array(DEFAULT_OBSTACLE)}
    return pb, y
