"""A key time that moves only a cost — a via point at ``C`` — from noisy demonstrations: the
key times and θ that ``scan_key_times(..., learner=robust_learner())`` finds by the inverse KKT
loss alone (``KeyTimeOptions(refine="none")``) and with the likelihood refinement (default).

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/bench_keytimes_via.py [-o out.json]
[--seeds 3 4 5 6 7] [--sigma 1e-4] [--workers 2] [--modes none auto]`` (``--workers``: the
refinement's forward solves in that many processes, :func:`ikkt.parallel.workers`).

Problem (Panda, T = 30, τ = 0.05 s): joint acceleration, joint velocity and the hand's
position at the via point at ``C`` as costs (θ* = 1, 0.5, 2), a final reach equality, joint
limits; six demonstrations with C = 8, 11, 14, 17, 20, 23 in random scenes, every
``t`` in 1..30 a candidate (the via point's step moves no constraint, so every candidate is
feasible). Per seed and mode: how many demonstrations' C is wrong and by how much, θ's largest
relative error (θ normalised to Σθ = 1), the confidences, whether the scan warned, the robust
verdict, the time and the forward solves of the refinement.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import ikkt
from ikkt.features import FramePosition, JointAcceleration, JointLimits, JointVelocity
from ikkt.files import write_json_atomic
from ikkt.learning import (
    KeyedProblem,
    KeyTime,
    KeyTimeOptions,
    max_relative_error,
    robust_learner,
    scan_key_times,
)
from ikkt.robots import panda

T = 30
CONTACTS = (8, 11, 14, 17, 20, 23)
THETA = {"transition": 1.0, "velocity": 0.5, "via": 2.0}


def problem(robot: ikkt.Robot, C: int) -> ikkt.MotionProblem:
    pb = ikkt.MotionProblem(robot, T=T, tau=0.05, order=2, scaling="auto")
    pb.add_cost(JointAcceleration(robot), "all", param="transition")
    pb.add_cost(JointVelocity(robot), "all", param="velocity")
    pb.add_cost(FramePosition(robot, "panda_hand_tcp", target="via"), C, param="via")
    pb.add_eq(FramePosition(robot, "panda_hand_tcp", target="target"), "final", name="reach")
    pb.add_ineq(JointLimits(robot), "all")
    return pb


def demos(robot: ikkt.Robot, contacts: Sequence[int] = CONTACTS) -> list[ikkt.Demonstration]:
    """Exact demonstrations with the via point at each of ``contacts`` (targets drawn per
    demonstration, seeds 100, 101, ...; tests/test_keytime_likelihood.py uses them too)."""
    out = []
    for i, C in enumerate(contacts):
        rng = np.random.default_rng(100 + i)
        y = {
            "target": np.array([0.45, 0.25, 0.25]) + rng.uniform(-0.08, 0.08, 3),
            "via": np.array([0.35, 0.0, 0.45]) + rng.uniform(-0.08, 0.08, 3),
        }
        pb = problem(robot, C)
        sol = ikkt.optimize(pb, THETA, y)
        assert sol.converged, sol.summary()
        out.append(ikkt.Demonstration.from_solution(pb, sol, y, name=f"C{C}"))
    return out


def row(res: Any, seed: int, mode: str, wall: float) -> dict[str, Any]:
    err = np.abs(np.array(res.found) - np.array(CONTACTS))
    return {
        "seed": seed,
        "mode": mode,
        "criterion": res.criterion,
        "found": res.found,
        "kkt_found": res.kkt_found,
        "wrong": int(np.sum(err > 0)),
        "max_step_error": int(err.max()),
        "theta": res.theta,
        "max_rel_error": max_relative_error(res.theta, THETA),
        "confidence": [p.confidence for p in res.profiles],
        "determined": [p.determined for p in res.profiles],
        "warned": bool(res.warnings),
        "verdict": res.learned.verdict,
        "explained": bool(res.learned.explained),
        "seconds": wall,
        "refine_seconds": res.refine_seconds,
        "solves": res.solves,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--out", type=Path, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5, 6, 7])
    ap.add_argument("--sigma", type=float, default=1e-4)
    ap.add_argument(
        "--workers", type=int, default=1, help="processes for the refinement's forward solves"
    )
    ap.add_argument("--modes", nargs="+", default=["none", "auto"], choices=["none", "auto"])
    args = ap.parse_args()
    robot = panda()
    clean = demos(robot)
    keyed = KeyedProblem(problem(robot, 15), KeyTime("C", at=("via",)), reference=15)
    rows = []
    for seed in args.seeds:
        noisy = ikkt.add_noise(clean, args.sigma, seed)
        for mode in args.modes:
            t0 = time.perf_counter()
            with ikkt.parallel.workers(args.workers):
                res = scan_key_times(
                    keyed, noisy, KeyTimeOptions(refine=mode), learner=robust_learner()
                )
            rows.append(row(res, seed, mode, time.perf_counter() - t0))
            r = rows[-1]
            print(
                f"seed {seed} {mode:>4}: found {r['found']} ({r['wrong']} wrong, max "
                f"{r['max_step_error']} steps), θ max rel. error {r['max_rel_error']:.3g}, "
                f"min confidence {min(r['confidence']):.2g}, warned {r['warned']}, "
                f"{r['seconds']:.1f} s ({r['solves']} solves)",
                flush=True,
            )
    if args.out is not None:
        write_json_atomic(args.out, rows)


if __name__ == "__main__":
    main()
