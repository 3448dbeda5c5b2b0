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
touch (eq)    progress along the axis from the front = 0                     C
shelf (ineq)  progress along the axis ≤ the closed position (the drawer      1..T
              stops when closed; the hand does not enter the shelf)
drawer_clear  tool outside the open drawer before the contact (ineq)         1..C−1
joint_limits  joint limits (ineq)                                            1..T
============  =============================================================  ==========

Demonstrations come from :mod:`ikkt.experiments.teacher` (minimum-jerk hand path, tracked by
inverse kinematics, smooth noise), not from the optimizer; θ is learned from two of them and
the learned problem is solved for all four drawers.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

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
from ikkt.learning import LearnOptions, learn
from ikkt.problem import MotionProblem
from ikkt.robot import Robot
from ikkt.robots import pr2_right_arm
from ikkt.solve import OptimizerOptions, Solution, optimize_multistart

from ._common import FEATURE_SCALES, contact_time
from .runner import run_experiment
from .teacher import Waypoint, joint_keyframe_path, minimum_jerk, solve_ik, teach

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
#: parameters in θ order, as the paper's Table 2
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
)
#: fixed scale factors (``A`` entries), as in the box experiment
#: forward solver settings
OPTIONS = OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-8)
#: success thresholds: closed to 1 cm, on the axis to 1 cm, constraints met to 1e-4
CLOSED_TOL = 0.01
AXIS_TOL = 0.01
VIOLATION_TOL = 1e-4
#: the teacher's noise [rad] and its smoothing [steps]
TEACHER_NOISE = 2e-4
TEACHER_SMOOTHING = 3.0
#: distance [m] in front of the drawer from which the teacher pushes straight along the axis
APPROACH_DISTANCE = 0.10
#: ridge weight ρ of the regularised QP, relative to the mean diagonal of Q
RIDGE = 1e-4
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
        anyway), and ``drawer_opening`` (1,) [m].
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
    return pb


# ============================================================================ the teacher
def _crossing_fraction(fraction: float) -> float:
    """``u`` with ``minimum_jerk(u) = fraction`` (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(minimum_jerk(mid)) < fraction:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def teacher_waypoints(drawer: Drawer, T: int, C: int) -> list[Waypoint]:
    """The teacher's plan: to a point in front of the drawer, then straight along its axis.

    The hand stops ``APPROACH_DISTANCE`` in front of the drawer, aligned with the axis, then
    pushes to the closed position by ``T`` in one minimum-jerk stroke timed so that it passes
    the front (the contact) at step ``C``.
    """
    y = drawer_env(drawer)
    a = y["drawer_axis"]
    d, o = APPROACH_DISTANCE, drawer.opening
    u_c = _crossing_fraction(d / (d + o))
    t_a = (C - u_c * T) / (1.0 - u_c)
    if not 0.5 < t_a < C:
        raise InvalidInputError(f"drawer {drawer.name!r}: no teacher timing for C={C}, T={T}")
    rot = tuple(tuple(float(v) for v in row) for row in y["hand_rotation"])
    approach = tuple(float(v) for v in drawer.front - d * a)
    closed = tuple(float(v) for v in drawer.closed_point)
    return [Waypoint(t_a, approach, rot), Waypoint(float(T), closed)]  # type: ignore[arg-type]


def teacher_demos(
    problem: MotionProblem,
    drawers: Sequence[Drawer],
    noise_sigma: float = TEACHER_NOISE,
    smoothing: float = TEACHER_SMOOTHING,
    seed: int = 0,
) -> list[Demonstration]:
    """Demonstrations by the simulated teacher (:func:`ikkt.experiments.teacher.teach`)."""
    rng = np.random.default_rng(seed)
    C = contact_time(problem)
    out = []
    for dr in drawers:
        res = teach(
            problem.robot,
            HAND,
            teacher_waypoints(dr, problem.T, C),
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
                    "generator": "ikkt.experiments.teacher (minimum-jerk path + IK)",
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
        ``C`` to ``T``), ``max_violation`` (constraints and joint limits), ``joint_limits_ok``.
    """
    C = contact_time(problem)
    frame = axis_frame(np.asarray(y["drawer_axis"]))
    tip = problem.robot.frame_kinematics(x, [HAND]).position[:, 0]
    rel = (tip - np.asarray(y["drawer_front"])) @ frame
    opening = float(np.asarray(y["drawer_opening"]).reshape(-1)[0])
    progress = float(np.max(rel[C - 1 :, 0]))
    final_error = max(opening - progress, 0.0)
    deviation = float(np.max(np.linalg.norm(rel[C - 1 :, 1:], axis=1)))
    viol = problem.evaluate(x, y).max_violation()
    robot = problem.robot
    excess = float(np.max(np.maximum(x - robot.upper, robot.lower - x)))
    out = {
        "closed": final_error <= CLOSED_TOL,
        "final_error_m": final_error,
        "max_axis_deviation_m": deviation,
        "max_violation": viol,
        "joint_limits_ok": excess <= VIOLATION_TOL,
    }
    if solution is not None:
        out["converged"] = bool(solution.converged)
    return out


