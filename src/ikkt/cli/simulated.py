"""What ``ikkt simulate`` records of a scene: its optimal motion sampled at the recording's
rate, read through the sensor (noise, encoder counts, the driver's filter, jittered stamps, lost
samples), and the CSV text of it. :mod:`.data_commands` writes one recording per scene with
them, :mod:`.session` one recording of a whole session."""

from __future__ import annotations

from typing import Any

import numpy as np

from ikkt import optimize
from ikkt.demos.noise import quantize
from ikkt.errors import InvalidInputError
from ikkt.task import Scene, Task


def sample_motion(
    points: np.ndarray, T: int, tau: float, rate: float, rest: float = 0.0, offset: float = 0.0
) -> tuple[Any, Any, float]:
    """Samples at ``rate`` [Hz] from time 0 (``x₀``) to ``T·τ`` of a cubic spline through
    ``points`` = ``[prefix; x_1..x_T]`` (``(k + T, n)``, ``k ≥ 1``; row ``i`` at ``(i − k + 1)·τ``),
    and the motion's onset on the samples' clock (0).

    With ``rest`` [s]: ``rest`` seconds at ``x₀`` before and at ``x_T`` after the motion as well,
    the clock starting ``offset`` [s] (within a sample) before that rest, so that the onset
    falls between two samples as in a real recording; the times start at 0.
    """
    k = points.shape[0] - T
    H = T * tau
    steps = H * rate
    if rest > 0:  # at rest outside [0, H]
        t = np.arange(-rest - offset, H + rest + 1e-9 / rate, 1.0 / rate)
    elif abs(steps - round(steps)) > 1e-6:
        raise InvalidInputError(
            f"--rate {rate:g} Hz does not give a whole number of samples in the task's "
            f"{T * tau:g} s ({steps:.6g}); pick a rate r with {T * tau:g}·r an integer"
        )
    else:
        t = np.arange(int(round(steps)) + 1) / rate
    from scipy.interpolate import CubicSpline  # loaded when used (0.2 s at every start)

    spline = CubicSpline((np.arange(points.shape[0]) - k + 1) * tau, points, axis=0)
    q = spline(np.clip(t, 0.0, H) if rest > 0 else t)
    return t - t[0], q, float(0.0 - t[0])  # (not -0.0 without rest)


def _csv_text(header: list[str], cols: np.ndarray, time_digits: int) -> str:
    rows = [",".join(header)]
    for row in cols:
        rows.append(",".join([f"{row[0]:.{time_digits}f}", *(f"{v:.12g}" for v in row[1:])]))
    return "\n".join(rows) + "\n"


def scene_start(task: Task, scene: Scene | None, pb: Any) -> str:
    """Give ``pb`` the scene's own start, if it declares one (``[start]``: ``x0`` or
    ``prefix``); what ``pb.x0`` is called in ``ikkt import``'s messages."""
    x0, prefix = scene.start_for(task) if scene is not None else (None, None)
    if x0 is None and prefix is None:
        return "the task's x0"
    pb.set_prefix(x0=x0, prefix=prefix)
    return f"scene {scene.name}'s x0" if scene is not None else "x0"


def scene_motion(
    task: Task, scene: Scene, theta: dict[str, float], args: Any, rng: Any
) -> tuple[Any, Any, float, np.ndarray, np.ndarray, float]:
    """The scene's optimal motion sampled at the recording's rate (exact values):
    ``(problem, solution, rate, t, q, onset)``."""
    pb = task.problem()
    scene_start(task, scene, pb)
    y = task.environment(scene)
    sol = optimize(pb, theta, y)
    if not sol.converged:
        raise InvalidInputError(f"scene {scene.name!r}: the solve did not converge ({sol.reason})")
    rate = args.rate if args.rate is not None else 1.0 / pb.tau
    points = pb.extended(sol.x, sol.prefix) if pb.order else np.vstack([pb.x0, sol.x])
    offset = float(rng.uniform(0.0, 1.0 / rate)) if args.rest > 0 else 0.0
    t, q, onset = sample_motion(points, pb.T, pb.tau, rate, args.rest, offset)
    return pb, sol, rate, t, q, onset


def read_motion(
    t: np.ndarray, q: np.ndarray, args: Any, rng: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the recorder writes of the exact samples ``(t, q)``: jittered stamps (the first
    at 0), the sensor's readings (:func:`_readings`) and, with ``--lose``, samples lost
    (never the first or last); returns ``(stamps, readings, kept)``."""
    stamps = t + args.jitter * 1e-3 * rng.uniform(-1.0, 1.0, t.size)
    stamps[0] = 0.0
    q = _readings(q, args, rng)
    kept = np.ones(t.size, dtype=bool)
    if args.lose > 0:  # no draw without: the same files as before the option
        kept = rng.uniform(size=t.size) >= args.lose
        kept[[0, -1]] = True
    return stamps[kept], q[kept], kept


def recording_text(
    t: np.ndarray, stamps: np.ndarray, q: np.ndarray, args: Any, joints: Any, extras: list[str]
) -> str:
    """The CSV of a recording: the time column (``stamps``) in ``--time-unit``, the joints,
    the extras (a ramp from 0 to 1 over the exact times ``t``)."""
    ramp = np.clip(t / t[-1], 0.0, 1.0)
    cols = np.column_stack(
        [stamps * (1e3 if args.time_unit == "ms" else 1.0), q] + [ramp] * len(extras)
    )
    time_name = "time_ms" if args.time_unit == "ms" else "time"
    return _csv_text([time_name, *joints, *extras], cols, 3 if args.time_unit == "ms" else 6)


def _readings(q: np.ndarray, args: Any, rng: Any) -> np.ndarray:
    """What a sensor reads of the motion ``q``: white noise, whole encoder counts (count 0 at
    a random angle per joint), then the driver's filter — which ran long before (and, zero-phase,
    after) on the rest: ``settle`` samples of it are read and left out."""
    f = args.filter  # at the recording's rate (_simulate)
    pad = 0 if f is None else f.settle()
    q = np.vstack([np.repeat(q[:1], pad, axis=0), q, np.repeat(q[-1:], pad, axis=0)])
    q = q + args.noise * rng.standard_normal(q.shape)
    if args.resolution > 0:
        q = quantize(q, args.resolution, rng.uniform(0.0, args.resolution, q.shape[1]))
    return q if f is None else f.apply(q)[pad : q.shape[0] - pad]
