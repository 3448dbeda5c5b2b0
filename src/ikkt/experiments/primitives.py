"""Learning-from-demonstration baselines: ProMP and DMP (package ``movement-primitives``).

Users who do not write a cost would pick a movement primitive instead. Both baselines here
work in the **task space of the tool frame**: the pose ``[p; log(R₀ᵀR)]`` (position [m] and
rotation vector [rad] relative to the start orientation ``R₀``), learned from the training
demonstrations' tool poses, conditioned on the held-out scene's start (the pose at ``x0``,
``t = 0``) and its task keyframes (e.g. the contact pose at ``C`` and the goal pose at ``T``,
given by the experiment; for a user's task, :func:`task_keyframes` reads them from the task's
own tool-frame targets), then tracked by damped least-squares inverse kinematics
(:func:`ikkt.experiments.teacher.solve_ik`, warm-started step by step). Keyframes without a
rotation (a position-only target) make both baselines work in the tool's **position** alone
(3-D, position-only IK): a 6-D pose there would condition on a rotation no target gave, and a
5-joint arm's IK misses poses it cannot reach. The training demonstrations' poses are taken
from their own starts, each rotation relative to its start's.

What the IK does with the joints the tracked path leaves free:

* **6-D** (a pose path): only a redundant arm's self-motion is free; it is pulled towards
  ``x0`` in the null space (``solve_ik``'s default ``rest_gain`` 0.05, stopping once the
  pose is reached).
* **3-D** (a position path): the tool's orientation is free too, and pulled towards ``x0``
  it stayed as at the start while the demonstrations turn it (the tutorial's wipe: 35° of
  tilt, 0.35 rad RMS from the held-out motions). A user of movement primitives keeps the
  demonstrated posture: each step takes the configuration nearest (locally) to
  :func:`demo_posture` at that step — ``x0`` plus the training demonstrations' mean joint
  motion from their own starts, at the same step — that reaches the position (null-space
  pull with gain 1 iterated to convergence, ``rest_tol``). On the tutorial's wipe this gives
  0.05 rad and 4–5° from the held-out motions; the position path, and so the task distance,
  is the same. Measured alternatives on the same folds: a joint-space ProMP (conditioned on
  ``x0`` and on an IK solution of each keyframe seeded from its mean there) about the same
  (0.05 rad; 37 against 40 mm at the grid); tracking the demonstrations' mean tool rotation
  second to the position worse (ProMP 0.06, DMP 0.09 rad). The demonstrations' posture in
  6-D instead of ``x0`` was measured too and was farther in joint space (ProMP on the box
  slide 0.171 → 0.181 rad, on the drawer 0.094 → 0.123 rad; the same task distance), so 6-D
  keeps ``x0``.

Only the training demonstrations and the held-out scene's parameters ``y`` and start enter a
prediction, never the held-out demonstration's motion. They know no constraints;
:func:`ikkt.evaluate_generalisation` reports where their motions violate the scene's.

* **ProMP** (``movement_primitives.promp.ProMP``, ``PROMP_WEIGHTS`` = 5 radial basis functions
  per dimension; the package's examples use 10–50 with many demonstrations, but with two
  demonstrations conditioning corrects the mean only near the conditioned times, and on the
  drawer's held-out scenes 3/5/10 bases gave 3.5–6.0 / 6.6–6.9 / 11.1–11.4 cm RMS): weights
  learned with ``imitate`` (the package's EM), a small
  isotropic prior ``PROMP_PRIOR`` added to the weight covariance (with two demonstrations
  the estimate is rank 1 and conditioning on a new scene needs a full-rank prior), then
  ``condition_position`` at ``t = 0`` and every keyframe (exactly: ``y_cov = 1e-10``).
* **DMP** (``movement_primitives.dmp.DMPWithFinalVelocity``, 10 weights per dimension): a
  DMP has no via points, so the motion is split at the keyframes into segments, one DMP each;
  a segment's forcing weights are the mean of the training demonstrations' (``imitate`` per
  demonstration), it starts where the previous one ended and ends at the keyframe with the
  demonstrations' mean velocity there. After a last keyframe before ``T``, a final segment
  ends at that keyframe plus the demonstrations' mean move over the remaining steps.

``movement_primitives`` is imported when a baseline is built; without it :func:`unavailable`
says why and the experiments skip these rows by name.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ikkt.demos import Demonstration
from ikkt.errors import IkktError
from ikkt.features import FrameOrientation, FramePosition
from ikkt.features.base import Target
from ikkt.learning.heldout import Predictor
from ikkt.optional import extra_hint
from ikkt.problem import MotionProblem

from .teacher import solve_ik

Array = NDArray[np.float64]
#: ``(problem, y) → [(t, position (3,), rotation (3, 3) or None), ...]``: a scene's task
#: keyframes, increasing ``t`` in ``1..T``; without a rotation at every one of them the
#: baselines work in the tool's position only (3-D)
Keyframes = Callable[
    [MotionProblem, Mapping[str, Array]], Sequence[tuple[int, Array, Array | None]]
]
#: basis functions of the ProMP per dimension
PROMP_WEIGHTS = 5
#: forcing-term weights of each DMP per dimension (the package's default)
DMP_WEIGHTS = 10
#: variance added to the ProMP weight covariance (task-space units, m and rad)
PROMP_PRIOR = 1e-4
#: position-only tracking: iterate until the null-space step towards the posture is below
#: this [rad]
POSTURE_TOL = 1e-6


def unavailable() -> str | None:
    """Why the baselines cannot run (``None`` when ``movement_primitives`` is importable)."""
    for mod in ("movement_primitives", "pytransform3d"):
        try:
            found = importlib.util.find_spec(mod) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            return f"{mod} is not installed: {extra_hint('baselines')}"
    return None


def _tool_poses(problem: MotionProblem, frame: str, xs: Array, R0: Array) -> Array:
    """``(len(xs), 6)`` task-space poses ``[p; log(R₀ᵀR)]`` of the configurations ``xs``."""
    kin = problem.robot.frame_kinematics(np.atleast_2d(xs), [frame])
    p, R = kin.position[:, 0], kin.rotation[:, 0]
    rv = np.array([pin.log3(R0.T @ Rt) for Rt in R])
    return np.hstack([p, rv])


def _start(problem: MotionProblem, frame: str) -> tuple[Array, Array]:
    """The scene's start pose ``(6,)`` (rotation vector 0) and its rotation ``R₀``."""
    _, R0 = problem.robot.frame_pose(problem.x0, frame)
    return _tool_poses(problem, frame, problem.x0, R0)[0], np.asarray(R0, dtype=float)


