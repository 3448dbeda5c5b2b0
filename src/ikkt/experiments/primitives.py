"""Learning-from-demonstration baselines: ProMP and DMP (package ``movement-primitives``).

Users who do not write a cost would pick a movement primitive instead. Both baselines here
work in the **task space of the tool frame**: the pose ``[p; log(R₀ᵀR)]`` (position [m] and
rotation vector [rad] relative to the start orientation ``R₀``), learned from the training
demonstrations' tool poses, conditioned on the held-out scene's start (the pose at ``x0``,
``t = 0``) and its task keyframes (e.g. the contact pose at ``C`` and the goal pose at ``T``,
given by the experiment), then tracked by damped least-squares inverse kinematics
(:func:`ikkt.experiments.teacher.solve_ik`, warm-started step by step, null-space pull to
``x0``). They know no constraints; :func:`ikkt.evaluate_generalisation` reports where their
motions violate the scene's.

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
  demonstrations' mean velocity there.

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
from ikkt.problem import MotionProblem

from .teacher import solve_ik

Array = NDArray[np.float64]
#: ``(problem, y) → [(t, position (3,), rotation (3, 3)), ...]``: a scene's task keyframes,
#: increasing ``t`` in ``1..T``, the last at ``T``
Keyframes = Callable[[MotionProblem, Mapping[str, Array]], Sequence[tuple[int, Array, Array]]]
#: basis functions of the ProMP per dimension
PROMP_WEIGHTS = 5
#: forcing-term weights of each DMP per dimension (the package's default)
DMP_WEIGHTS = 10
#: variance added to the ProMP weight covariance (task-space units, m and rad)
PROMP_PRIOR = 1e-4
INSTALL_HINT = "pip install 'ikkt[baselines]' (movement-primitives and pytransform3d)"


def unavailable() -> str | None:
    """Why the baselines cannot run (``None`` when ``movement_primitives`` is importable)."""
    for mod in ("movement_primitives", "pytransform3d"):
        try:
            found = importlib.util.find_spec(mod) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            return f"{mod} is not installed: {INSTALL_HINT}"
    return None


def _tool_poses(problem: MotionProblem, frame: str, x: Array) -> tuple[Array, Array]:
    """``(T+1, 6)`` task-space poses of ``[x0; x]`` and the start rotation ``R₀``."""
    xs = np.vstack([problem.x0, x])
    kin = problem.robot.frame_kinematics(xs, [frame])
    p, R = kin.position[:, 0], kin.rotation[:, 0]
    R0 = R[0]
    rv = np.array([pin.log3(R0.T @ Rt) for Rt in R])
    return np.hstack([p, rv]), R0


def _pose_vector(p: Array, R: Array, R0: Array) -> Array:
    return np.concatenate([np.asarray(p, float), pin.log3(R0.T @ np.asarray(R, float))])


def track(problem: MotionProblem, frame: str, poses: Array, R0: Array) -> Array:
    """``(T, n)`` joint path tracking task-space ``poses`` ``(T+1, 6)`` (row 0 = start) by IK."""
    x = problem.x0.copy()
    out = np.empty((problem.T, problem.n))
    for t in range(1, problem.T + 1):
        R = R0 @ pin.exp3(poses[t, 3:])
        x = solve_ik(problem.robot, frame, poses[t, :3], R, x0=x, rest=problem.x0).x
        out[t - 1] = x
    return out


def _training(
    problem: MotionProblem, frame: str, train: Sequence[Demonstration]
) -> tuple[Array, Array]:
    if not train:
        raise IkktError("movement-primitive baselines need at least one training demonstration")
    poses = [_tool_poses(problem, frame, d.x) for d in train]
    return np.stack([p for p, _ in poses]), poses[0][1]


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
        Ys, R0 = _training(problem, frame, train)
        ts = np.linspace(0.0, 1.0, problem.T + 1)
        promp = ProMP(n_dims=6, n_weights_per_dim=PROMP_WEIGHTS)
        promp.imitate(np.tile(ts, (len(Ys), 1)), Ys)
        promp.weight_cov = promp.weight_cov + PROMP_PRIOR * np.eye(promp.n_weights)
        start = _tool_poses(problem, frame, problem.x0[None, :])[0][0]
        cond = [(0.0, start)] + [
            (t / problem.T, _pose_vector(p, R, R0)) for t, p, R in keyframes(problem, y)
        ]
        for t, pose in cond:
            promp = promp.condition_position(pose, y_cov=1e-10 * np.eye(6), t=t, t_max=1.0)
        return track(problem, frame, promp.mean_trajectory(ts), R0)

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
    from movement_primitives.dmp import DMPWithFinalVelocity

    def predict(
        problem: MotionProblem, train: Sequence[Demonstration], y: Mapping[str, Array]
    ) -> Array:
        Ys, R0 = _training(problem, frame, train)
        tau = problem.tau
        poses = np.empty((problem.T + 1, 6))
        poses[0] = _tool_poses(problem, frame, problem.x0[None, :])[0][0]
        t0 = 0
        for t1, p, R in keyframes(problem, y):
            seg = Ys[:, t0 : t1 + 1]
            dmp = DMPWithFinalVelocity(
                n_dims=6, execution_time=(t1 - t0) * tau, dt=tau, n_weights_per_dim=DMP_WEIGHTS
            )
            weights = []
            for Y in seg:
                dmp.imitate(np.arange(t1 - t0 + 1) * tau, Y)
                weights.append(dmp.get_weights().copy())
            dmp.set_weights(np.mean(weights, axis=0))
            goal_v = np.mean((seg[:, -1] - seg[:, -2]) / tau, axis=0)
            dmp.configure(start_y=poses[t0], goal_y=_pose_vector(p, R, R0), goal_yd=goal_v)
            _, out = dmp.open_loop()
            poses[t0 + 1 : t1 + 1] = _steps(out, t1 - t0)
            t0 = t1
        return track(problem, frame, poses, R0)

    return predict


def _steps(out: Any, k: int) -> Array:
    """Rows 1..k of a DMP rollout sampled at the time step (``open_loop`` gives k + 1 rows)."""
    arr = np.asarray(out, dtype=float)
    if arr.shape[0] < k + 1:  # the last step can be dropped by floating-point time
        arr = np.vstack([arr, np.repeat(arr[-1:], k + 1 - arr.shape[0], axis=0)])
    return arr[1 : k + 1]
