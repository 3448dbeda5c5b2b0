"""Forward-solver scaling benchmark: the Panda reaching problem for growing horizons.

Writes a JSON list of rows ``{"T", "median_s", "iterations", "converged", "max_violation",
"peak_rss_mb", "per_iteration_s", "traced_peak_mb", "kkt_residual_rel", "runs"}``.

Each horizon runs in its own subprocess so that its peak resident set size is its own. Each
row is the median of ``runs`` solves. ``per_iteration_s = median_s / iterations`` is what must
grow linearly in T (the banded solve is O(T·n·((k+1)n)²)).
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
from collections.abc import Sequence
from typing import Any

from ikkt import progress
from ikkt.cli.args import ArgumentParser, output_path, positive_int
from ikkt.files import write_json_atomic

HORIZONS = (25, 50, 100, 200, 400, 800)
QUICK_HORIZONS = (25, 50, 100)


def measure(T: int, runs: int = 5) -> dict[str, Any]:
    """Solve the reaching problem ``runs`` times at horizon ``T`` in this process."""
    from ikkt.experiments.reach import reach_problem
    from ikkt.solve import optimize

    pb, y = reach_problem(T)
    optimize(pb, y=y)  # warm-up: imports, caches
    times, sol = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        sol = optimize(pb, y=y)
        times.append(time.perf_counter() - t0)
    assert sol is not None
    tracemalloc.start()
    optimize(pb, y=y)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    med = statistics.median(times)
    return {
        "T": T,
        "median_s": med,
        "iterations": sol.iterations,
        "per_iteration_s": med / max(sol.iterations, 1),
        "converged": bool(sol.converged),
        "max_violation": sol.max_violation,
        "kkt_residual_rel": sol.kkt_residual_rel,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "traced_peak_mb": traced_peak / 2**20,
        "runs": runs,
    }


def _slope(rows: list[dict[str, Any]], key: str, t0: int, t1: int) -> float | None:
    by_t = {r["T"]: r for r in rows}
    if t0 not in by_t or t1 not in by_t:
        return None
    return math.log(by_t[t1][key] / by_t[t0][key]) / math.log(t1 / t0)


def run(horizons: Sequence[int] = HORIZONS, runs: int = 5) -> list[dict[str, Any]]:
    """Measure every horizon in a fresh subprocess; one JSON row per horizon."""
    rows = []
    for T in progress.track(horizons, "forward benchmark: horizons", unit="T"):
        out = subprocess.run(
            [sys.executable, "-m", "ikkt.bench.forward", "--single", str(T), "--runs", str(runs)],
            check=True,
            capture_output=True,
            text=True,
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return rows


def slopes(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Log-log slopes of time per iteration and traced memory (T = 100..800 when present)."""
    ts = [r["T"] for r in rows]
    t0, t1 = (100, 800) if {100, 800} <= set(ts) else (min(ts), max(ts))
    return {
        "between": [t0, t1],
        "per_iteration_time": _slope(rows, "per_iteration_s", t0, t1),
        "traced_memory": _slope(rows, "traced_peak_mb", t0, t1),
    }


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [
        f"{'T':>5} {'median s':>10} {'iters':>6} {'s/iter':>10} {'conv':>5} "
        f"{'max viol':>9} {'RSS MB':>8} {'traced MB':>9}"
    ]
    for r in rows:
        lines.append(
            f"{r['T']:>5} {r['median_s']:>10.4f} {r['iterations']:>6} "
            f"{r['per_iteration_s']:>10.2e} {str(r['converged']):>5} {r['max_violation']:>9.1e} "
            f"{r['peak_rss_mb']:>8.1f} {r['traced_peak_mb']:>9.2f}"
        )
    sl = slopes(rows)
    if sl["per_iteration_time"] is not None and sl["between"][0] != sl["between"][1]:
        lines.append(
            f"log-log slope T={sl['between'][0]}..{sl['between'][1]}: time/iteration "
            f"{sl['per_iteration_time']:.3f}, memory {sl['traced_memory']:.3f}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = ArgumentParser(prog="ikkt bench forward", description=__doc__)
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the results as JSON")
    ap.add_argument("--runs", type=positive_int, default=5, help="solves per horizon (median)")
    ap.add_argument("--quick", action="store_true", help="only T = 25, 50, 100")
    ap.add_argument("--single", type=positive_int, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.single is not None:
        print(json.dumps(measure(args.single, args.runs)))
        return 0
    rows = run(QUICK_HORIZONS if args.quick else HORIZONS, args.runs)
    print(format_table(rows))
    if args.json:
        write_json_atomic(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
