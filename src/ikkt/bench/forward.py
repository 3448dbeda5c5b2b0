"""Forward-solver scaling benchmark: the Panda reaching problem for growing horizons.

Writes a JSON object ``{"rows": [...], "slopes": {...}}``; each row (one horizon, measured in
its own subprocess so that its peak resident set size is its own) has

* ``T``, ``median_s`` (median of ``runs`` solves), ``iterations`` (Gauss–Newton iterations),
  ``per_iteration_s = median_s / iterations``, ``converged``, ``max_violation``,
  ``kkt_residual_rel``, ``peak_rss_mb``, ``traced_peak_mb``, ``runs``;
* the **floor** of one iteration, measured in the same process, alternating with the solves:
  ``floor_parts`` = forward kinematics with the full (6-row) Jacobians of every frame the
  problem reads at all ``k + T`` configurations (the library's fused chain, its fastest
  numpy path), one banded Cholesky factorisation (LAPACK ``dpbtrf``) of the problem's
  Gauss–Newton matrix (size ``T·n``, half-bandwidth ``(k+1)·n − 1``) and one banded solve
  (``dpbtrs``); ``floor_s_per_iteration`` is their sum and ``floor_ratio =
  per_iteration_s / floor_s_per_iteration``;
* ``bare_iteration_s``: one iteration whose full step is accepted (one line-search trial, its
  Jacobians, ``∇F``, the band, the damped solve; no backtracking, extrapolation or endgame),
  timed the same way at the solution, and ``bare_ratio = bare_iteration_s /
  floor_s_per_iteration``: the least ``floor_ratio`` this implementation can reach;
* with ``--ablation``, ``ablation``: the same solve with each speed-up of :mod:`ikkt.speedups`
  switched off in turn, with the endgame off (:class:`ikkt.Endgame`), with all of them off
  (``"none"``), and with the optional extrapolation cap on (``"cap_at_release"``,
  :class:`ikkt.LineSearch`), all in one process, the variants alternating in every round: per
  variant ``median_s``, ``iterations``, ``per_iteration_s``, ``time_ratio`` and
  ``per_iteration_ratio`` (variant / all on: the gain of the switched-off speed-up) and
  ``max_dx_rad`` (largest difference of the solution from the all-on one).

``slopes`` are log-log slopes in T (between 100 and 800 when both were run) of time per
iteration, floor per iteration and traced memory: the banded solve is O(T·n·((k+1)n)²).
Machines shared with other jobs give noisy absolute times: compare ratios from one run.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import ikkt
import ikkt.speedups as speedups
from ikkt import progress
from ikkt.cli.args import ArgumentParser, output_path, positive_int
from ikkt.files import write_json_atomic
from ikkt.linalg.banded import cholesky_banded_lower, solve_banded_cholesky

HORIZONS = (25, 50, 100, 200, 400, 800)
QUICK_HORIZONS = (25, 50, 100)
FLOOR_REPEATS = 20


def floor_operations(
    pb: ikkt.MotionProblem, y: dict, x: np.ndarray
) -> dict[str, Callable[[], Any]]:
    """The floor operations of one iteration at trajectory ``x`` (see the module docstring)."""
    lay = pb.layout()
    robot = pb.robot
    xe = pb.extended(x)
    rows = np.arange(xe.shape[0])

    def kinematics() -> None:
        kin = robot.trajectory_kinematics(xe, lay.frame_ids, lay.frames)
        for col in range(len(lay.frames)):
            kin.linear_jacobians(col, rows)
            kin.angular_jacobians(col, rows)

    ev = pb.evaluate(x, y)
    cost = iter(pb.cost_weights(None))
    weights = [
        2.0 * next(cost) if te.term.kind == "cost" else np.ones_like(te.value) for te in ev.terms
    ]
    ab = ev.gauss_newton_matrix(weights)
    ab[0] += 1e-8 * float(np.mean(ab[0]))
    factor = cholesky_banded_lower(ab)
    rhs = np.ones(pb.N)
    return {
        "kinematics_s": kinematics,
        "cholesky_s": lambda: cholesky_banded_lower(ab),
        "solve_s": lambda: solve_banded_cholesky(factor, rhs),
    }


def bare_iteration(pb: ikkt.MotionProblem, y: dict, sol: ikkt.Solution) -> Callable[[], Any]:
    """One Gauss–Newton iteration whose full step is accepted, at the solution ``sol`` with its
    multipliers and the solver's initial penalty (``start_state`` of the default start): the
    values at the new point (one line-search trial), their Jacobians, ``∇F``, the band and
    the damped solve. No backtracking, no extrapolation, no endgame: what any iteration of
    this implementation costs at least."""
    from ikkt.solve.augmented_lagrangian import start_state
    from ikkt.solve.gauss_newton import damped_direction

    env, x0 = pb.check_env(y), pb.initial_trajectory()
    opts = ikkt.OptimizerOptions()
    state, _ = start_state(pb, pb.theta_vector(None), env, x0, opts, sol.multipliers)

    def iteration() -> None:
        merit = state.trial(sol.x).complete()
        grad, _ = merit.gradient()
        damped_direction(state, merit.gauss_newton_matrix(), grad)

    return iteration


def _time_floor(ops: dict[str, Callable[[], Any]], samples: dict[str, list[float]]) -> None:
    for name, op in ops.items():
        t0 = time.perf_counter()
        for _ in range(FLOOR_REPEATS):
            op()
        samples[name].append((time.perf_counter() - t0) / FLOOR_REPEATS)


def _variants() -> dict[str, tuple[tuple[str, ...], ikkt.OptimizerOptions]]:
    """Variant name -> (speed-ups switched off, solver options): each speed-up off in turn,
    the endgame off, all of these off (``none``), and the optional extrapolation cap on
    (``cap_at_release``, :class:`ikkt.LineSearch`; off by default)."""
    on = ikkt.OptimizerOptions()
    no_endgame = ikkt.OptimizerOptions(endgame=ikkt.Endgame(enabled=False))
    out: dict[str, tuple[tuple[str, ...], ikkt.OptimizerOptions]] = {"all_on": ((), on)}
    out.update({f"no_{n}": ((n,), on) for n in speedups.NAMES})
    out["no_endgame"] = ((), no_endgame)
    out["none"] = (speedups.NAMES, no_endgame)
    out["cap_at_release"] = (
        (),
        ikkt.OptimizerOptions(line_search=ikkt.LineSearch(cap_at_release=True)),
    )
    return out


def _solve(
    pb: ikkt.MotionProblem, y: dict, off: tuple[str, ...], opts: ikkt.OptimizerOptions
) -> tuple[float, ikkt.Solution]:
    with speedups.switched_off(*off):
        t0 = time.perf_counter()
        sol = ikkt.optimize(pb, y=y, options=opts)
        return time.perf_counter() - t0, sol


def measure(T: int, runs: int = 5, ablation: bool = False) -> dict[str, Any]:
    """Solve the reaching problem ``runs`` times at horizon ``T`` in this process (with the
    floor measured between the solves, and, with ``ablation``, every variant in each round)."""
    from ikkt.experiments.reach import reach_problem

    pb, y = reach_problem(T)
    variants = _variants() if ablation else {"all_on": ((), ikkt.OptimizerOptions())}
    for off, opts in variants.values():
        _solve(pb, y, off, opts)  # warm-up: imports, caches
    sol = _solve(pb, y, *variants["all_on"])[1]
    ops = floor_operations(pb, y, sol.x)
    floor: dict[str, list[float]] = {k: [] for k in ops}
    bare = {"bare_iteration_s": bare_iteration(pb, y, sol)}
    bare_times: dict[str, list[float]] = {"bare_iteration_s": []}
    times: dict[str, list[float]] = {v: [] for v in variants}
    sols: dict[str, ikkt.Solution] = {}
    names = list(variants)
    for r in range(runs):
        for v in names[r % len(names) :] + names[: r % len(names)]:  # rotate the order
            dt, sols[v] = _solve(pb, y, *variants[v])
            times[v].append(dt)
            _time_floor(ops, floor)
            _time_floor(bare, bare_times)
    tracemalloc.start()
    ikkt.optimize(pb, y=y)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    sol = sols["all_on"]
    med = statistics.median(times["all_on"])
    per_it = med / max(sol.iterations, 1)
    parts = {k: statistics.median(v) for k, v in floor.items()}
    floor_s = sum(parts.values())
    row: dict[str, Any] = {
        "T": T,
        "median_s": med,
        "iterations": sol.iterations,
        "per_iteration_s": per_it,
        "floor_s_per_iteration": floor_s,
        "floor_ratio": per_it / floor_s,
        "floor_parts": parts,
        "bare_iteration_s": statistics.median(bare_times["bare_iteration_s"]),
        "bare_ratio": statistics.median(bare_times["bare_iteration_s"]) / floor_s,
        "converged": bool(sol.converged),
        "max_violation": sol.max_violation,
        "kkt_residual_rel": sol.kkt_residual_rel,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "traced_peak_mb": traced_peak / 2**20,
        "runs": runs,
    }
    if ablation:
        row["ablation"] = _ablation_table(times, sols, med, per_it)
    return row


def _ablation_table(
    times: dict[str, list[float]], sols: dict[str, ikkt.Solution], med: float, per_it: float
) -> dict[str, dict[str, Any]]:
    ref = sols["all_on"].x
    out = {}
    for v, ts in times.items():
        m, s = statistics.median(ts), sols[v]
        out[v] = {
            "median_s": m,
            "iterations": s.iterations,
            "per_iteration_s": m / max(s.iterations, 1),
            "time_ratio": m / med,
            "per_iteration_ratio": m / max(s.iterations, 1) / per_it,
            "converged": bool(s.converged),
            "max_dx_rad": float(np.max(np.abs(s.x - ref))),
        }
    return out


def _slope(rows: list[dict[str, Any]], key: str, t0: int, t1: int) -> float | None:
    by_t = {r["T"]: r for r in rows}
    if t0 not in by_t or t1 not in by_t:
        return None
    return math.log(by_t[t1][key] / by_t[t0][key]) / math.log(t1 / t0)


def run(
    horizons: Sequence[int] = HORIZONS, runs: int = 5, ablation: bool = False
) -> list[dict[str, Any]]:
    """Measure every horizon in a fresh subprocess; one JSON row per horizon."""
    rows = []
    for T in progress.track(horizons, "forward benchmark: horizons", unit="T"):
        cmd = [sys.executable, "-m", "ikkt.bench.forward", "--single", str(T), "--runs", str(runs)]
        out = subprocess.run(
            cmd + (["--ablation"] if ablation else []), check=True, capture_output=True, text=True
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return rows


def slopes(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Log-log slopes of time per iteration, floor and traced memory (T = 100..800 if run)."""
    ts = [r["T"] for r in rows]
    t0, t1 = (100, 800) if {100, 800} <= set(ts) else (min(ts), max(ts))
    return {
        "between": [t0, t1],
        "per_iteration_time": _slope(rows, "per_iteration_s", t0, t1),
        "floor_per_iteration": _slope(rows, "floor_s_per_iteration", t0, t1),
        "traced_memory": _slope(rows, "traced_peak_mb", t0, t1),
    }


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        f"{'T':>5} {'median s':>10} {'iters':>6} {'s/iter':>10} {'floor':>10} {'ratio':>6} "
        f"{'bare':>5} {'conv':>5} {'max viol':>9} {'RSS MB':>8} {'traced MB':>9}"
    ]
    for r in rows:
        lines.append(
            f"{r['T']:>5} {r['median_s']:>10.4f} {r['iterations']:>6} "
            f"{r['per_iteration_s']:>10.2e} {r['floor_s_per_iteration']:>10.2e} "
            f"{r['floor_ratio']:>6.2f} {r['bare_ratio']:>5.2f} {str(r['converged']):>5} "
            f"{r['max_violation']:>9.1e} "
            f"{r['peak_rss_mb']:>8.1f} {r['traced_peak_mb']:>9.2f}"
        )
    sl = slopes(rows)
    if sl["per_iteration_time"] is not None and sl["between"][0] != sl["between"][1]:
        lines.append(
            f"log-log slope T={sl['between'][0]}..{sl['between'][1]}: time/iteration "
            f"{sl['per_iteration_time']:.3f}, floor {sl['floor_per_iteration']:.3f}, "
            f"memory {sl['traced_memory']:.3f}"
        )
    for r in rows:
        for v, a in r.get("ablation", {}).items():
            lines.append(
                f"  T={r['T']:<4} {v:<20} {a['median_s']:>9.4f} s {a['iterations']:>5} it "
                f"{a['per_iteration_s']:>9.2e} s/it  time x{a['time_ratio']:.2f}  "
                f"per it x{a['per_iteration_ratio']:.2f}  dx {a['max_dx_rad']:.1e}"
            )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = ArgumentParser(
        prog="ikkt bench forward",
        description=__doc__,  # its lists as written (plain text: no reST markup)
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the results as JSON")
    ap.add_argument("--runs", type=positive_int, default=5, help="solves per horizon (median)")
    ap.add_argument("--quick", action="store_true", help="only T = 25, 50, 100")
    ap.add_argument(
        "--ablation",
        action="store_true",
        help="also time every variant with one speed-up switched off (alternating)",
    )
    ap.add_argument("--single", type=positive_int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.single is not None:
        print(json.dumps(measure(args.single, args.runs, args.ablation)))
        return 0
    rows = run(QUICK_HORIZONS if args.quick else HORIZONS, args.runs, args.ablation)
    print(format_table(rows))
    if args.json:
        print(f"wrote {write_json_atomic(args.json, {'rows': rows, 'slopes': slopes(rows)})}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