def _pose_vector(p: Array, R: Array | None, R0: Array) -> Array:
    """``[p; log(R₀ᵀR)]``, or ``p`` without a rotation."""
    p = np.asarray(p, dtype=float)
    if R is None:
        return p
    return np.concatenate([p, pin.log3(R0.T @ np.asarray(R, dtype=float))])


def track(
    problem: MotionProblem, frame: str, poses: Array, R0: Array, posture: Array | None = None
) -> Array:
    """``(T, n)`` joint path tracking task-space ``poses`` ``(T+1, 6)`` (row 0 = start) by IK,
    warm-started step by step, pulled towards ``x0`` in the null space; ``(T+1, 3)``
    positions: position-only IK. ``posture`` ``(T+1, n)``: at each step the configuration
    nearest (locally) ``posture[t]`` that reaches the pose (the null-space pull iterated to
    convergence) instead."""
    x = problem.x0.copy()
    out = np.empty((problem.T, problem.n))
    for t in range(1, problem.T + 1):
        R = R0 @ pin.exp3(poses[t, 3:]) if poses.shape[1] == 6 else None
        if posture is None:
            x = solve_ik(problem.robot, frame, poses[t, :3], R, x0=x, rest=problem.x0).x
        else:
            x = solve_ik(
                problem.robot, frame, poses[t, :3], R, x0=x, rest=posture[t],
                rest_gain=1.0, rest_tol=POSTURE_TOL,
            ).x  # fmt: skip
        out[t - 1] = x
    return out