def success(m: Mapping[str, Any]) -> bool:
    """The success criterion of a drawer row (closed, on the axis, feasible, converged)."""
    return bool(
        m["closed"]
        and m["max_axis_deviation_m"] <= AXIS_TOL
        and m["max_violation"] <= VIOLATION_TOL
        and m["joint_limits_ok"]
        and m.get("converged", True)
    )


# ============================================================================ the experiment
def reproduce(
    quick: bool = False,
    plots_dir: str | Path | None = None,
    noise_sigma: float = TEACHER_NOISE,
    seed: int = 0,
    ridge: float = RIDGE,
) -> dict[str, Any]:
    """Teacher demonstrations on two drawers, inverse KKT, then all four drawers with θ̂.

    Args:
        quick: a reduced version (T = 25) for tests.
        plots_dir: folder for the PNG figures (``None``: no plots).
        noise_sigma: the teacher's noise [rad].
        seed: random seed of the noise.
        ridge: :attr:`ikkt.LearnOptions.ridge` of the θ used for the drawers.

    Returns:
        The JSON-friendly result: ``theta_learned`` (by name), ``identifiable``, ``drawers``
        (per drawer: ``name``, ``train``, ``closed``, ``final_error_m``,
        ``max_axis_deviation_m``, ``max_violation``, ``success``...), ``success_count``; and
        the same for the plain simplex QP (``theta_simplex``, ``drawers_simplex``,
        ``success_count_simplex``).
    """
    T = 25 if quick else 50
    problem = drawer_problem(T=T)
    drawers = default_drawers()
    train = [d for d in drawers if d.name in TRAIN]
    demos = teacher_demos(problem, train, noise_sigma=noise_sigma, seed=seed)
    t0 = time.perf_counter()
    # teacher demonstrations (IK + smoothed noise) violate the constraints by about the noise:
    # reported in the result, not refused
    opts = LearnOptions(
        zero_features="report", active_tol=1e-3, ridge=ridge, constraint_violations="report"
    )
    res = learn(problem, demos, opts)
    theta = dict(res.theta)
    learn_seconds = time.perf_counter() - t0
    plain = learn(problem, demos, replace(opts, ridge=0.0))
    rows, sols = _solve_all(problem, drawers, theta)
    rows_plain, _ = _solve_all(problem, drawers, dict(plain.theta))
    demo_checks = [{"name": d.name, **evaluate_drawer(problem, d.x, d.y)} for d in demos]
    out: dict[str, Any] = {
        "experiment": "drawer",
        "robot": problem.robot.name,
        "T": problem.T,
        "C": contact_time(problem),
        "tau": problem.tau,
        "features": list(problem.parameters),
        "theta_learned": theta,
        "identifiable": dict(res.identifiable),
        "unidentifiable_reasons": dict(res.identifiability.reasons),
        "learn_seconds": learn_seconds,
        "demos": len(demos),
        "teacher_noise_sigma": noise_sigma,
        "teacher_noise_smoothing": TEACHER_SMOOTHING,
        "demo_checks": demo_checks,
        "kkt_residual_relative": [d.kkt_relative_after for d in res.demos],
        "drawers": rows,
        "success_count": int(sum(r["success"] for r in rows)),
        "ridge": ridge,
        "theta_simplex": dict(plain.theta),
        "drawers_simplex": rows_plain,
        "success_count_simplex": int(sum(r["success"] for r in rows_plain)),
    }
    if plots_dir is not None:
        out["plots"] = _plots(problem, drawers, demos, sols, out, Path(plots_dir))
    return out


def _solve_all(
    problem: MotionProblem, drawers: Sequence[Drawer], theta: Mapping[str, float]
) -> tuple[list[dict[str, Any]], dict[str, Solution]]:
    rows = []
    sols: dict[str, Solution] = {}
    for dr in drawers:
        y = drawer_env(dr)
        sol = solve_drawer(problem, theta, y)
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
    """Shapes for :mod:`ikkt.plots`: the shelf, the drawers (fronts at ``fronts``, default
    open) and, ``with_robot``, boxes for the PR2's base and torso."""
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


