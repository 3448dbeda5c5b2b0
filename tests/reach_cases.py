"""A small Panda reach shared by the held-out evaluation and cross-validation tests: the problem
(transition, goal and posture costs), its optimal demonstrations, demonstrations beyond a joint
limit, and the same reach as a task file with its demonstrations saved (``ikkt evaluate``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

import ikkt
from ikkt.demos import Demonstration
from ikkt.features import FramePosition, JointAcceleration, JointLimits, JointPosition

HAND = "panda_hand_tcp"
#: θ* of :func:`reach_problem` (its parameters)
THETA = {"transition": 0.2, "goal": 0.5, "posture": 0.3}
#: the scenes: the hand's goal by demonstration name
GOALS = {"a": (0.45, 0.10, 0.40), "b": (0.40, -0.15, 0.45), "c": (0.55, 0.05, 0.30)}
#: θ* of :func:`reach_task`'s problem (its terms are named otherwise)
TASK_THETA = {"transition": 0.2, "reach": 0.5, "posture": 0.3}


def reach_problem(T: int = 8, limits: bool = True) -> ikkt.MotionProblem:
    """The Panda's hand to ``goal`` at ``T`` (τ = 0.1 s), near its home posture; with the joint
    limits as inequalities when ``limits``."""
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=T, tau=0.1, order=2, name="reach")
    pb.add_cost(JointAcceleration(rob), "all", param="transition", weight=1e-2)
    pb.add_cost(FramePosition(rob, HAND, target="goal"), T, param="goal", weight=1e3)
    pb.add_cost(JointPosition(rob, target=rob.home), "all", param="posture", weight=1.0)
    if limits:
        pb.add_ineq(JointLimits(rob), "all")
    return pb


def optimal_demos(
    problem: ikkt.MotionProblem,
    goals: Mapping[str, Sequence[float]] = GOALS,
    solve: Callable[..., ikkt.Solution] = ikkt.optimize,
) -> list[Demonstration]:
    """One demonstration per goal: ``solve(problem, THETA, y)``, named by the goal."""
    out = []
    for name, goal in goals.items():
        y = {"goal": np.array(goal)}
        out.append(Demonstration.from_solution(problem, solve(problem, THETA, y), y, name=name))
    return out


def beyond_a_joint_limit(
    problem: ikkt.MotionProblem, demos: Sequence[Demonstration]
) -> list[Demonstration]:
    """``demos`` with the first two beyond joint 0's upper limit at t = 4 (by 0.010 and 0.012
    rad), the others as they are."""
    hi = problem.robot.upper[0]
    bad = []
    for d, over in zip(demos[:2], (0.010, 0.012), strict=True):
        x = d.x.copy()
        x[4, 0] = hi + over
        bad.append(d.copy(x=x))
    return bad + list(demos[2:])


def reach_task(duration: float = 1.0, posture: bool = True) -> str:
    """The reach as a task file (10 Hz, ``target`` where the hand ends; a posture cost when
    ``posture``)."""
    text = f"""
name = "reach"
[robot]
bundled = "panda"
[horizon]
duration = {duration}
rate = 10
order = 2
[env.target]
shape = [3]
default = [0.3, 0.1, 0.4]
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "reach"
feature = "FramePosition"
args = {{ frame = "panda_hand_tcp", target = "target" }}
times = "final"
"""
    return text + ('[[terms]]\nname = "posture"\nfeature = "JointPosition"\n' if posture else "")


def saved_demos(
    problem: ikkt.MotionProblem,
    folder: Path,
    theta: Mapping[str, float] = TASK_THETA,
    goals: Mapping[str, Sequence[float]] = GOALS,
) -> list[str]:
    """The optimal demonstrations of :func:`reach_task`'s ``problem`` (one per goal, as
    ``target``) saved as ``folder/<name>.npz``: their paths."""
    files = []
    for name, target in goals.items():
        y = {"target": np.array(target)}
        sol = ikkt.optimize(problem, theta, y)
        demo = Demonstration.from_solution(problem, sol, y, name=name)
        files.append(str(demo.save(folder / f"{name}.npz")))
    return files
