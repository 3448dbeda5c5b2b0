"""Benchmark of inverse KKT learning: accuracy under noise, scaling in D and T, memory.

Run ``ikkt bench learn --json out.json`` (or ``python benchmarks/bench_learn.py``).
Writes::

    {"noise": [{"sigma", "max_rel_error"}],
     "scale": [{"D", "T", "learn_s", "per_demo_s", "peak_rss_mb", ...}],
     "forward_iteration_s": x, ...}

The problem (:func:`bench_problem`): a Panda moves its hand to a target on a table in a fixed
duration; a via-point cost below the table presses the hand onto it for the middle third of
the motion, so the ``HalfSpace`` inequality is active along the motion and the number of active
rows ``a`` grows with ``T``; the final position is an equality; joint limits are inequalities.
Four cost parameters (joint accelerations, velocities, posture, hand-axis alignment) and the
via point: five in all. Weights of summed terms scale with ``τ`` so the problem is the same
at every ``T``.

* noise: 8 optimal demonstrations at ``T = 20`` (``τ = 0.2`` s) plus Gaussian noise σ [rad]
  on every joint and time step; ``active_tol = max(1e-4, 3σ)``; error = max over parameters of
  ``|θ̂ − θ*|/θ*`` (both normalised to Σ = 1), median over 3 noise draws.
* scale: a few optimal demonstrations per ``T`` (4 at ``T = 100``, 2 otherwise) are generated
  with :func:`ikkt.optimize` and *reused* (cycled, renamed) up to ``D``: the timing is of
  :func:`ikkt.learn` only; nothing is cached between demonstrations, so a reused
  demonstration costs what a new one would. Each point runs in a fresh Python process; its
  ``peak_rss_mb`` is that process's ``ru_maxrss`` (``resource.getrusage``) after learning,
  ``baseline_rss_mb`` the same before learning (imports, problem, demonstrations loaded);
  ``learn_alloc_peak_mb`` is the peak of the memory allocated by :func:`learn` itself
  (``tracemalloc``, which numpy reports to, in a second, untimed run).
  ``quick=True`` runs in-process (RSS then includes this process's earlier work).
* ``forward_iteration_s`` (per scale row, and at the top level for ``T = 100`` and the
  largest ``D``): median ``seconds / iterations`` of :func:`ikkt.optimize` on the same problem
  in the demonstrations' scenes, timed in the same process as the learning, alternating
  with it (3 rounds, medians); ``per_demo_over_forward_iteration`` is the learning cost per
  demonstration in forward Gauss–Newton iterations (``generation_forward_iteration_s``: the
  same from the solves that made the demonstrations).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

import ikkt
from ikkt import progress
from ikkt.cli.args import ArgumentParser, output_path
from ikkt.demos import Demonstration
from ikkt.features import (
    FramePosition,
    FrameVectorAlignment,
    HalfSpace,
    JointAcceleration,
    JointLimits,
    JointPosition,
    JointVelocity,
)
from ikkt.files import write_json_atomic
from ikkt.learning import LearnOptions, learn, relative_error
from ikkt.problem import MotionProblem

HAND = "panda_hand_tcp"
DURATION = 4.0  # s
THETA_STAR = {"acc": 0.9, "vel": 0.5, "posture": 0.8, "align": 0.6, "via": 0.7}
FORWARD = ikkt.OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-9)


def bench_problem(T: int) -> MotionProblem:
    """The benchmark problem at horizon ``T`` (duration 4 s, ``τ = 4/T``)."""
    rob = ikkt.robots.panda()
    tau = DURATION / T
    s = tau / 0.2  # weights of summed terms ∝ τ: the same continuous problem at every T
    pb = MotionProblem(rob, T=T, tau=tau, order=2, name=f"bench_learn_T{T}")
    pb.add_cost(JointAcceleration(rob), "all", param="acc", weight=1e-3 * s)
    pb.add_cost(JointVelocity(rob), "all", param="vel", weight=0.1 * s)
    pb.add_cost(JointPosition(rob, target=rob.home), "all", param="posture", weight=0.1 * s)
    pb.add_cost(
        FrameVectorAlignment(rob, HAND, axis=[0, 0, 1], target=[0, 0, -1]),
        "all",
        param="align",
        weight=s,
    )
    pb.add_cost(
        FramePosition(rob, HAND, target="via"),
        range(T // 3, 2 * T // 3),
        param="via",
        weight=30 * s,
    )
    pb.add_eq(FramePosition(rob, HAND, target="target"), "final", name="reach")
    pb.add_ineq(HalfSpace(rob, HAND, normal=[0, 0, 1], offset="table"), "all", name="table")
    pb.add_ineq(JointLimits(rob), "all")
    return pb


def environments(D: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    """``D`` scenes: targets on the table, via points below it."""
    rob = ikkt.robots.panda()
    p0, _ = rob.frame_pose(rob.home, HAND)
    rng = np.random.default_rng(seed)
    return [
        {
            "target": p0 + np.array([rng.uniform(0, 0.15), rng.uniform(-0.3, 0.3), -0.1]),
            "via": p0 + np.array([rng.uniform(0.05, 0.2), rng.uniform(-0.15, 0.15), -0.6]),
            "table": np.array([p0[2] - 0.15]),
        }
        for _ in range(D)
    ]


def generate(
    pb: MotionProblem,
    ys: list[dict[str, np.ndarray]],
    init: list[Demonstration] | None = None,
    options: ikkt.OptimizerOptions = FORWARD,
) -> tuple[list[Demonstration], list[ikkt.Solution]]:
    """Optimal demonstrations (warm-started from ``init`` resampled to ``pb.T``), solved
    with ``options`` (default :data:`FORWARD`)."""
    demos, sols = [], []
    for i, y in enumerate(ys):
        x0 = None if init is None else init[i].resample(pb.T).x
        sol = ikkt.optimize(pb, THETA_STAR, y, init=x0, options=options)
        if not sol.converged:
            raise RuntimeError(f"benchmark demonstration {i} at T={pb.T}: {sol.reason}")
        demos.append(Demonstration.from_solution(pb, sol, y, name=f"T{pb.T}_{i}"))
        sols.append(sol)
    return demos, sols


def noise_study(quick: bool) -> list[dict[str, float]]:
    pb = bench_problem(20)
    demos, _ = generate(pb, environments(4 if quick else 8, seed=1))
    out = []
    for sigma in progress.track((0.0, 1e-4, 1e-3, 1e-2), "noise study: σ", unit="σ"):
        errs = []
        for draw in range(1 if quick else 3):
            rng = np.random.default_rng(100 + draw)
            noisy = [d.copy(x=d.x + sigma * rng.normal(size=d.x.shape)) for d in demos]
            # a noise study: noisy demonstrations violate the constraints by about sigma
            opts = LearnOptions(active_tol=max(1e-4, 3 * sigma), constraint_violations="report")
            res = learn(pb, noisy, opts)
            errs.append(max(relative_error(res.theta, THETA_STAR, list(pb.parameters)).values()))
        out.append({"sigma": sigma, "max_rel_error": float(np.median(errs))})
    return out


def _rss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / 1024.0 if sys.platform != "darwin" else r / 2**20


def _forward_iteration_s(pb: MotionProblem, base: list[Demonstration]) -> float:
    """Median seconds per Gauss–Newton iteration of :func:`ikkt.optimize` on the benchmark
    problem in the demonstrations' scenes (the forward problem the learning inverts)."""
    per = []
    for d in base:
        sol = ikkt.optimize(pb, THETA_STAR, d.y, options=FORWARD)
        per.append(sol.seconds / max(sol.iterations, 1))
    return float(np.median(per))


