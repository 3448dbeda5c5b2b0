"""Time alignment: demonstrations of one task at different durations or speeds.

Two ways to use demonstrations whose timing differs from the problem's:

1. **Per-demonstration problems** (exact, preferred): build each demonstration's problem for its
   own horizon ``T_d`` and time step ``τ_d`` (its key times scaled with it), and learn one θ
   from all of them with :func:`ikkt.learning.multi.learn_multi` (:func:`learn_timed`).
   Assumption: the task's cost is the same function of θ at every speed once the problem is
   built for the demonstration's timing (the factory encodes how terms and key times scale
   with the duration). Optimal demonstrations at any speed then give the exact θ.
2. **Time warping onto the problem** (:func:`align_demos`, approximate): each demonstration is
   resampled so that its key times land on the problem's key times, linearly in time within
   every phase (between consecutive key times, and from the start / to the end). Then all
   demonstrations share one problem, so any ``(problem, demos)`` learner (e.g. a robust one)
   applies. Assumptions: the demonstrations follow the same path at a different pace in each
   phase; resampling changes velocities and accelerations (by the phase's speed ratio and by
   interpolation), so the warped motion is *not* exactly optimal for the problem and θ carries
   an error that grows with the speed difference: use it when the per-demonstration problem
   cannot be built (e.g. recordings of unknown timing).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..demos import Demonstration
from ..errors import DemonstrationError, InvalidInputError
from ..problem import MotionProblem
from .multi import MultiLearner, multi_learner
from .options import LearnOptions

Array = NDArray[np.float64]


def check_key_times(keys: Sequence[int], T: int, what: str) -> list[int]:
    """Key times as strictly increasing ints in ``1..T``.

    Raises:
        InvalidInputError: a key time outside ``1..T`` or not increasing.
    """
    out = []
    for k in keys:
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool):
            raise InvalidInputError(f"{what}: key times must be integers, got {k!r}")
        if not 1 <= int(k) <= T:
            raise InvalidInputError(f"{what}: key time {k} is outside the horizon 1..{T}")
        out.append(int(k))
    if any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise InvalidInputError(f"{what}: key times must increase strictly, got {out}")
    return out


def warp_times(demo_keys: Sequence[int], T_demo: int, keys: Sequence[int], T: int) -> Array:
    """Demonstration time (in steps, may be fractional) of each problem step ``1..T``.

    Piecewise linear through ``(0, 0)``, ``(K_i, k_i)`` and ``(T, T_demo)``.
    """
    src = np.array([0, *demo_keys, T_demo], dtype=float)
    dst = np.array([0, *keys, T], dtype=float)
    return np.asarray(np.interp(np.arange(1, T + 1, dtype=float), dst, src))


def align_demos(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
    demo_keys: Sequence[Sequence[int]],
    problem_keys: Sequence[int],
) -> list[Demonstration]:
    """Demonstrations time-warped onto the problem's grid by their key times (module doc).

    Each demonstration's configurations ``x_0..x_{T_d}`` (``x_0`` the last prefix row, or the
    problem's start) are read at the warped times by linear interpolation; the result has the
    problem's ``T`` and ``τ`` and starts at rest at its own ``x_0``.

    Args:
        problem: the reference problem.
        demos: the demonstrations (any ``T_d``).
        demo_keys: per demonstration its key times in ``1..T_d`` (increasing), e.g. its contact
            step found by :func:`ikkt.learning.keytimes.scan_key_times`.
        problem_keys: the problem's key times in ``1..T`` (same number, increasing).

    Raises:
        InvalidInputError: a key time outside a horizon, not increasing, or a count mismatch.
        DemonstrationError: a demonstration too short for its phases (a phase of the problem
            with fewer than one of the demonstration's steps), or of the wrong robot size.
    """
    keys = check_key_times(problem_keys, problem.T, "problem")
    if len(demo_keys) != len(demos):
        raise InvalidInputError(
            f"align_demos needs key times for every demonstration: {len(demo_keys)} for "
            f"{len(demos)}"
        )
    out = []
    for d, dk in zip(demos, demo_keys, strict=True):
        if d.n != problem.n:
            raise DemonstrationError(
                f"demonstration {d.name!r} has {d.n} joints, the problem {problem.n}"
            )
        ks = check_key_times(dk, d.T, f"demonstration {d.name!r}")
        if len(ks) != len(keys):
            raise InvalidInputError(
                f"demonstration {d.name!r} has {len(ks)} key times, the problem {len(keys)}"
            )
        bounds = [0, *ks, d.T]
        short = [i for i in range(len(bounds) - 1) if bounds[i + 1] - bounds[i] < 1]
        if d.T < len(keys) + 1 or short:
            raise DemonstrationError(
                f"demonstration {d.name!r} (T={d.T}) is too short for its phases (key times "
                f"{ks}): every phase needs at least one time step"
            )
        out.append(_warped(problem, d, ks, keys))
    return out


def _warped(
    problem: MotionProblem, d: Demonstration, ks: list[int], keys: list[int]
) -> Demonstration:
    start = d.prefix[-1] if d.prefix is not None and len(d.prefix) else problem.x0
    pts = np.vstack([start, d.x])  # rows at demo steps 0..T_d
    s = warp_times(ks, d.T, keys, problem.T)
    i = np.minimum(np.floor(s).astype(np.intp), d.T - 1)
    w = (s - i)[:, None]
    x = pts[i] * (1.0 - w) + pts[i + 1] * w
    prefix = np.tile(start, (problem.order, 1)) if d.prefix is not None else None
    meta = {**d.metadata, "aligned_from_T": d.T, "aligned_key_times": ks}
    return d.copy(x=x, prefix=prefix, tau=problem.tau, metadata=meta)


def learn_timed(
    build: Callable[[Demonstration], MotionProblem],
    demos: Sequence[Demonstration],
    options: LearnOptions | None = None,
    learner: MultiLearner | None = None,
) -> tuple[object, list[MotionProblem]]:
    """One θ from demonstrations of different timing, each in its own problem (exact path).

    Args:
        build: ``demo → MotionProblem`` for the demonstration's horizon and time step (e.g.
            ``lambda d: drawer_problem(T=d.T, duration=d.T * d.tau)``).
        demos: the demonstrations.
        options: learning settings (for the default learner).
        learner: ``(problems, demos) → result`` (default plain inverse KKT,
            :func:`ikkt.learning.multi.learn_multi`).

    Returns:
        The learner's result and the problems.
    """
    problems = [build(d) for d in demos]
    return (learner or multi_learner(options))(problems, list(demos)), problems
