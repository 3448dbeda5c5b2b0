"""Closing drawers with the PR2's right arm (paper §5.2).

The scene: a shelf in front of the PR2 (its front is the plane ``x = SHELF_X``) holds four
drawers at different heights and sides; each is open by its own distance. A drawer is
``y``: the centre of its front face ``p_d`` (open), its axis ``a`` (unit, horizontal, into the
shelf) and its opening ``o``; closed, its front is at ``p_c = p_d + o·a``. The arm starts at
rest at :data:`READY` (gripper pointing forward). Closing = the gripper tool point touches the
drawer front at time ``C`` and pushes it along ``a`` until it is closed at ``T``.

Kinematic switch: from ``C`` on the drawer front follows the hand's progress along ``a`` (the
drawer's only degree of freedom); sideways or vertical motion of the hand slides over the
front. The contact is the equality "progress along ``a`` = 0 at ``C``" (the hand is on the
front plane), so the switch needs no pose found at run time and the problem stays banded.

Terms (θ parameters named as the paper's Table 2):

============  =============================================================  ==========
name          feature                                                        times
============  =============================================================  ==========
Transition    joint accelerations [rad/s²]                                   1..T
pos C         tool position − front centre ``p_d`` [m]                       C
pos T         tool position − closed front centre ``p_c`` [m]                T
rot C, rot T  tool orientation − pushing orientation [rad]                   C, T
vel C, vel T  tool linear velocity [m/s]                                     C, T
contact 1     sideways (horizontal) distance of the tool from the axis [m]   C..T
contact 2     vertical distance of the tool from the axis [m]                C..T
approach      distance of the tool from the drawer's axis line (side, up)    A
axis
approach      tool − a point ``APPROACH_DISTANCE`` in front, on the axis     A
front
approach      tool − a point above the front / beside it (other ways to      A
above, side   approach a drawer: candidates the teacher does not use)
vel A, rot A  tool velocity, tool orientation − pushing orientation          A
touch (eq)    progress along the axis from the front = 0                     C
shelf (ineq)  progress along the axis ≤ the closed position (the drawer      1..T
              stops when closed; the hand does not enter the shelf)
drawer_clear  tool outside the open drawer before the contact (ineq)         1..C−1
joint_limits  joint limits (ineq)                                            1..T
============  =============================================================  ==========

The approach candidates (beyond the paper's Table 2) let the problem express *how* a
demonstrator comes to the drawer — along its axis, from above, from the side — at the approach
step ``A = 0.3 T``; which of them matter is what learning must find.

Demonstrations come from :mod:`ikkt.experiments.teacher` (minimum-jerk hand path, tracked by
inverse kinematics, smooth noise), not from the optimizer: the teacher lines up with the axis
about 10 cm in front of the drawer (the distance and the time vary between demonstrations)
shortly before ``A``, moves along the axis to touch the front at rest at ``C`` and pushes the
drawer closed. θ is learned from two drawers; every method re-plans the two held-out drawers
and is compared with the teacher's own motions there (:mod:`ikkt.experiments.heldout_tables`).
Success includes the teacher's approach: within ``APPROACH_TOL`` of the axis from ``A`` to
``C``, which generic θ (uniform, random) does not achieve: it compromises between the three
approach points.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ikkt import parallel, progress
from ikkt.demos import Demonstration
from ikkt.errors import InvalidInputError
from ikkt.features import (
    FrameLinearVelocity,
    FrameOrientation,
    FramePosition,
    JointAcceleration,
    JointLimits,
)
from ikkt.features.contact import AxisCoordinates, BoxClearance, axis_frame
from ikkt.learning import (
    HeldoutReport,
    LearnOptions,
    RefineOptions,
    cross_validate,
    kkt_learner,
    learn,
    refine_learner,
    robust_learner,
)
from ikkt.learning.heldout import Learner
from ikkt.problem import MotionProblem
from ikkt.robot import Robot
from ikkt.robots import pr2_right_arm
from ikkt.solve import OptimizerOptions, Solution, optimize_multistart

from . import heldout_tables
from ._common import FEATURE_SCALES, contact_time
from .runner import run_experiment
from .teacher import Waypoint, joint_keyframe_path, solve_ik, teach

log = logging.getLogger(__name__)
Array = NDArray[np.float64]

#: the pushing point: the PR2 gripper's tool frame (between the fingertips)
HAND = "r_gripper_tool_frame"
#: the shelf's front plane ``x = SHELF_X`` [m]
SHELF_X = 0.80
#: drawer front size [m]: width, height
FRONT_SIZE = (0.30, 0.12)
#: start configuration: tool at (0.50, −0.20, 0.80) m pointing forward (+x), elbow out
READY = (-0.757, 0.296, -1.712, -2.26, -3.454, -1.511, -1.653)
#: parameters in θ order: the paper's Table 2, then the approach candidates (module docstring)
PARAMETERS = (
    "Transition",
    "pos C",
    "pos T",
    "rot C",
    "rot T",
    "vel C",
    "vel T",
    "contact 1",
    "contact 2",
    "approach axis",
    "approach front",
    "approach above",
    "approach side",
    "vel A",
    "rot A",
)
#: forward solver settings
OPTIONS = OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-8)
#: success thresholds: closed to 1 cm, on the axis to 1 cm while pushing and to 2 cm while
#: approaching (from the approach step A to C), constraints met to 1e-4
CLOSED_TOL = 0.01
AXIS_TOL = 0.01
APPROACH_TOL = 0.02
VIOLATION_TOL = 1e-4
#: the violation [m] the teacher's recorded motions may have (their noise), for their success
TEACHER_VIOLATION = 1e-3
#: the teacher's noise [rad] and its smoothing [steps]
TEACHER_NOISE = 5e-4
TEACHER_SMOOTHING = 3.0
#: distance [m] in front of the drawer where the teacher lines up with its axis, and how much
#: it varies between demonstrations (standard deviation [m], along the axis)
APPROACH_DISTANCE = 0.10
APPROACH_VARIATION = 0.01
#: the approach step ``A`` as a fraction of ``T``
APPROACH_FRACTION = 0.3
#: the other approach candidates (distractors): a point above the front / beside it [m]
ABOVE_HEIGHT = 0.12
SIDE_OFFSET = 0.12
#: ridge weight ρ of the regularised QP, relative to the mean diagonal of Q
RIDGE = 1e-2
#: depth [m] of the box in front of the shelf that the hand keeps out of before the contact
CLEAR_DEPTH = 0.25


@dataclass(frozen=True)
class Drawer:
    """One drawer of the shelf.

    Attributes:
        name: label.
        y: lateral position [m] of the front's centre.
        z: height [m] of the front's centre.
        opening: how far [m] the drawer is open.
        axis: ``(3,)`` direction into the shelf (horizontal).
    """

    name: str
    y: float
    z: float
    opening: float
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)

    @property
    def closed_point(self) -> Array:
        """``(3,)`` front centre when closed [m] (on the shelf's front plane)."""
        return np.array([SHELF_X, self.y, self.z])

    @property
    def front(self) -> Array:
        """``(3,)`` front centre as it is, open [m]."""
        return self.closed_point - self.opening * np.asarray(self.axis, dtype=float)


def default_drawers() -> list[Drawer]:
    """The shelf's four drawers (2 × 2, different openings)."""
    return [
        Drawer("upper inner", -0.15, 0.88, 0.10),
        Drawer("upper outer", -0.45, 0.88, 0.15),
        Drawer("lower inner", -0.15, 0.68, 0.16),
        Drawer("lower outer", -0.45, 0.68, 0.12),
    ]


#: the two drawers that are demonstrated
TRAIN = ("upper inner", "lower outer")


def drawer_env(drawer: Drawer) -> dict[str, Array]:
    """The environment ``y`` of a drawer (positions in metres).

    Returns:
        ``drawer_front`` (3,), ``drawer_closed`` (3,), ``drawer_axis`` (3,),
        ``hand_rotation`` (3, 3) (tool x along the axis, z up), and ``drawer_box_center``
        (3,) / ``drawer_box_rotation`` (3, 3): a box of depth ``CLEAR_DEPTH`` behind the front
        (the open drawer; its part inside the shelf is excluded by the shelf constraint
        anyway), ``drawer_opening`` (1,) [m], and the approach candidates' points (3,):
        ``approach_front`` (``APPROACH_DISTANCE`` in front, on the axis), ``approach_above``
        and ``approach_side`` (3 cm in front, ``ABOVE_HEIGHT`` above / ``SIDE_OFFSET`` beside).
    """
    a = np.asarray(drawer.axis, dtype=float)
    frame = axis_frame(a)
    return {
        "drawer_front": drawer.front,
        "drawer_closed": drawer.closed_point,
        "drawer_axis": frame[:, 0].copy(),
        "hand_rotation": frame,
        "drawer_box_center": drawer.front + 0.5 * CLEAR_DEPTH * frame[:, 0],
        "drawer_box_rotation": frame,
        "drawer_opening": np.array([drawer.opening]),
        "approach_front": drawer.front - APPROACH_DISTANCE * frame[:, 0],
        "approach_above": drawer.front - 0.03 * frame[:, 0] + ABOVE_HEIGHT * frame[:, 2],
        "approach_side": drawer.front - 0.03 * frame[:, 0] + SIDE_OFFSET * frame[:, 1],
    }


def contact_axis(robot: Robot, origin: str, component: str, name: str) -> AxisCoordinates:
    """The hand's ``component`` coordinate w.r.t. the drawer axis through ``y[origin]``."""
    return AxisCoordinates(
        robot, HAND, origin=origin, axis="drawer_axis", components=(component,), name=name
    )


def drawer_problem(
    T: int = 50,
    C: int | None = None,
    duration: float = 5.0,
    robot: Robot | None = None,
) -> MotionProblem:
    """The drawer-closing problem (see the module docstring for its terms).

    Args:
        T: number of time steps; the drawer is closed at ``T``.
        C: contact time step (default ``3T/5``), ``2 ≤ C ≤ T − 2``.
        duration: motion duration [s]; ``τ = duration / T``.
        robot: the PR2 right arm (default :func:`ikkt.robots.pr2_right_arm`).

    Raises:
        InvalidInputError: ``C`` outside ``2..T−2``.
    """
    robot = robot or pr2_right_arm()
    C = (3 * T) // 5 if C is None else int(C)
    if not 2 <= C <= T - 2:
        raise InvalidInputError(f"contact time C must be in 2..T-2 = 2..{T - 2}, got {C}")
    s = FEATURE_SCALES
    pb = MotionProblem(robot, T=T, tau=duration / T, order=2, x0=READY, name="drawer")
    push = range(C, T + 1)
    pb.add_cost(JointAcceleration(robot), "all", param="Transition", weight=s["transition"])
    pb.add_cost(
        FramePosition(robot, HAND, target="drawer_front"), C, param="pos C", weight=s["pos"]
    )
    pb.add_cost(
        FramePosition(robot, HAND, target="drawer_closed"), T, param="pos T", weight=s["pos"]
    )
    pb.add_cost(
        FrameOrientation(robot, HAND, target="hand_rotation"), C, param="rot C", weight=s["rot"]
    )
    pb.add_cost(
        FrameOrientation(robot, HAND, target="hand_rotation"), T, param="rot T", weight=s["rot"]
    )
    pb.add_cost(FrameLinearVelocity(robot, HAND), C, param="vel C", weight=s["vel"])
    pb.add_cost(FrameLinearVelocity(robot, HAND), T, param="vel T", weight=s["vel"])
    pb.add_cost(
        contact_axis(robot, "drawer_front", "side", "axis_side"),
        push,
        param="contact 1",
        weight=s["contact"],
    )
    pb.add_cost(
        contact_axis(robot, "drawer_front", "up", "axis_up"),
        push,
        param="contact 2",
        weight=s["contact"],
    )
    pb.add_eq(
        contact_axis(robot, "drawer_front", "along", "on_front"),
        C,
        name="touch",
    )
    pb.add_ineq(
        contact_axis(robot, "drawer_closed", "along", "past_closed"),
        "all",
        name="shelf",
    )
    pb.add_ineq(
        BoxClearance(
            robot,
            [(HAND, 0.0)],
            center="drawer_box_center",
            rotation="drawer_box_rotation",
            half_extents=0.5 * np.array([CLEAR_DEPTH, FRONT_SIZE[0], FRONT_SIZE[1]]),
        ),
        range(1, C),
        name="drawer_clear",
    )
    pb.add_ineq(JointLimits(robot), "all")
    _add_approach(pb, max(1, min(C - 1, int(round(APPROACH_FRACTION * T)))))
    return pb


def _add_approach(pb: MotionProblem, A: int) -> None:
    """The approach candidates at step ``A``: on the axis, or at one of three points; at rest,
    in the pushing orientation (module docstring)."""
    robot, s = pb.robot, FEATURE_SCALES
    pb.add_cost(
        AxisCoordinates(
            robot,
            HAND,
            origin="drawer_front",
            axis="drawer_axis",
            components=("side", "up"),
            name="approach_on_axis",
        ),
        A,
        param="approach axis",
        weight=s["contact"],
    )
    for where in ("front", "above", "side"):
        pb.add_cost(
            FramePosition(robot, HAND, target=f"approach_{where}"),
            A,
            param=f"approach {where}",
            weight=s["pos"],
        )
    pb.add_cost(FrameLinearVelocity(robot, HAND), A, param="vel A", weight=s["vel"])
    pb.add_cost(
        FrameOrientation(robot, HAND, target="hand_rotation"), A, param="rot A", weight=s["rot"]
    )


def approach_time(problem: MotionProblem) -> int:
    """The approach step ``A`` (the time of the approach candidates)."""
    return int(problem.term("approach axis").times[0])


# ============================================================================ the teacher
def teacher_waypoints(
    drawer: Drawer, T: int, C: int, A: int, rng: np.random.Generator
) -> list[Waypoint]:
    """The teacher's plan: line up with the drawer's axis, touch the front, push it closed.

    The hand comes to rest on the axis about ``APPROACH_DISTANCE`` in front of the drawer (the
    distance varies by ``APPROACH_VARIATION`` between demonstrations) shortly before the
    approach step ``A`` (1–4 % of ``T`` earlier, at random), turning to the pushing
    orientation on the way; it then moves along the axis to the front, touching it at rest
    at ``C``, and pushes the drawer closed by ``T``. Each leg is a minimum-jerk segment.
    """
    y = drawer_env(drawer)
    a = y["drawer_axis"]
    dist = APPROACH_DISTANCE + APPROACH_VARIATION * float(rng.standard_normal())
    t_a = A - float(rng.uniform(0.5, 2.0)) * T / 50.0
    if not 0.5 < t_a < C:
        raise InvalidInputError(f"drawer {drawer.name!r}: no teacher timing for A={A}, C={C}")
    rot = tuple(tuple(float(v) for v in row) for row in y["hand_rotation"])
    approach = tuple(float(v) for v in drawer.front - dist * a)
    front = tuple(float(v) for v in drawer.front)
    closed = tuple(float(v) for v in drawer.closed_point)
    return [
        Waypoint(t_a, approach, rot),  # type: ignore[arg-type]
        Waypoint(float(C), front),  # type: ignore[arg-type]
        Waypoint(float(T), closed),  # type: ignore[arg-type]
    ]


def teacher_demos(
    problem: MotionProblem,
    drawers: Sequence[Drawer],
    noise_sigma: float = TEACHER_NOISE,
    smoothing: float = TEACHER_SMOOTHING,
    seed: int = 0,
) -> list[Demonstration]:
    """Demonstrations by the simulated teacher (:func:`ikkt.experiments.teacher.teach`)."""
    rng = np.random.default_rng(seed)
    C, A = contact_time(problem), approach_time(problem)
    out = []
    for dr in progress.track(drawers, "teacher demonstrations", unit="demo"):
        res = teach(
            problem.robot,
            HAND,
            teacher_waypoints(dr, problem.T, C, A, rng),
            problem.T,
            x_start=problem.x0,
            noise_sigma=noise_sigma,
            rng=rng,
            noise_smoothing=smoothing,
        )
        out.append(
            Demonstration(
                res.x,
                drawer_env(dr),
                prefix=problem.prefix,
                name=dr.name,
                tau=problem.tau,
                joint_names=problem.robot.joint_names,
                metadata={
                    "generator": "ikkt.experiments.teacher (minimum-jerk path + IK), lines up "
                    "with the axis before A",
                    "noise_sigma": noise_sigma,
                    "noise_smoothing": smoothing,
                    "max_tracking_error_m": res.max_tracking_error,
                },
            )
        )
    return out


# ============================================================================ solving
def initial_trajectory(problem: MotionProblem, y: Mapping[str, Array]) -> Array:
    """Joint-space minimum-jerk segments through IK solutions of the front and closed poses."""
    robot, C, T = problem.robot, contact_time(problem), problem.T
    rot = np.asarray(y["hand_rotation"])
    start = problem.x0
    q_c = solve_ik(robot, HAND, y["drawer_front"], rot, x0=start, rest=start).x
    q_t = solve_ik(robot, HAND, y["drawer_closed"], rot, x0=q_c, rest=q_c).x
    return joint_keyframe_path(start, [(C, q_c), (T, q_t)], T)


def solve_drawer(
    problem: MotionProblem,
    theta: Mapping[str, float],
    y: Mapping[str, Array],
    options: OptimizerOptions | None = None,
) -> Solution:
    """The better of two runs: from rest at :data:`READY` and from :func:`initial_trajectory`."""
    inits = [None, initial_trajectory(problem, y)]
    return optimize_multistart(
        problem, theta, y, inits, options or OPTIONS, max_violation=VIOLATION_TOL
    )


def evaluate_drawer(
    problem: MotionProblem, x: Array, y: Mapping[str, Array], solution: Solution | None = None
) -> dict[str, Any]:
    """Success measures of a closing motion.

    The drawer's front follows the deepest progress of the hand along the axis from ``C`` on,
    so the remaining opening is ``o − max_{t ≥ C} along_t``.

    Returns:
        ``closed`` (bool), ``final_error_m`` (remaining opening), ``max_axis_deviation_m`` (from
        ``C`` to ``T``), ``max_approach_deviation_m`` (distance from the axis from the approach
        step ``A`` to ``C``), ``max_violation`` (constraints and joint limits),
        ``joint_limits_ok``.
    """
    C, A = contact_time(problem), approach_time(problem)
    frame = axis_frame(np.asarray(y["drawer_axis"]))
    tip = problem.robot.frame_kinematics(x, [HAND]).position[:, 0]
    rel = (tip - np.asarray(y["drawer_front"])) @ frame
    opening = float(np.asarray(y["drawer_opening"]).reshape(-1)[0])
    progress = float(np.max(rel[C - 1 :, 0]))
    final_error = max(opening - progress, 0.0)
    deviation = float(np.max(np.linalg.norm(rel[C - 1 :, 1:], axis=1)))
    approach = float(np.max(np.linalg.norm(rel[A - 1 : C, 1:], axis=1)))
    viol = problem.evaluate(x, y).max_violation()
    robot = problem.robot
    excess = float(np.max(np.maximum(x - robot.upper, robot.lower - x)))
    out = {
        "closed": final_error <= CLOSED_TOL,
        "final_error_m": final_error,
        "max_axis_deviation_m": deviation,
        "max_approach_deviation_m": approach,
        "max_violation": viol,
        "joint_limits_ok": excess <= VIOLATION_TOL,
    }
    if solution is not None:
        out["converged"] = bool(solution.converged)
    return out


def success(m: Mapping[str, Any]) -> bool:
    """The success criterion of a drawer row: closed, on the axis while pushing, lined up with
    the axis from the approach step on (the teacher's approach), feasible, converged."""
    return bool(
        m["closed"]
        and m["max_axis_deviation_m"] <= AXIS_TOL
        and m["max_approach_deviation_m"] <= APPROACH_TOL
        and m["max_violation"] <= VIOLATION_TOL
        and m["joint_limits_ok"]
        and m.get("converged", True)
    )


# ============================================================================ the experiment
def learn_options(ridge: float = RIDGE) -> LearnOptions:
    """The drawer's inverse KKT settings.

    Teacher demonstrations (IK + smoothed noise) violate the constraints by about the noise, so
    the violations are reported in the result, not refused.
    """
    return LearnOptions(
        zero_features="report", active_tol=1e-3, ridge=ridge, constraint_violations="report"
    )


def reproduce(
    quick: bool = False,
    plots_dir: str | Path | None = None,
    noise_sigma: float = TEACHER_NOISE,
    seed: int = 0,
    ridge: float = RIDGE,
    robust: Learner | None = None,
    draws: int | None = None,
) -> dict[str, Any]:
    """Teacher demonstrations on two drawers; every method on the two held-out drawers.

    Args:
        quick: a reduced version (T = 25, 3 random draws, 3 refinement iterations) for tests.
        plots_dir: folder for the PNG figures (``None``: no plots).
        noise_sigma: the teacher's noise [rad].
        seed: random seed of the teacher and of the random θ draws.
        ridge: :attr:`ikkt.LearnOptions.ridge` of the default learner (``learned``).
        robust: the learner of the ``robust`` rows (default :func:`ikkt.learning.robust_learner`;
            the teacher's IK-tracked demonstrations are optimal for no θ of the family: it
            starts from the forward solver's motions and says so in its verdict).
        draws: random θ draws (default 50, quick 3).

    Returns:
        The JSON-friendly result: ``heldout`` rows and ``heldout_aggregate`` per method
        (:mod:`ikkt.experiments.heldout_tables`), ``acceptance`` (the issue's checks),
        ``theta_learned`` / ``theta_simplex`` (by name), ``identifiable``, ``drawers`` (the
        learned θ on all four drawers), ``teacher`` (the teacher's own motions checked with
        the same criterion), ``crossval`` (leave-one-drawer-out over all four teacher
        demonstrations, full runs only).
    """
    T = 25 if quick else 50
    problem = drawer_problem(T=T)
    drawers = default_drawers()
    demos = teacher_demos(problem, drawers, noise_sigma=noise_sigma, seed=seed)
    train = [d for d in demos if d.name in TRAIN]
    held = [d for d in demos if d.name not in TRAIN]
    opts = learn_options(ridge)
    learners = _learners(opts, quick)
    cache: dict[Any, Solution] = {}
    n_draws = (3 if quick else heldout_tables.RANDOM_DRAWS) if draws is None else draws
    robust = robust_learner() if robust is None else robust
    with progress.stage("held-out table"):
        rep = heldout_tables.heldout_table(
            problem, train, held, heldout_setup(problem), learners, robust=robust,
            draws=n_draws, seed=seed, cache=cache,
        )  # fmt: skip
    res = learn(problem, train, opts)
    theta = dict(res.theta)
    rows, sols = _solve_all(problem, drawers, theta)
    out: dict[str, Any] = {
        "experiment": "drawer",
        "quick": quick,
        "robot": problem.robot.name,
        "T": problem.T,
        "C": contact_time(problem),
        "A": approach_time(problem),
        "tau": problem.tau,
        "features": list(problem.parameters),
        "train": [d.name for d in train],
        "theta_learned": theta,
        "theta_simplex": rep.thetas.get("plain", {}),
        "identifiable": dict(res.identifiable),
        "unidentifiable_reasons": dict(res.identifiability.reasons),
        "learn_seconds": res.seconds,
        "demos": len(train),
        "teacher_noise_sigma": noise_sigma,
        "teacher_noise_smoothing": TEACHER_SMOOTHING,
        "teacher": [_teacher_row(problem, d) for d in demos],
        "kkt_residual_relative": [d.kkt_relative_after for d in res.demos],
        "objective_relative": res.objective_relative,
        "drawers": rows,
        "success_count": int(sum(r["success"] for r in rows)),
        "ridge": ridge,
        **heldout_tables.table_json(rep),
    }
    out["acceptance"] = acceptance(out)
    _crossval_and_plots(out, problem, drawers, demos, rep, sols, learners, cache, plots_dir)
    return out


def _learners(opts: LearnOptions, quick: bool) -> dict[str, Learner]:
    """The table's learners: ridge inverse KKT (``learned``), plain, refinement."""
    return {
        "learned": kkt_learner(opts),
        "plain": kkt_learner(replace(opts, ridge=0.0)),
        "refine": refine_learner(opts, RefineOptions(max_iterations=3 if quick else 15)),
    }


def _crossval_and_plots(
    out: dict[str, Any],
    problem: MotionProblem,
    drawers: Sequence[Drawer],
    demos: Sequence[Demonstration],
    rep: HeldoutReport,
    sols: Mapping[str, Solution],
    learners: Mapping[str, Learner],
    cache: dict[Any, Solution],
    plots_dir: str | Path | None,
) -> None:
    """Leave-one-drawer-out (full runs) and the figures, into ``out``."""
    setup = heldout_setup(problem)
    quick = bool(out["quick"])
    train = [d for d in demos if d.name in TRAIN]
    held = [d for d in demos if d.name not in TRAIN]
    if not quick:
        with progress.stage("leave-one-drawer-out"):
            cv = cross_validate(
                problem,
                demos,
                frame=HAND,
                learners={"learned": learners["learned"]},
                solve=setup.solve,
                success=setup.success,
                cache=cache,
            )
        out["crossval"] = {"rows": cv.rows, "aggregate": cv.aggregate}
    with progress.stage("figure data"):
        out["figure_data"] = _figure_data(problem, train, held, sols, rep, setup, cache)
    if plots_dir is not None:
        from .figures import plot_result

        out["plots"] = plot_result(out, plots_dir)


def heldout_setup(problem: MotionProblem) -> heldout_tables.HeldoutSetup:
    """The drawer's frame, multistart solve, success criterion, keyframes and measures."""
    C = contact_time(problem)

    def ok(pb: MotionProblem, x: Array, y: Mapping[str, Array], sol: Solution | None) -> bool:
        return success(evaluate_drawer(pb, x, y, sol))

    def keyframes(pb: MotionProblem, y: Mapping[str, Array]) -> list[tuple[int, Array, Array]]:
        rot = np.asarray(y["hand_rotation"])
        return [(C, y["drawer_front"], rot), (pb.T, y["drawer_closed"], rot)]

    def measures(pb: MotionProblem, x: Array, y: Mapping[str, Array]) -> dict[str, Any]:
        m = evaluate_drawer(pb, x, y)
        keys = ("final_error_m", "max_axis_deviation_m", "max_approach_deviation_m")
        return {k: m[k] for k in keys}

    return heldout_tables.HeldoutSetup(
        frame=HAND, solve=solve_drawer, success=ok, keyframes=keyframes, measures=measures
    )


def _teacher_row(problem: MotionProblem, d: Demonstration) -> dict[str, Any]:
    """The teacher's recorded motion under the success criterion; its constraint violations
    are the recording noise's (≈ 0.3 mm), so feasibility is checked to ``TEACHER_VIOLATION``."""
    m = {"name": d.name, "train": d.name in TRAIN, **evaluate_drawer(problem, d.x, d.y)}
    m["success"] = success({**m, "max_violation": max(m["max_violation"] - TEACHER_VIOLATION, 0)})
    return m


def acceptance(result: Mapping[str, Any]) -> dict[str, Any]:
    """The issue's acceptance checks on the held-out drawers (JSON-ready).

    ``learned`` mean RMS task distance ≤ 0.5 × ``uniform``'s and below the best random
    draw's; ``uniform`` and the median random draw fail on at least half of the held-out
    drawers; ``learned`` succeeds on all.
    """
    agg = result["heldout_aggregate"]
    rows = [r for r in result["heldout"] if r["method"] == "uniform"]
    n = len(rows)
    learned, uniform = agg["learned"], agg["uniform"]
    out: dict[str, Any] = {
        "ratio_learned_uniform": _ratio(learned["rms_task_mean"], uniform["rms_task_mean"]),
        "uniform_failures": int(sum(not r["success"] for r in rows)),
        "learned_successes": int(learned["success_count"]),
        "scenes": n,
    }
    ok = (
        out["ratio_learned_uniform"] is not None
        and out["ratio_learned_uniform"] <= 0.5
        and 2 * out["uniform_failures"] >= n
        and out["learned_successes"] == n
    )
    if "random" in agg:
        r = agg["random"]
        out["random_best_rms_task"] = r["best"]["rms_task_mean"]
        out["median_random_failures"] = int(sum(v < 0.5 for v in r["scene_success_rate"].values()))
        ok = ok and (
            learned["rms_task_mean"] is not None
            and r["best"]["rms_task_mean"] is not None
            and learned["rms_task_mean"] < r["best"]["rms_task_mean"]
            and 2 * out["median_random_failures"] >= n
            and (r["draws"] >= 50 or bool(result.get("quick")))
        )
    out["accepted"] = bool(ok)
    return out


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b <= 0 else float(a) / float(b)


def _solve_all(
    problem: MotionProblem, drawers: Sequence[Drawer], theta: Mapping[str, float]
) -> tuple[list[dict[str, Any]], dict[str, Solution]]:
    rows = []
    sols: dict[str, Solution] = {}
    envs = [drawer_env(dr) for dr in drawers]
    solved = parallel.ordered_map(lambda y: solve_drawer(problem, theta, y), envs)
    triples = zip(drawers, envs, solved, strict=True)
    for dr, y, sol in progress.track(triples, "learned θ on every drawer", len(drawers), "drawer"):
        sols[dr.name] = sol
        m = evaluate_drawer(problem, sol.x, y, sol)
        m = {"name": dr.name, "train": dr.name in TRAIN, **m}
        m["success"] = success(m)
        rows.append(m)
    return rows, sols


#: PR2 frames drawn as the arm's skeleton
PR2_CHAIN = (
    "torso_lift_link",
    "r_shoulder_pan_link",
    "r_shoulder_lift_link",
    "r_elbow_flex_link",
    "r_wrist_flex_link",
    "r_gripper_palm_link",
    "r_gripper_tool_frame",
)


def shelf_scene(
    drawers: Sequence[Drawer],
    fronts: Mapping[str, Array] | None = None,
    with_robot: bool = True,
) -> list[dict[str, Any]]:
    """Shapes for :mod:`ikkt.experiments.plots`: the shelf, the drawers (fronts at ``fronts``,
    default open) and, ``with_robot``, boxes for the PR2's base and torso."""
    shapes: list[dict[str, Any]] = [
        # the PR2's base and torso, for orientation (not part of the kinematic model)
        {
            "kind": "box",
            "center": (0.0, 0.0, 0.15),
            "rotation": np.eye(3),
            "size": (0.67, 0.67, 0.3),
            "color": "0.6",
            "alpha": 0.25,
        },
        {
            "kind": "box",
            "center": (-0.08, 0.0, 0.75),
            "rotation": np.eye(3),
            "size": (0.3, 0.35, 0.9),
            "color": "0.6",
            "alpha": 0.2,
        },
    ]
    if not with_robot:
        shapes = []
    ys = [d.y for d in drawers]
    zs = [d.z for d in drawers]
    depth = 0.4
    center = np.array([SHELF_X + depth / 2, np.mean(ys), np.mean(zs)])
    size = np.array([depth, np.ptp(ys) + FRONT_SIZE[0] + 0.06, np.ptp(zs) + FRONT_SIZE[1] + 0.06])
    shapes.append(
        {
            "kind": "box",
            "center": center,
            "rotation": np.eye(3),
            "size": size,
            "color": "burlywood",
            "alpha": 0.15,
        }
    )
    for d in drawers:
        a = np.asarray(d.axis, dtype=float)
        front = d.front if fronts is None else np.asarray(fronts[d.name])
        out_len = float((d.closed_point - front) @ a)
        if out_len > 1e-4:
            shapes.append(
                {
                    "kind": "box",
                    "center": front + 0.5 * out_len * a,
                    "rotation": axis_frame(a),
                    "size": (out_len, FRONT_SIZE[0] * 0.9, FRONT_SIZE[1] * 0.9),
                    "color": "peru",
                    "alpha": 0.35,
                }
            )
        shapes.append(
            {
                "kind": "box",
                "center": front - 0.01 * a,
                "rotation": axis_frame(a),
                "size": (0.02, FRONT_SIZE[0], FRONT_SIZE[1]),
                "color": "saddlebrown",
                "alpha": 0.6,
            }
        )
        shapes.append(
            {
                "kind": "line",
                "points": np.array([d.front - 0.15 * a, d.closed_point]),
                "color": "k",
                "style": ":",
            }
        )
    return shapes


def _figure_data(
    problem: MotionProblem,
    train: Sequence[Demonstration],
    held: Sequence[Demonstration],
    sols: Mapping[str, Solution],
    rep: HeldoutReport,
    setup: heldout_tables.HeldoutSetup,
    cache: dict[Any, Solution],
) -> dict[str, Any]:
    """What the figures need (:mod:`ikkt.experiments.figures`): the teacher's demonstrations
    with the learned θ̂'s motions, training and held-out, every method's held-out motions and
    the key-frame motions (θ̂ on every drawer)."""
    C = contact_time(problem)
    steps = sorted({1, C // 2, C, (C + problem.T) // 2, problem.T})

    def item(d: Demonstration) -> dict[str, Any]:
        return {"name": d.name, "demo": d.x, "motion": sols[d.name].x}

    return {
        "frame": HAND,
        "tau": problem.tau,
        "x0": problem.x0,
        "train": [item(d) for d in train],
        "heldout": [item(d) for d in held],
        "heldout_motions": heldout_tables.figure_motions(rep),
        "keyframes": [
            {"name": dr.name, "x": sols[dr.name].x, "y": drawer_env(dr), "steps": steps}
            for dr in default_drawers()
        ],
    }


def _fmt(v: float) -> str:
    return f"{v:.4f}" if v == 0 or v >= 1e-3 else f"{v:.2e}"


def format_table(result: Mapping[str, Any]) -> str:
    """The learned θ, the held-out table and the learned θ on all four drawers, as text."""
    lines = [
        f"Drawer closing, {result['robot']}, T={result['T']}, A={result['A']}, C={result['C']}, "
        f"{result['demos']} teacher demonstrations ({', '.join(result['train'])}; noise σ = "
        f"{result['teacher_noise_sigma']:g} rad)",
        f"{'Feature':<15} {'Learned θ':>11} {'simplex QP':>11}",
        "-" * 39,
    ]
    for k in result["features"]:
        tag = "" if result["identifiable"][k] else "   (flat KKT loss: not identifiable)"
        lines.append(
            f"{k:<15} {_fmt(result['theta_learned'][k]):>11} "
            f"{_fmt(result['theta_simplex'].get(k, 0.0)):>11}{tag}"
        )
    lines.append(
        f"Learned θ: inverse KKT with ridge ρ = {result['ridge']:g}·tr(Q)/p; unexplained share "
        f"of the cost gradient {result['objective_relative']:.2f}"
    )
    lines += ["", "held-out drawers (distance to the teacher's own motions):"]
    lines.append(heldout_tables.format_table(result))
    a = result["acceptance"]
    lines.append(
        f"learned/uniform rms task {a['ratio_learned_uniform']:.2f}; uniform fails "
        f"{a['uniform_failures']}/{a['scenes']}; median random fails "
        f"{a.get('median_random_failures', '—')}/{a['scenes']}; accepted: {a['accepted']}"
    )
    lines.append("")
    head = (
        f"{'drawer (learned θ)':<19} {'demo':>5} {'closed':>7} {'left open':>10} "
        f"{'off axis':>9} {'approach':>9} {'violation':>10} {'success':>8}"
    )
    lines += [head, "-" * len(head)]
    for r in result["drawers"]:
        lines.append(
            f"{r['name']:<19} {'yes' if r['train'] else 'no':>5} "
            f"{'yes' if r['closed'] else 'no':>7} {r['final_error_m'] * 1000:>7.2f} mm "
            f"{r['max_axis_deviation_m'] * 1000:>6.2f} mm "
            f"{r['max_approach_deviation_m'] * 1000:>6.1f} mm {r['max_violation']:>10.1e} "
            f"{'yes' if r['success'] else 'NO':>8}"
        )
    lines.append(f"success: {result['success_count']}/{len(result['drawers'])} drawers")
    teach_ok = sum(r["success"] for r in result["teacher"])
    lines.append(
        f"the teacher's own motions succeed on {teach_ok}/{len(result['teacher'])} "
        f"(feasibility to {TEACHER_VIOLATION * 1000:g} mm: the recording noise)"
    )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt reproduce drawer [--json PATH] [--plots DIR] [--noise S] [--quick]``."""
    return run_experiment(
        argv,
        prog="ikkt reproduce drawer",
        description="Closing drawers with a PR2 (paper §5.2): teacher demonstrations on two "
        "drawers, inverse KKT learning, and every method (learned, plain, refine, robust, "
        "uniform, random, ProMP, DMP) on the two held-out drawers.",
        reproduce=reproduce,
        format_table=format_table,
        accepted=lambda r: bool(r["acceptance"]["accepted"]),
        noise_default=TEACHER_NOISE,
        noise_help=f"the teacher's noise [rad] (default {TEACHER_NOISE:g})",
        quick_help="reduced version (T=25, 3 random draws)",
    )