def _measure(T: int, D: int, paths: list[str], rounds: int = 3) -> dict[str, Any]:
    """Learn from ``D`` demonstrations (``paths`` cycled) and time it, alternating with forward
    solves of the same problem (``rounds`` each, medians); the RSS of this process."""
    pb = bench_problem(T)
    base = [Demonstration.load(p, pb) for p in paths]
    demos = [base[i % len(base)].copy(name=f"d{i}") for i in range(D)]
    learn(pb, base[:1])  # warm caches (imports, problem layout)
    _forward_iteration_s(pb, base[:1])
    baseline = _rss_mb()
    times, forward = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        res = learn(pb, demos)
        times.append(time.perf_counter() - t0)
        forward.append(_forward_iteration_s(pb, base))
    dt = float(np.median(times))
    fwd = float(np.median(forward))
    peak_rss = _rss_mb()
    del res
    tracemalloc.start()
    res = learn(pb, demos)  # again, untimed: the allocations of learn itself
    alloc = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return {
        "D": D,
        "T": T,
        "learn_s": dt,
        "per_demo_s": dt / D,
        "forward_iteration_s": fwd,
        "per_demo_over_forward_iteration": dt / D / fwd,
        "peak_rss_mb": peak_rss,
        "baseline_rss_mb": baseline,
        "learn_alloc_peak_mb": alloc,
        "N": pb.N,
        "active_rows_per_demo": float(np.mean([d.n_active for d in res.demos])),
        "max_rel_error": max(relative_error(res.theta, THETA_STAR).values()),
    }