def _plots(
    problem: MotionProblem,
    drawers: Sequence[Drawer],
    demos: Sequence[Demonstration],
    sols: Mapping[str, Solution],
    result: Mapping[str, Any],
    folder: Path,
) -> dict[str, str]:
    from . import plots

    files: dict[str, str] = {}
    names = list(problem.parameters)
    n_dr = len(result["drawers"])
    learned = {
        f"ridge-regularised (used; {result['success_count']}/{n_dr} drawers)": [
            result["theta_learned"][k] for k in names
        ],
        f"plain simplex QP ({result['success_count_simplex']}/{n_dr} drawers)": [
            result["theta_simplex"][k] for k in names
        ],
    }
    files["weights"] = str(
        plots.plot_weights(
            names,
            None,
            learned,
            folder / "drawer_weights.png",
            title="Drawer closing: θ̂ (Σ = 1) learned from 2 teacher demonstrations",
        )
    )
    demo_names = [d.name for d in demos]
    files["paths"] = str(
        plots.plot_paths(
            problem.robot,
            HAND,
            [d.x for d in demos],
            [sols[n].x for n in demo_names],
            folder / "drawer_paths.png",
            labels=demo_names,
            scenes=[shelf_scene(drawers, with_robot=False) for _ in demos],
            title="Drawer closing: tool paths, teacher demonstrations vs reproduced with θ̂",
        )
    )
    C = contact_time(problem)
    for dr in drawers:
        x = sols[dr.name].x
        tip = problem.robot.frame_kinematics(x, [HAND]).position[:, 0]
        a = np.asarray(dr.axis, dtype=float)
        times = sorted({1, C // 2, C, (C + problem.T) // 2, problem.T})
        # drawer front at the last key frame
        progress = max(float((tip[C - 1 :] - dr.front).max(axis=0) @ a), 0.0)
        fronts = {d.name: d.front for d in drawers}
        fronts[dr.name] = dr.front + min(progress, dr.opening) * a
        key = dr.name.replace(" ", "_")
        files[f"robot_{key}"] = str(
            plots.plot_robot_keyframes(
                problem.robot,
                x,
                folder / f"drawer_robot_{key}.png",
                frames=PR2_CHAIN,
                times=times,
                scene=shelf_scene(drawers, fronts),
                title=f"Drawer '{dr.name}' with θ̂: key frames t = {times}",
                views=((20.0, -150.0), (5.0, -100.0)),
            )
        )
    return files


def _fmt(v: float) -> str:
    return f"{v:.4f}" if v == 0 or v >= 1e-3 else f"{v:.2e}"


def format_table(result: Mapping[str, Any]) -> str:
    """The learned θ (paper's Figure 2) and the success table per drawer, as text."""
    lines = [
        f"Drawer closing, {result['robot']}, T={result['T']}, C={result['C']}, "
        f"{result['demos']} teacher demonstrations (noise σ = "
        f"{result['teacher_noise_sigma']:g} rad)",
        f"{'Feature':<12} {'Learned θ':>11} {'simplex QP':>11}",
        "-" * 36,
    ]
    for k in result["features"]:
        tag = "" if result["identifiable"][k] else "   (flat KKT loss: not identifiable)"
        lines.append(
            f"{k:<12} {_fmt(result['theta_learned'][k]):>11} "
            f"{_fmt(result['theta_simplex'][k]):>11}{tag}"
        )
    lines.append(
        f"Learned θ: inverse KKT with ridge ρ = {result['ridge']:g}·tr(Q)/p (used below); "
        f"simplex QP alone: {result['success_count_simplex']}/{len(result['drawers'])} drawers"
    )
    lines.append(f"learning took {result['learn_seconds']:.3f} s")
    lines.append("")
    head = (
        f"{'drawer':<13} {'demo':>5} {'closed':>7} {'left open':>10} {'off axis':>9} "
        f"{'violation':>10} {'success':>8}"
    )
    lines += [head, "-" * len(head)]
    for r in result["drawers"]:
        lines.append(
            f"{r['name']:<13} {'yes' if r['train'] else 'no':>5} "
            f"{'yes' if r['closed'] else 'no':>7} {r['final_error_m'] * 1000:>7.2f} mm "
            f"{r['max_axis_deviation_m'] * 1000:>6.2f} mm {r['max_violation']:>10.1e} "
            f"{'yes' if r['success'] else 'NO':>8}"
        )
    lines.append(f"success: {result['success_count']}/{len(result['drawers'])} drawers")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt reproduce drawer [--json PATH] [--plots DIR] [--noise S] [--quick]``."""
    return run_experiment(
        argv,
        prog="ikkt reproduce drawer",
        description="Closing drawers with a PR2 (paper §5.2): teacher demonstrations on two "
        "drawers, inverse KKT learning, and the learned problem on all four.",
        reproduce=reproduce,
        format_table=format_table,
        accepted=lambda r: r["success_count"] == len(r["drawers"]),
        noise_default=TEACHER_NOISE,
        noise_help=f"the teacher's noise [rad] (default {TEACHER_NOISE:g})",
        quick_help="reduced version (T=25)",
    )
