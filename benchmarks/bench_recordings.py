"""Recording import study: interpolation accuracy vs. sampling, spline dips, CSV read speed.

Run: ``python benchmarks/bench_recordings.py [-o out/bench_recordings.json]``.

1. A smooth analytic motion of the Panda's 7 joints over 2 s (minimum-jerk from ``x0`` to the
   reach solution's end plus a 0.05 rad sine per joint: not piecewise cubic, so neither method
   is favoured) is sampled with steps ``ratio·τ`` of the 50 Hz grid (τ = 0.02 s), on the grid
   and shifted by 0.37 steps, imported with ``method="linear"`` and ``"cubic"``, and compared
   with the motion on the grid: largest position error [rad] and largest acceleration error
   (second differences of ``x_0..x_T`` / τ²) in % of the peak acceleration.
2. How far a cubic spline dips below a floor that a joint reaches at 1 unit/s and stays on.
3. Seconds to read a 60 s, 1 kHz, 9-column CSV (noisy on a shared machine).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

import ikkt
from ikkt.demos.recordings import Recording, read_csv, to_demonstration
from ikkt.experiments.reach import reach_problem
from ikkt.files import write_json_atomic


def _motion(x0: np.ndarray, x1: np.ndarray):  # noqa: ANN202 - t ↦ (len(t), n)
    phase = np.arange(x0.size)

    def q(t: np.ndarray) -> np.ndarray:
        u = np.clip(np.asarray(t)[:, None] / 2.0, 0, 1)
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        return (
            x0
            + (x1 - x0) * s
            + 0.05 * np.sin(np.pi * u) * np.sin(3 * np.asarray(t)[:, None] + phase)
        )

    return q


def interpolation_table() -> list[dict[str, float]]:
    pb, y = reach_problem(T=100, duration=2.0)
    sol = ikkt.optimize(pb, y=y)
    q = _motion(pb.x0, sol.x[-1])
    grid = np.arange(101) * pb.tau
    ref = q(grid)
    acc_ref = np.diff(ref, 2, axis=0) / pb.tau**2
    peak = float(np.abs(acc_ref).max())
    rows = []
    for ratio in (0.1, 0.25, 0.5, 0.8, 1.0, 1.3, 2.5, 5.0):
        step = ratio * pb.tau
        for offset in (0.0, 0.37):
            t = np.clip(np.arange(0, 2.0 + 1e-12, step) + offset * step, 0, 2.0)
            t = np.unique(np.concatenate([[0.0], t, [2.0]]))
            rec = Recording(t, q(t), pb.robot.joint_names)
            row = {"ratio": ratio, "offset_steps": offset}
            for method in ("linear", "cubic"):
                d = to_demonstration(rec, pb, method=method, timing="stamps", includes_start=True)
                X = np.vstack([d.prefix[-1:], d.x])
                acc = np.diff(X, 2, axis=0) / pb.tau**2
                row[f"{method}_x_err_rad"] = float(np.abs(X - ref).max())
                row[f"{method}_acc_err_pct"] = float(100 * np.abs(acc - acc_ref).max() / peak)
            rows.append(row)
    return rows


def spline_dips() -> dict[str, float]:
    grid = np.arange(0, 2.0001, 0.02)
    out = {}
    for step in (0.001, 0.01, 0.02, 0.05):
        worst = 0.0
        for off in np.linspace(0, step, 7, endpoint=False):
            t = np.arange(0, 2 + 1e-12, step) + off
            t = t[t <= 2]
            worst = min(worst, float(CubicSpline(t, np.maximum(0, 1 - t))(grid).min()))
        out[f"step_{step:g}_s"] = worst
    return out


def read_speed() -> dict[str, float]:
    t = np.arange(60001) * 0.001
    cols = np.column_stack([t, np.sin(t[:, None] * np.arange(1, 9))])
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "big.csv"
        header = ",".join(["time", *(f"j{i}" for i in range(8))])
        np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt="%.17g")
        start = time.perf_counter()
        rec = read_csv(path)
        return {"rows": rec.K, "columns": 9, "seconds": time.perf_counter() - start}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", default="out/bench_recordings.json")
    args = ap.parse_args(argv)
    result = {
        "interpolation": interpolation_table(),
        "cubic_dip_below_floor_per_unit_speed": spline_dips(),
        "csv_read": read_speed(),
        "note": "timings are noisy on a shared machine; accuracy numbers are deterministic",
    }
    print(write_json_atomic(args.out, result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
