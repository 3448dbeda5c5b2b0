"""``ikkt simulate --session NAME``: a teaching session in one recording.

Each scene's motion, then its return to the start (the motion backwards), one after the other
on one clock with ``--rest`` of rest around each, written as ``NAME.csv``: what
``ikkt import --split --motions 1,3,5 --scene-order`` takes apart again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ikkt.errors import InvalidInputError
from ikkt.files import write_text_atomic
from ikkt.task import Scene, Task

from .simulated import read_motion, recording_text, scene_motion

#: the least ``--rest`` of a session [s]: the rest between two motions (twice it) is then as
#: long as the shortest rest ``ikkt import --split`` cuts at by default
MIN_SESSION_REST = 0.25


def check_session(args: Any) -> None:
    """Refuse a session whose motions ``--split`` would not tell apart."""
    if args.session is not None and args.rest < MIN_SESSION_REST:
        raise InvalidInputError(
            f"--session needs --rest ≥ {MIN_SESSION_REST:g} s (got {args.rest:g}): the rest "
            "between two motions is twice it, and ikkt import --split cuts at rests of 0.5 s"
        )


def simulate_session(
    task: Task, scenes: list[Scene], theta: dict[str, float], args: Any, rng: Any, extras: list[str]
) -> list[dict]:
    """Write ``OUT/NAME.csv`` (module docstring); one fact row per motion, numbered as
    ``ikkt import --split`` numbers them (``motion``; ``kind`` "motion" or "return";
    ``onset_s`` where it leaves its rest on the file's clock)."""
    times: list[np.ndarray] = []
    stamps: list[np.ndarray] = []
    values: list[np.ndarray] = []
    rows: list[dict[str, Any]] = []
    start = 0.0
    joints: Any = None
    for scene in scenes:
        pb, sol, rate, t, q, onset = scene_motion(task, scene, theta, args, rng)
        joints = pb.robot.joint_names
        H = pb.T * pb.tau
        for kind, block, leaves in (("motion", q, onset), ("return", q[::-1], t[-1] - onset - H)):
            read, got, kept = read_motion(t, block, args, rng)
            times.append(start + t[kept])
            stamps.append(start + read)
            values.append(got)
            rows.append(
                {
                    "scene": scene.name,
                    "motion": len(rows) + 1,
                    "kind": kind,
                    "onset_s": float(start + leaves),
                    "samples": int(kept.sum()),
                    "lost_samples": int(np.count_nonzero(~kept)),
                    "rate_hz": rate,
                    "converged": sol.converged,
                    "max_violation": sol.max_violation,
                    "cost": sol.cost,
                }
            )
            start += float(t[-1]) + 1.0 / rate
    dest = Path(args.output) / f"{args.session}.csv"
    t_all = np.concatenate(times)
    text = recording_text(t_all, np.concatenate(stamps), np.vstack(values), args, joints, extras)
    write_text_atomic(dest, text)
    for row in rows:
        row["file"] = str(dest)
    return rows
