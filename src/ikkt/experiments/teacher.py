"""A demonstrator that is not the optimizer: smooth hand paths tracked by inverse kinematics.

Real demonstrations (kinesthetic teaching, teleoperation) are not optima of our cost function.
To test learning on such data without a robot, :func:`teach` plays a human teacher:

1. the hand follows a piecewise **minimum-jerk** path in task space through given waypoints
   (e.g. an approach point, the contact point and the pushed point), each segment starting
   and ending at rest (``s(u) = 10u³ − 15u⁴ + 6u⁵``), with the orientation interpolated along
   the geodesic between waypoint orientations;
2. each time step's hand pose is tracked by damped least-squares inverse kinematics
   (:func:`solve_ik`), warm-started from the previous configuration, with a small pull towards
   a rest posture in the Jacobian's null space;
3. small Gaussian noise is added to the joint values (sensor noise, a trembling hand).

Kinematics come from :meth:`ikkt.Robot.frame_pose` and :meth:`ikkt.Robot.frame_jacobian`
(pinocchio); nothing here calls :func:`ikkt.optimize`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ikkt.checks import as_float_array
from ikkt.errors import InvalidInputError
from ikkt.robot import Robot

Array = NDArray[np.float64]


@dataclass
class IKResult:
    """Result of :func:`solve_ik`.

    Attributes:
        x: ``(n,)`` configuration [rad].
        position_error: remaining position error [m].
        rotation_error: remaining rotation error [rad] (0 when no rotation was asked for).
        iterations: iterations taken.
        converged: both errors below the tolerances.
    """

    x: Array
    position_error: float
    rotation_error: float
    iterations: int
    converged: bool


def pose_error(
    robot: Robot,
    x: Array,
    frame: str,
    position: Array,
    rotation: Array | None,
) -> tuple[Array, Array]:
    """World-frame pose error ``[p* − p; log3(R* Rᵀ)]`` and the matching ``(6, n)`` Jacobian.

    Without a rotation the error and Jacobian have the 3 position rows only.
    """
    p, R = robot.frame_pose(x, frame)
    J = robot.frame_jacobian(x, frame)
    e_p = np.asarray(position) - p
    if rotation is None:
        return e_p, J[:3]
    e_r = pin.log3(np.asarray(rotation) @ R.T)
    return np.concatenate([e_p, e_r]), J


def solve_ik(
    robot: Robot,
    frame: str,
    position: ArrayLike,
    rotation: ArrayLike | None = None,
    x0: ArrayLike | None = None,
    rest: ArrayLike | None = None,
    damping: float = 1e-3,
    rest_gain: float = 0.05,
    rotation_weight: float = 0.3,
    max_iterations: int = 200,
    tol_position: float = 1e-6,
    tol_rotation: float = 1e-5,
    limit_margin: float = 1e-3,
    rest_tol: float | None = None,
) -> IKResult:
    """Damped least-squares inverse kinematics for one frame pose.

    Iterates ``Δx = Jᵀ(JJᵀ + d²I)⁻¹ e + (I − J⁺J) k (x_rest − x)`` with ``e`` the weighted pose
    error (:func:`pose_error`), clipping ``x`` into the joint limits (minus ``limit_margin``).

    Args:
        robot: the robot.
        frame: the frame to place.
        position: ``(3,)`` world target [m].
        rotation: ``(3, 3)`` world target rotation, or ``None`` for position only.
        x0: ``(n,)`` start (default ``robot.home``).
        rest: ``(n,)`` posture pulled towards in the null space (default: ``x0``).
        damping: ``d`` [m] of the damped pseudo-inverse.
        rest_gain: ``k`` of the null-space pull per iteration.
        rotation_weight: weight [m/rad] of rotation errors against position errors.
        max_iterations: iteration limit.
        tol_position: position tolerance [m].
        tol_rotation: rotation tolerance [rad].
        limit_margin: distance [rad] kept from joint limits.
        rest_tol: once the pose is reached, go on until the last step is below this [rad]
            (with ``rest_gain = 1``: the configuration nearest ``rest``, locally, that
            reaches the pose); ``None``: stop as soon as the pose is reached.
    """
    tgt_p = as_float_array(position, "IK position", (3,))
    tgt_r = None if rotation is None else as_float_array(rotation, "IK rotation", (3, 3))
    x = robot.home.copy() if x0 is None else robot.check_configuration(x0, "x0").copy()
    x_rest = x.copy() if rest is None else robot.check_configuration(rest, "rest")
    lo = np.where(np.isfinite(robot.lower), robot.lower + limit_margin, -np.inf)
    hi = np.where(np.isfinite(robot.upper), robot.upper - limit_margin, np.inf)
    w = np.ones(3 if tgt_r is None else 6)
    if tgt_r is not None:
        w[3:] = rotation_weight
    ep = er = step = np.inf
    it = 0
    for it in range(1, max_iterations + 1):  # noqa: B007 - reported below
        e, J = pose_error(robot, x, frame, tgt_p, tgt_r)
        ep = float(np.linalg.norm(e[:3]))
        er = float(np.linalg.norm(e[3:])) if tgt_r is not None else 0.0
        reached = ep <= tol_position and er <= tol_rotation
        if reached and (rest_tol is None or step <= rest_tol):
            break
        Jw, ew = J * w[:, None], e * w
        A = Jw @ Jw.T + damping**2 * np.eye(Jw.shape[0])
        dx = Jw.T @ np.linalg.solve(A, ew)
        pinv = Jw.T @ np.linalg.solve(A, Jw)
        dx += (np.eye(robot.n) - pinv) @ (rest_gain * (x_rest - x))
        step = float(np.max(np.abs(dx)))
        if step > 0.3:
            dx *= 0.3 / step
        x = np.clip(x + dx, lo, hi)
    e, _ = pose_error(robot, x, frame, tgt_p, tgt_r)
    ep = float(np.linalg.norm(e[:3]))
    er = float(np.linalg.norm(e[3:])) if tgt_r is not None else 0.0
    return IKResult(x, ep, er, it, ep <= tol_position * 10 and er <= tol_rotation * 10)


def minimum_jerk(u: ArrayLike) -> Array:
    """The minimum-jerk time scaling ``s(u) = 10u³ − 15u⁴ + 6u⁵`` on ``u ∈ [0, 1]``."""
    uu = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    out: Array = uu**3 * (10.0 - 15.0 * uu + 6.0 * uu**2)
    return out


def joint_keyframe_path(
    start: ArrayLike, keyframes: Sequence[tuple[int, ArrayLike]], T: int
) -> Array:
    """Minimum-jerk segments in joint space from ``start`` through keyframes.

    Args:
        start: ``(n,)`` configuration at time 0.
        keyframes: ``(t_k, q_k)`` with increasing ``t_k`` in 1..T, the last at ``T``.
        T: number of steps.

    Returns:
        ``(T, n)`` configurations ``x_1..x_T`` (each segment at rest at its ends).
    """
    q_prev, t_prev = np.asarray(start, dtype=float), 0
    xs = np.empty((T, q_prev.size))
    for t_k, q_k in keyframes:
        q_k = np.asarray(q_k, dtype=float)
        for t in range(t_prev + 1, t_k + 1):
            u = (t - t_prev) / (t_k - t_prev)
            xs[t - 1] = q_prev + float(minimum_jerk(u)) * (q_k - q_prev)
        q_prev, t_prev = q_k, t_k
    if t_prev != T:
        raise ValueError(f"the last keyframe must be at T = {T}, not {t_prev}")
    return xs


@dataclass(frozen=True)
class Waypoint:
    """A hand pose the teacher passes at rest at a given time.

    Attributes:
        t: time in steps, ``0 < t ≤ T`` (the start pose is at ``t = 0``); need not be an
            integer (the path is sampled at the integer steps).
        position: ``(3,)`` world position [m].
        rotation: ``(3, 3)`` world rotation, or ``None`` to keep the previous one.
    """

    t: float
    position: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...] | None = None


def task_path(
    start_position: Array,
    start_rotation: Array,
    waypoints: Sequence[Waypoint],
    T: int,
) -> tuple[Array, Array]:
    """Minimum-jerk positions ``(T, 3)`` and geodesic rotations ``(T, 3, 3)`` at ``t = 1..T``.

    Segment ``i`` runs from waypoint ``i−1`` (the start at ``t = 0``) to waypoint ``i`` with the
    scaling :func:`minimum_jerk`; after the last waypoint the hand rests.

    Raises:
        InvalidInputError: waypoint times not increasing within ``1..T``.
    """
    times = [float(w.t) for w in waypoints]
    increasing = all(b > a for a, b in zip([0.0, *times], times, strict=False))
    if not times or not increasing or times[-1] > T:
        raise InvalidInputError(f"waypoint times must increase within (0, T={T}], got {times}")
    pos = np.empty((T, 3))
    rot = np.empty((T, 3, 3))
    steps = np.arange(1, T + 1, dtype=float)
    p0, R0, t0 = np.asarray(start_position, float), np.asarray(start_rotation, float), 0.0
    for wp in waypoints:
        p1 = np.asarray(wp.position, float)
        R1 = R0 if wp.rotation is None else np.asarray(wp.rotation, float)
        dR = pin.log3(R0.T @ R1)
        for i in np.flatnonzero((steps > t0) & (steps <= wp.t)):
            s = float(minimum_jerk((steps[i] - t0) / (wp.t - t0)))
            pos[i] = p0 + s * (p1 - p0)
            rot[i] = R0 @ pin.exp3(s * dR)
        p0, R0, t0 = p1, R1, float(wp.t)
    rest = steps > t0
    pos[rest] = p0
    rot[rest] = R0
    return pos, rot


@dataclass
class TeacherResult:
    """A taught motion.

    Attributes:
        x: ``(T, n)`` joint trajectory with the noise [rad].
        x_clean: ``(T, n)`` the tracked trajectory before the noise.
        position: ``(T, 3)`` the commanded hand path [m].
        rotation: ``(T, 3, 3)`` the commanded hand orientations.
        max_tracking_error: largest IK position error along the path [m].
    """

    x: Array
    x_clean: Array
    position: Array
    rotation: Array
    max_tracking_error: float


def teach(
    robot: Robot,
    frame: str,
    waypoints: Sequence[Waypoint],
    T: int,
    x_start: ArrayLike | None = None,
    noise_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
    rest: ArrayLike | None = None,
    noise_smoothing: float = 0.0,
) -> TeacherResult:
    """A demonstration by a simulated teacher (see the module docstring).

    Args:
        robot: the robot.
        frame: the hand frame.
        waypoints: poses passed at rest at their time steps.
        T: number of time steps.
        x_start: ``(n,)`` the configuration at ``t = 0`` (default ``robot.home``).
        noise_sigma: standard deviation [rad] of the noise on every joint value.
        rng: random generator (default: seeded with 0).
        rest: ``(n,)`` posture the IK pulls towards in its null space (default ``x_start``).
        noise_smoothing: standard deviation [time steps] of a Gaussian filter applied to the
            noise (0: white noise); a trembling hand is smooth at the recording rate.

    Returns:
        The motion (noisy and clean) and the commanded path.
    """
    x = robot.home.copy() if x_start is None else robot.check_configuration(x_start).copy()
    rest_x = x.copy() if rest is None else robot.check_configuration(rest, "rest")
    p0, R0 = robot.frame_pose(x, frame)
    pos, rot = task_path(p0, R0, waypoints, T)
    xs = np.empty((T, robot.n))
    worst = 0.0
    for t in range(T):
        ik = solve_ik(robot, frame, pos[t], rot[t], x0=x, rest=rest_x, max_iterations=100)
        x = ik.x
        xs[t] = x
        worst = max(worst, ik.position_error)
    rng = rng or np.random.default_rng(0)
    noisy = xs + smooth_noise(xs.shape, noise_sigma, noise_smoothing, rng)
    return TeacherResult(noisy, xs, pos, rot, worst)


def smooth_noise(
    shape: tuple[int, int], sigma: float, smoothing: float, rng: np.random.Generator
) -> Array:
    """``(T, n)`` Gaussian noise of standard deviation ``sigma``, filtered along time.

    White noise is convolved with a normalised Gaussian kernel of ``smoothing`` steps and
    rescaled so that every sample has standard deviation ``sigma`` again.
    """
    if sigma <= 0:
        return np.zeros(shape)
    white = rng.standard_normal(shape)
    if smoothing <= 0:
        return sigma * white
    half = int(np.ceil(4 * smoothing))
    k = np.exp(-0.5 * (np.arange(-half, half + 1) / smoothing) ** 2)
    k /= np.sqrt(np.sum(k * k))  # unit gain on the variance of white noise
    padded = np.pad(white, ((half, half), (0, 0)), mode="reflect")
    out = np.stack([np.convolve(padded[:, j], k, mode="valid") for j in range(shape[1])], axis=1)
    return np.asarray(sigma * out)