def _measure_isolated(T: int, D: int, paths: list[str]) -> dict[str, Any]:
    spec = json.dumps({"T": T, "D": D, "paths": paths})
    out = subprocess.run(
        [sys.executable, "-m", "ikkt.bench.learn", "--child", spec],
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def run(quick: bool = False) -> dict[str, Any]:
    """Run the benchmark; ``quick`` is a reduced version for tests (a few seconds).

    Returns:
        The JSON-ready dictionary described in the module docstring.
    """
    t_start = time.perf_counter()
    noise = noise_study(quick)
    Ts = (30, 60) if quick else (100, 400, 1600)
    Ds = (1, 4) if quick else (1, 10, 100, 1000)
    T_ref = Ts[0]
    scale = []
    forward = []
    with tempfile.TemporaryDirectory() as tmp:
        paths: dict[int, list[str]] = {}
        prev: list[Demonstration] | None = None
        for T in progress.track(Ts, "demonstrations per horizon", unit="T"):
            n_gen = 4 if T == T_ref else 2
            pb = bench_problem(T)
            demos, sols = generate(pb, environments(n_gen, seed=2), init=prev)
            if T == T_ref:
                forward = [s.seconds / s.iterations for s in sols]
            prev = demos
            paths[T] = [str(d.save(Path(tmp) / f"{d.name}.npz")) for d in demos]
        measure = _measure if quick else _measure_isolated
        cases = [(T_ref, D) for D in Ds] + [(T, 10 if not quick else Ds[-1]) for T in Ts[1:]]
        for T, D in progress.track(cases, "learning: scaling in D and T", unit="case"):
            scale.append(measure(T, D, paths[T]))
    largest = max((s for s in scale if s["T"] == T_ref), key=lambda s: s["D"])
    return {
        "noise": noise,
        "scale": scale,
        # forward seconds per GN iteration at T_ref while generating the demonstrations
        "generation_forward_iteration_s": float(np.median(forward)),
        # at T_ref (largest D), measured in the learning's own process, alternating
        "forward_iteration_s": largest["forward_iteration_s"],
        "per_demo_over_forward_iteration": largest["per_demo_over_forward_iteration"],
        "quick": quick,
        "isolated_processes": not quick,
        "total_s": time.perf_counter() - t_start,
    }


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--json PATH`` writes the result (else it is printed as JSON); ``--quick``
    runs the reduced version."""
    ap = ArgumentParser(
        prog="ikkt bench learn", description=__doc__.splitlines()[0] if __doc__ else None
    )
    ap.add_argument("--json", type=output_path, help="write the results to this file")
    ap.add_argument("--quick", action="store_true", help="reduced version (seconds)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        spec = json.loads(args.child)
        print(json.dumps(_measure(spec["T"], spec["D"], spec["paths"])))
        return 0
    result = run(quick=args.quick)
    if args.json:  # the file holds the result; the terminal is told where (no 70-line dump)
        print(f"wrote {write_json_atomic(args.json, result)}")
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