def demo_posture(problem: MotionProblem, train: Sequence[Demonstration]) -> Array:
    """``(T+1, n)`` the posture the training demonstrations show, from the scene's start:
    ``x0 + mean_d (x_d(t) − x_d(0))``, each demonstration's joint motion from its own start
    (the robot's joint order)."""
    moves = [xs - xs[0] for xs in _from_starts(problem, train)]
    out: Array = problem.x0 + np.mean(moves, axis=0)
    return out


def _from_starts(problem: MotionProblem, train: Sequence[Demonstration]) -> list[Array]:
    """Each training demonstration's ``(T+1, n)`` motion from its own start (its prefix's
    last row; the robot's joint order); one on another horizon (``ikkt import --duration
    keep``) resampled onto the scene's ``T`` steps over its own duration (:func:`_on_horizon`:
    the primitives' time is the motion's phase)."""
    out = []
    for d in train:
        x, prefix, _ = _on_horizon(problem, d).check(problem)
        out.append(np.vstack([prefix[-1], x]))
    return out


def _on_horizon(problem: MotionProblem, d: Demonstration) -> Demonstration:
    """``d``, or on another horizon than ``problem``'s its motion at ``problem.T`` steps of
    its own duration (:meth:`Demonstration.resample`) on ``problem``'s time step."""
    tau = d.tau
    if d.T == problem.T and (tau is None or abs(tau - problem.tau) <= 1e-9 * problem.tau):
        return d
    start = problem.x0 if d.prefix is None or not len(d.prefix) else None
    return d.resample(problem.T, start=start).copy(tau=problem.tau)


def _tracked(
    problem: MotionProblem, frame: str, poses: Array, R0: Array, train: Sequence[Demonstration]
) -> Array:
    """:func:`track` of ``poses``: a 6-D pose path pulled towards ``x0``, a 3-D position path
    towards the demonstrations' posture (:func:`demo_posture`)."""
    posture = demo_posture(problem, train) if poses.shape[1] == 3 else None
    return track(problem, frame, poses, R0, posture)


def _training(
    problem: MotionProblem, frame: str, train: Sequence[Demonstration], dims: int
) -> Array:
    """``(D, T+1, dims)`` the training demonstrations' tool poses from their own starts, each
    rotation relative to its start's."""
    if not train:
        raise IkktError("movement-primitive baselines need at least one training demonstration")
    out = []
    for xs in _from_starts(problem, train):
        _, R0 = problem.robot.frame_pose(xs[0], frame)
        out.append(_tool_poses(problem, frame, xs, np.asarray(R0, dtype=float))[:, :dims])
    return np.stack(out)


def _inputs(
    problem: MotionProblem,
    frame: str,
    keyframes: Keyframes,
    y: Mapping[str, Array],
    train: Sequence[Demonstration],
) -> tuple[Array, Array, list[tuple[int, Array]], Array]:
    """What both baselines start a prediction with: the scene's start pose and rotation
    (:func:`_start`), its keyframes (:func:`_conditions`) and the training demonstrations'
    poses in as many dimensions (:func:`_training`): ``(start, R0, cond, Ys)``."""
    start, R0 = _start(problem, frame)
    cond = _conditions(problem, keyframes, y, R0)
    return start, R0, cond, _training(problem, frame, train, cond[0][1].size)


def _conditions(
    problem: MotionProblem, keyframes: Keyframes, y: Mapping[str, Array], R0: Array
) -> list[tuple[int, Array]]:
    """The scene's keyframes as ``(t, pose)``: 6-D when every keyframe has a rotation, else
    positions only (3-D)."""
    kfs = list(keyframes(problem, y))
    ts = [int(t) for t, _, _ in kfs]
    if not kfs or ts != sorted(set(ts)) or ts[0] < 1 or ts[-1] > problem.T:
        raise IkktError(f"keyframe times must increase within 1..T = {problem.T}, got {ts}")
    full = all(R is not None for _, _, R in kfs)
    return [(int(t), _pose_vector(p, R if full else None, R0)) for t, p, R in kfs]


