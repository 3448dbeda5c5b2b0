"""A :class:`Recording` onto a problem's time grid: the :class:`Demonstration` that learning uses.

The steps, in order (docs/recordings.md explains each with its reason):

1. **Joints**: the robot's joints are taken by name (``joint_map`` renames recorded names);
   other recorded joints are ignored and reported (a joint the robot model locks warns when
   recorded more than ``rest_tol`` away from its locked value); a missing joint is an error.
   Continuous joints whose recording wraps at ±π are unwrapped. Values that look like degrees
   warn.
2. **Timing** (``timing``): ``"uniform"`` replaces the stamps by the least-squares line
   ``t = a + b·n`` over the recorder's ticks ``n`` (the samples were taken evenly, the stamps
   carry jitter; samples the recorder lost leave their ticks empty: :mod:`._clock`);
   ``"stamps"`` uses the stamps as the true sample times; ``"auto"`` takes the one of the two
   that the readings are smoother at (a moving joint read at wrong times is off by its
   velocity times their error: :func:`._clock.smoother_at`), and when they cannot tell (at
   rest) uniform when every stamp is within a quarter step of the line, else stamps.
3. **Rest** (``trim_rest``): a recording whose span already equals the horizon ``T·τ``
   (within ``duration_tol``) is not trimmed: its rest is part of the motion. Otherwise the
   motion starts where any joint leaves its first samples (their median) by more than
   ``rest_tol`` and 8 σ̂ and stays out for 3 samples (:func:`._rest.trim`), moved back
   along the samples while any joint is outside the noise band (3 σ̂, :func:`._rest.noise_sigma`)
   of the rest, so a smooth start from rest is not cut; the motion starts at the last rest
   sample (``x₀`` is the task's when within the noise, else the mean of the leading rest).
   The end is found the same way from the last sample; the first sample of the final rest is
   ``x_T``.
4. **Start** (``includes_start``): ``True``: the first kept sample is ``x₀``. ``False``: it is
   ``x₁`` and ``x₀ = problem.x0`` lies one sampling step before it. ``"auto"``: the kept
   sample (after leading rest: the mean of the rest's first half) is ``x₀``, replaced by
   ``problem.x0`` when within ``start_tol`` of it (``"auto"``: 5 standard errors per joint,
   σ̂/√N for the mean of N samples, at least 1e-6: the offset is sensor noise); the first row
   is ``x₁`` when
   the file follows ikkt's own CSV convention (no leading rest, the first row is not
   ``problem.x0``, the time column starts at one step — time 0 is ``x₀``'s — and the first row
   is within a few steps of ``problem.x0``); otherwise, after leading rest, ``x₀`` is the mean
   of its first half (the recording's own start, its noise σ/√N; the last rest sample can
   lie inside a slow start). A start farther than ``rest_tol`` from ``problem.x0`` warns
   (joint order or units?).
5. **Duration** (``duration``): the motion from ``x₀`` to ``x_T`` is mapped onto the horizon
   ``T·τ``: ``x_t`` is read at ``t_a + t·D/T`` (``D`` the recorded motion duration), so ``x₀``
   and ``x_T`` are recorded samples exactly. ``"scale"`` accepts any ``D`` and warns when
   ``|D/(T·τ) − 1| > duration_tol``; ``"error"`` refuses then.
6. **Interpolation** (``method``): ``"linear"`` (never leaves the range of neighbouring
   samples, so a recording that stops on a surface is not pushed through it; but its
   accelerations are wrong as soon as the samples are not much denser than the grid) or
   ``"cubic"`` (scipy ``CubicSpline``, not-a-knot: accurate accelerations when upsampling, but
   it dips past sudden stops by up to ~4e-3 per m/s at 20 Hz). ``"auto"`` (default): linear when
   the recording's median step is at most half the grid step (dense recordings: linear's
   acceleration error ≤ 1 % of the peak), cubic otherwise (a 20 Hz recording on a 50 Hz grid:
   linear's acceleration error 130–150 % of the peak, cubic's 0.5–1.3 %; numbers from
   benchmarks/bench_recordings.py). Both are exact at sampled times.
7. **Prefix** (``prefix``): ``"rest"``: ``x₀`` repeated ``k`` times (the problem's convention,
   a start at rest); ``"extrapolate"``: constant velocity ``x₁ − x₀`` backwards, for a
   recording that was cut while the robot moved.

What the conversion refuses and warns about along the way (options, a locked joint, a far
start, the duration, gaps, upsampling) is in :mod:`._checks`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from ...errors import DegreesError
from ..filters import ReadingFilter
from ..noise import quantization_step
from ._base import (
    Array,
    Demonstration,
    MotionProblem,
    Recording,
    RecordingError,
    Robot,
    degrees_error,
)
from ._checks import (
    check_demo,
    check_duration,
    check_locked,
    check_options,
    far_start,
    import_hints,
    note,
    option_number,
    own_horizon,
)
from ._clock import Timing, lost_ticks, time_model
from ._rest import (
    ONSET_SIGMAS,
    moving_at_end,
    noise_facts,
    noise_sigma,
    rest_head,
    rest_mean,
    start_rule,
    trim,
)
from ._table import missing_columns_hint
from ._timed import declare_filter, timed_record, without_edges

Method = Literal["auto", "linear", "cubic"]
DurationMode = Literal["scale", "error", "keep"]
PrefixMode = Literal["rest", "extrapolate"]
#: ``method="auto"`` interpolates linearly when the recording's median step is at most this
#: fraction of the grid step, else with a cubic spline
DENSE = 0.5


def to_demonstration(
    recording: Recording,
    problem: MotionProblem,
    y: Mapping[str, ArrayLike] | None = None,
    name: str | None = None,
    *,
    method: Method = "auto",
    includes_start: bool | Literal["auto"] = "auto",
    trim_rest: bool = True,
    rest_tol: float = 1e-3,
    duration: DurationMode = "scale",
    duration_tol: float = 0.01,
    timing: Timing = "auto",
    prefix: PrefixMode = "rest",
    joint_map: Mapping[str, str] | None = None,
    start_tol: float | Literal["auto"] = "auto",
    reading_filter: ReadingFilter | str | None = None,
    start_name: str = "the task's x0",
) -> Demonstration:
    """The recording as a demonstration on ``problem``'s grid (steps: the module docstring).

    Args:
        recording: what a reader returned.
        problem: gives ``T``, ``τ``, the order ``k``, ``x0`` and the robot's joint order.
        y: the environment of this demonstration (checked with :meth:`Demonstration.check`
            when given; it can be added later with ``demo.copy(y=...)``).
        name: the demonstration's name (default: the file's stem).
        method: ``"auto"``, ``"linear"`` or ``"cubic"`` interpolation.
        includes_start: whether the first kept sample is ``x₀`` (``"auto"``: see above).
        trim_rest: cut leading and trailing rest.
        rest_tol: a joint moving by more than this [rad or m] ends the rest.
        duration: ``"scale"`` or ``"error"`` when the motion's duration differs from ``T·τ``;
            ``"keep"``: the demonstration keeps the motion's duration ``D`` on its own horizon,
            ``T_d = round(D/τ)`` steps of ``D/T_d`` (learn it with the problem built for that
            horizon, :meth:`ikkt.task.Task.with_horizon`; ``ikkt learn`` does), unless ``D`` is
            the horizon's within ``duration_tol`` (then it is scaled onto it, as with
            ``"scale"``).
        duration_tol: relative duration difference accepted silently.
        timing: ``"auto"``, ``"uniform"`` or ``"stamps"``.
        prefix: ``"rest"`` or ``"extrapolate"``.
        joint_map: recorded name → robot joint name, for recordings that name joints otherwise.
        start_tol: with ``includes_start="auto"``, the recorded ``x₀`` is replaced by
            ``problem.x0`` when every joint is within this of it [rad or m]; ``"auto"``: 5
            standard errors of the start per joint (σ̂, the recording's noise from its
            high-order differences; σ̂/√N for the mean of N leading rest samples, not below an
            encoder's step/√12), at least 1e-6.
        reading_filter: the recorder's filter of its readings (:class:`ReadingFilter` or its
            text, ``"butter4:6:zero-phase"``; rate: the recording's unless given), for robust
            learning to read the fitted motion through (``metadata["recording"]``).
        start_name: what ``problem.x0`` is called in messages (a scene's own: "scene s1's x0").

    Returns:
        A :class:`Demonstration` with ``x`` ``(T, n)`` in the robot's joint order (``(T_d, n)``
        with ``duration="keep"``), its prefix, ``tau = problem.tau`` (``D/T_d``) and
        ``metadata["recording"]``: how it was read and imported (docs/recordings.md).

    Raises:
        RecordingError: a robot joint missing from the recording, fewer than 2 samples, no
            motion above ``rest_tol``, or (``duration="error"``) a duration mismatch.
        InvalidInputError: an unknown option value.
        DemonstrationError: ``y`` does not fit the problem.
    """
    check_options(method, includes_start, duration, timing, prefix, rest_tol, duration_tol)
    opts = _Options(
        method, includes_start, trim_rest, float(rest_tol), duration, float(duration_tol),
        timing, prefix, dict(joint_map or {}),
        "auto" if start_tol == "auto" else option_number("start_tol", start_tol), start_name,
    )  # fmt: skip
    x, pre, meta = _on_grid(without_edges(recording, reading_filter), problem, opts)
    declare_filter(meta, reading_filter)
    label = name or Path(recording.source).stem or "recording"
    demo = Demonstration(
        x, y, prefix=pre, name=label, tau=float(meta["tau_s"]),
        joint_names=problem.robot.joint_names, metadata={"recording": meta},
    )  # fmt: skip
    if y is not None:
        check_demo(demo, problem)
    return demo


@dataclass(frozen=True)
class _Options:
    method: Method
    includes_start: bool | str
    trim_rest: bool
    rest_tol: float
    duration: DurationMode
    duration_tol: float
    timing: Timing
    prefix: PrefixMode
    joint_map: dict[str, str]
    start_tol: float | str
    start_name: str = "the task's x0"


#: the fix of values in degrees that reach the conversion: no reader said it (a Recording
#: made from arrays), so the reader's degrees=True may not apply
_IN_RADIANS = (
    "give the values in radians: Recording(t, np.radians(q), joint_names), or read the file "
    "with degrees=True"
)


def _moving_unsaid(
    rec: Recording, q: Array, motion: tuple[int, int], rest_tol: float, sigma: Array
) -> str | None:
    """How the motion ``motion`` (its first and last sample) still moves at the recording's
    last sample (:func:`~._rest.moving_at_end`), for the duration's note, when no rest came
    before it: after rest, the trimming has said it (:func:`~._rest.moving_end`)."""
    s, e = motion
    return None if s else moving_at_end(rec, q, e, np.maximum(rest_tol, ONSET_SIGMAS * sigma))


def _on_grid(
    rec: Recording, problem: MotionProblem, o: _Options
) -> tuple[Array, Array, dict[str, Any]]:
    """Steps 1-7 of the module docstring: ``(x, prefix, metadata)``."""
    robot, src = problem.robot, rec.source
    if rec.K < 2:
        raise RecordingError(f"{src}: {rec.K} sample; a motion needs at least 2", path=src)
    notes: list[str] = []
    q, ignored_joints = _robot_columns(rec, robot, o.joint_map)
    q = _unwrap(q, robot, src, notes)
    deg = degrees_error(q, robot.joint_names, src, robot, hint=_IN_RADIANS)
    reader_degrees = rec.warned(DegreesError)  # the reader said it (its kind, not its words)
    if deg is not None and not reader_degrees:
        note(notes, deg)
    check_locked(rec, problem, o.joint_map, o.rest_tol, notes)
    t, tinfo = time_model(rec.t, o.timing, q)
    sigma, qstep = _noise(q, t, tinfo)
    H = problem.T * problem.tau
    cut = trim(rec, q, sigma, o.rest_tol, H, o.duration_tol, notes) if o.trim_rest else None
    s, e = (cut.start, cut.end) if cut else (0, rec.K - 1)
    step = float(tinfo["step_s"])
    found = start_rule(
        rec, q, s, problem, o.includes_start, step, o.start_tol, sigma, o.rest_tol, qstep
    )
    rule, snapped = _named(found, o.start_name)
    kt, kq = t[s : e + 1], q[s : e + 1].copy()
    if rule == "x1 after problem.x0":
        kt, kq = np.concatenate([[float(t[s]) - step], kt]), np.vstack([problem.x0, kq])
    offset = float(np.max(np.abs(kq[0] - problem.x0)))
    if snapped:
        kq[0] = problem.x0
    rest_x0, rule = _rest_start(q, s, rule)
    if rest_x0 is not None:
        kq[0] = rest_x0
    t_a = float(kt[0])
    D = float(t[e]) - t_a
    keep = o.duration == "keep" and abs(D / H - 1) > o.duration_tol  # else: the task's
    if keep:
        T = own_horizon(src, D, H, problem, s, rec.K - 1 - e)
    else:
        T = problem.T
        moving = _moving_unsaid(rec, q, (s, e), o.rest_tol, sigma)
        check_duration(src, D, H, problem, o, (s, rec.K - 1 - e), notes, moving)
    grid: Array = t_a + np.arange(T + 1, dtype=np.float64) * (D / T)
    grid[0], grid[-1] = t_a, float(t[e])
    chosen: Method = o.method
    if o.method == "auto":
        chosen = "linear" if np.median(np.diff(kt)) <= DENSE * D / T else "cubic"
    vals = _interpolate(kt, kq, grid, chosen)
    x0, x = (problem.x0.copy() if snapped else vals[0]), vals[1:]
    pre = _prefix(x0, x, problem.order, o.prefix)
    import_hints(rec, x0, x, kt, D / T, o.method, o.prefix, rule, o.rest_tol, tinfo, notes)
    tau = D / T if keep and abs(D / T - problem.tau) > 1e-9 * problem.tau else problem.tau
    if not snapped and offset > o.rest_tol and deg is None and not reader_degrees:
        far_start(src, robot, problem.x0, kq[0], o.start_name, notes, o.rest_tol)
    facts = {
        **{k: v for k, v in tinfo.items() if k != "step_s"},
        **({"rate_hz": 1.0 / step} if tinfo["timing"] == "uniform" else {}),
        **noise_facts(q, s, sigma, cut is not None, lost_ticks(t, tinfo), qstep),
        "trim": cut.rule if cut else "kept (trim_rest=False)",
        "trimmed_start": int(s),
        "trimmed_end": int(rec.K - 1 - e),
        "start": rule,
        "x0_offset": offset,
        "motion_duration_s": D,
        "time_scale": 1.0 if keep else H / D,  # keep: unscaled
        "steps": T,
        "tau_s": tau,
        "duration_mode": o.duration,
        "method": chosen,
        "method_option": o.method,
        "prefix": o.prefix,
        "ignored_joints": ignored_joints,
    }
    if kt.size - 1 < T:  # sparser than the grid: where the samples are, for learning
        facts["sample_steps"] = [float(v) for v in (kt - t_a) * (T / D)]
    # the samples at their times: robust learning fits the motion's timing there (timed_record)
    known = snapped or rest_x0 is not None or rule.startswith("x1 after")  # not a sample
    facts["timed"] = timed_record(t, q, s, e, t_a, D, x, known)
    return x, pre, _metadata(rec, facts, notes)


def _noise(q: Array, t: Array, tinfo: dict[str, Any]) -> tuple[Array, Array]:
    """σ̂ per joint and the encoder step, computed once (σ̂'s floor, the start's snap
    tolerance and the metadata use it)."""
    qstep = quantization_step(q)
    return noise_sigma(q, t if tinfo["timing"] == "stamps" else None, encoder_step=qstep), qstep


def _named(found: tuple[str, bool], start_name: str) -> tuple[str, bool]:
    """:func:`start_rule`'s ``(rule, snapped)`` with ``problem.x0`` called ``start_name``."""
    rule, snapped = found
    if rule.startswith("task's x0") and start_name != "the task's x0":
        rule = start_name.removeprefix("the ") + rule.removeprefix("task's x0")
    return rule, snapped


def _rest_start(q: Array, s: int, rule: str) -> tuple[Array | None, str]:
    """``x₀`` of a start that is not the task's after leading rest (``s`` ≥ 1 samples): the
    mean of the first half of that rest (noise σ/√N; the last rest sample can already lie
    inside a slow start), and the rule that says so; else ``(None, rule)``."""
    if rule != "last rest sample is x0" or s < 1:
        return None, rule
    rule = f"x0 is the mean of the leading rest's first {rest_head(s)} sample(s)"
    return rest_mean(q, s), rule


def _metadata(rec: Recording, facts: dict[str, Any], notes: list[str]) -> dict[str, Any]:
    """The JSON-friendly ``metadata["recording"]`` of the demonstration."""
    return {
        "source": rec.source,
        **{k: v for k, v in rec.metadata.items() if k != "source"},
        "samples": rec.K,
        "rate_hz": rec.rate,
        "recorded_duration_s": rec.duration,
        **facts,
        "ignored_columns": list(rec.ignored_columns),
        "warnings": [*rec.warnings, *notes],
    }


def _robot_columns(
    rec: Recording, robot: Robot, joint_map: Mapping[str, str] | None
) -> tuple[Array, list[str]]:
    src = rec.source
    names = list(rec.joint_names)
    if joint_map:
        unknown = [j for j in joint_map if j not in names]
        if unknown:
            raise RecordingError(
                f"{src}: joint_map renames {unknown}, which are not recorded; recorded joints: "
                f"{names}",
                path=src,
                column=unknown[0],
            )
        names = [joint_map.get(j, j) for j in names]
        if len(set(names)) != len(names):
            raise RecordingError(f"{src}: joint_map makes names repeat: {names}", path=src)
    missing = [j for j in robot.joint_names if j not in names]
    if missing:
        raise RecordingError(
            f"{src}: joint(s) {missing} of robot {robot.name!r} are not in the recording"
            f"{missing_columns_hint(missing, [j for j in names if j not in robot.joint_names])}"
            f" (recorded: {names})",
            path=src,
            column=missing[0],
            hint="record them, map recorded names with joint_map={'recorded_name': "
            "'robot_joint'}, or lock them in the robot model",
            cli_hint="record them, map recorded names with ikkt import --joint-map "
            "recorded_name=robot_joint, or lock them in the robot model",
        )
    idx = [names.index(j) for j in robot.joint_names]
    return rec.q[:, idx].copy(), [j for j in names if j not in robot.joint_names]


def _unwrap(q: Array, robot: Robot, src: str, notes: list[str]) -> Array:
    for j in np.flatnonzero(robot.continuous):
        if q.shape[0] > 1 and np.max(np.abs(np.diff(q[:, j]))) > math.pi:
            q[:, j] = np.unwrap(q[:, j])
            note(
                notes,
                f"{src}: continuous joint {robot.joint_names[j]!r} jumps by more than π between "
                "samples (a wrapped angle); unwrapped",
            )
    return q


def _interpolate(kt: Array, kq: Array, grid: Array, method: Method) -> Array:
    if method == "cubic" and kt.size >= 3:
        from scipy.interpolate import CubicSpline  # loaded when used (0.2 s)

        out: Array = CubicSpline(kt, kq, axis=0, bc_type="not-a-knot")(grid)
        return out
    return np.column_stack([np.interp(grid, kt, kq[:, j]) for j in range(kq.shape[1])])


def interpolation_matrix(knots: Array, at: Array, method: Method) -> Array:
    """The import's interpolation as a matrix: ``(len(at), len(knots))`` ``A`` with
    ``A @ q`` the values at ``at`` of the samples ``q`` taken at ``knots`` (``method``
    ``"linear"`` or ``"cubic"``, as :func:`to_demonstration` interpolates)."""
    return _interpolate(knots, np.eye(knots.size), at, method)


def _prefix(x0: Array, x: Array, k: int, mode: PrefixMode) -> Array:
    if mode == "rest" or k == 0:
        return np.tile(x0, (k, 1))
    v = x[0] - x0
    return np.array([x0 + (r + 1 - k) * v for r in range(k)])
