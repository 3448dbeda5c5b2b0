"""Shared learning test cases: random synthetic Panda problems with known θ* and exact demos."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

import ikkt
from ikkt.demos import Demonstration
from ikkt.features import (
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