def promp_predictor(
    frame: str, keyframes: Keyframes
) -> Callable[[MotionProblem, Sequence[Demonstration], Mapping[str, Array]], Array]:
    """A ProMP baseline for :func:`ikkt.evaluate_generalisation` (see the module docstring).

    Raises:
        IkktError: ``movement_primitives`` is missing (the message says how to install it).
    """
    why = unavailable()
    if why is not None:
        raise IkktError(why)
    from movement_primitives.promp import ProMP

    def predict(
        problem: MotionProblem, train: Sequence[Demonstration], y: Mapping[str, Array]
    ) -> Array:
        start, R0, cond, Ys = _inputs(problem, frame, keyframes, y, train)
        dims = Ys.shape[2]
        ts = np.linspace(0.0, 1.0, problem.T + 1)
        promp = ProMP(n_dims=dims, n_weights_per_dim=PROMP_WEIGHTS)
        promp.imitate(np.tile(ts, (len(Ys), 1)), Ys)
        promp.weight_cov = promp.weight_cov + PROMP_PRIOR * np.eye(promp.n_weights)
        for t, pose in [(0, start[:dims]), *cond]:
            promp = promp.condition_position(
                pose, y_cov=1e-10 * np.eye(dims), t=t / problem.T, t_max=1.0
            )
        return _tracked(problem, frame, promp.mean_trajectory(ts), R0, train)

    return predict


def dmp_predictor(
    frame: str, keyframes: Keyframes
) -> Callable[[MotionProblem, Sequence[Demonstration], Mapping[str, Array]], Array]:
    """A segmented DMP baseline for :func:`ikkt.evaluate_generalisation` (module docstring).

    Raises:
        IkktError: ``movement_primitives`` is missing (the message says how to install it).
    """
    why = unavailable()
    if why is not None:
        raise IkktError(why)

    def predict(
        problem: MotionProblem, train: Sequence[Demonstration], y: Mapping[str, Array]
    ) -> Array:
        start, R0, cond, Ys = _inputs(problem, frame, keyframes, y, train)
        dims = Ys.shape[2]
        T = problem.T
        if cond[-1][0] < T:  # after the last keyframe: the demonstrations' mean remaining move
            t_last, last = cond[-1]
            cond.append((T, last + np.mean(Ys[:, T] - Ys[:, t_last], axis=0)))
        poses = np.empty((T + 1, dims))
        poses[0] = start[:dims]
        t0 = 0
        for t1, goal in cond:
            poses[t0 + 1 : t1 + 1] = _segment(Ys[:, t0 : t1 + 1], poses[t0], goal, problem.tau)
            t0 = t1
        return _tracked(problem, frame, poses, R0, train)

    return predict


def _segment(seg: Array, start: Array, goal: Array, tau: float) -> Array:
    """Rows 1..k of one DMP from ``start`` to ``goal`` over the training segments ``seg``
    ``(D, k+1, dims)``: their mean forcing weights, ending with their mean velocity."""
    from movement_primitives.dmp import DMPWithFinalVelocity

    k, dims = seg.shape[1] - 1, seg.shape[2]
    dmp = DMPWithFinalVelocity(
        n_dims=dims, execution_time=k * tau, dt=tau, n_weights_per_dim=DMP_WEIGHTS
    )
    weights = []
    for Y in seg:
        dmp.imitate(np.arange(k + 1) * tau, Y)
        weights.append(dmp.get_weights().copy())
    dmp.set_weights(np.mean(weights, axis=0))
    goal_v = np.mean((seg[:, -1] - seg[:, -2]) / tau, axis=0)
    dmp.configure(start_y=start, goal_y=goal, goal_yd=goal_v)
    _, out = dmp.open_loop()
    return _steps(out, k)


def _steps(out: Any, k: int) -> Array:
    """Rows 1..k of a DMP rollout sampled at the time step (``open_loop`` gives k + 1 rows)."""
    arr = np.asarray(out, dtype=float)
    if arr.shape[0] < k + 1:  # the last step can be dropped by floating-point time
        arr = np.vstack([arr, np.repeat(arr[-1:], k + 1 - arr.shape[0], axis=0)])
    return arr[1 : k + 1]


def task_keyframes(problem: MotionProblem, frame: str) -> Keyframes | None:
    """A task's own keyframes of ``frame``, for users' tasks (``ikkt evaluate``).

    The keyframes are the targets the scene gives the tool: every :class:`FramePosition` cost
    or equality on ``frame`` (at its origin, no ``offset``) whose target is read from the
    scene ``y``, at the first and last step of each run of its times. A
    :class:`FrameOrientation` cost or equality on ``frame`` at such a step adds that target
    rotation (constant or read from ``y``). With a rotation at every keyframe the baselines
    work in the 6-D pose, else in the 3-D position. Only the held-out scene's parameters are
    read, never its demonstration. ``None``: the task has no such target. The steps are read
    from the problem a prediction is for (a scene on its own horizon: its terms' steps).
    """
    if not _targets(problem, frame)[0]:
        return None

    def keyframes(pb: MotionProblem, y: Mapping[str, Array]) -> list[tuple[int, Array, Any]]:
        where, turns = _targets(pb, frame)
        return [
            (t, _value(where[t], y), _value(turns[t], y) if t in turns else None)
            for t in sorted(where)
        ]

    return keyframes


def _targets(problem: MotionProblem, frame: str) -> tuple[dict[int, Target], dict[int, Target]]:
    """:func:`task_keyframes`' position targets of ``frame`` by step, and the rotation
    targets by step."""
    where: dict[int, Target] = {}
    turns: dict[int, Target] = {}
    for term in problem.terms:
        f = term.feature
        if term.kind == "ineq" or getattr(f, "frame", None) != frame:
            continue
        if isinstance(f, FramePosition) and f.offset is None and f.target.name is not None:
            for t in _run_ends(term.times):
                where.setdefault(t, f.target)
        elif isinstance(f, FrameOrientation):
            for t in term.times:
                turns.setdefault(int(t), f.target)
    return where, turns


def _run_ends(times: NDArray[np.intp]) -> list[int]:
    """The first and last step of each run of consecutive steps in ``times``."""
    ts = [int(t) for t in times]
    ends = set()
    for i, t in enumerate(ts):
        if i == 0 or ts[i - 1] != t - 1:
            ends.add(t)
        if i == len(ts) - 1 or ts[i + 1] != t + 1:
            ends.add(t)
    return sorted(ends)


def _value(target: Target, y: Mapping[str, Array]) -> Array:
    """The target's value in scene ``y`` (an environment value checked as the feature reads it)."""
    if target.name is None:
        assert target.const is not None
        return target.const
    value = np.asarray(y[target.name], dtype=float)
    return value if target.check is None else target.check(value, target.what)


def task_predictors(
    problem: MotionProblem, frame: str
) -> tuple[dict[str, Predictor], dict[str, str]]:
    """``{"promp": ..., "dmp": ...}`` conditioned on :func:`task_keyframes`, and why a method
    is skipped (``movement_primitives`` missing, or no target of ``frame`` in the task)."""
    why = unavailable()
    kfs = task_keyframes(problem, frame)
    if why is None and kfs is None:
        why = (
            f"the task gives the tool frame {frame} no target from the scene (a FramePosition "
            "cost or equality on it with an environment target) to condition them on"
        )
    if why is not None or kfs is None:
        return {}, {"promp": why or "", "dmp": why or ""}
    return {"promp": promp_predictor(frame, kfs), "dmp": dmp_predictor(frame, kfs)}, {}
