"""Recordings with rest before and after the motion, and motions the grid only approximates:
how well the import and robust learning find the motion and θ.

Run: ``python benchmarks/bench_padded_recordings.py [-o out/padded.json] [--rates 25 100]
[--seeds 10] [--fine 4]``.

Real recordings hold rest before and after the motion, and the recorder's clock is not the
motion's: the motion starts between two samples. ``ikkt import`` trims the rest (rest ends
where a joint leaves it by more than ``rest_tol``, backed off to within 3 σ̂) and maps what is
left onto the horizon, keeping the samples at their times; robust learning fits each
motion's onset and duration there. This study makes such recordings from known optimal
motions and measures what the import and the robust fit make of them:

1. the task of ``tests/test_cli_workflow.py`` (Panda, 0.8 s at 25 Hz: acceleration,
   velocity and final-position costs, a final height equality, joint limits), θ* =
   (1, 0.5, 2); the optimal motion of each of its three scenes, on the task's grid (a motion
   of the task's own discrete model, as ``ikkt simulate`` makes them), or with ``--fine F``
   on a grid ``F`` times finer (a continuous motion, as a real one, that the task's grid
   only approximates);
2. per sampling rate: the motion as a cubic spline through its grid values (rest at ``x0``
   before ``t = 0``, at ``x_T`` after the horizon), sampled from 0.5 s before to 0.5 s after
   with a random clock offset (uniform within one sample), plus 1e-4 rad of noise;
3. ``to_demonstration`` (defaults: ``duration="scale"``), then ``learn_robust`` with the
   motions' timing fitted at the recorded samples (``RobustOptions.timing="fit"``, the
   default) and with the import's timing (``"import"``: the grid values as imported);
4. the same with recordings that span exactly the horizon (no rest to find, nothing
   trimmed).

Per rate, kind and timing it reports the import's onset and end errors against the true
ones [ms], the fitted ones when fitted [µs], the robust fit's χ²/dof, whether noise explains
it, and θ's largest relative error and that error over its standard deviation. With
``--seeds N`` also the calibration of the timed fit over ``N`` noise draws and clock offsets
per rate (padded recordings: how often noise explains it, χ²/dof, θ's errors in its reported
standard deviations).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

import ikkt
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.files import write_json_atomic
from ikkt.task import load_scenes, load_task

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_cli_workflow import SCENES, TASK, THETA  # noqa: E402

NOISE = 1e-4
PAD_S = 0.5


def _motions(folder: Path, fine: int = 1) -> tuple[Any, list[tuple[Any, np.ndarray, dict]]]:
    """The task's problem and per scene ``[x₀; x₀; x_1..x_T]`` of the optimal motion at θ*:
    on the task's grid, or with ``fine > 1`` on a grid ``fine`` times finer over the same
    duration (a motion that the task's grid only approximates, as a real one)."""
    (folder / "task.toml").write_text(TASK)
    (folder / "scenes.toml").write_text(SCENES)
    task = load_task(folder / "task.toml")
    pb = task.problem()
    made = task.with_horizon(pb.T * fine, pb.tau / fine) if fine > 1 else task
    mpb = made.problem()
    out = []
    for scene in load_scenes(folder / "scenes.toml"):
        sol = ikkt.optimize(mpb, THETA, made.environment(scene))
        out.append((scene, np.vstack([mpb.x0, mpb.x0, sol.x]), task.environment(scene)))
    return pb, out


def _recording(
    pb: Any, X: np.ndarray, rate: float, pad: bool, rng: Any, noise: float = NOISE
) -> tuple[Recording, float]:
    """The motion ``X`` (nodes from −1 over the task's duration) sampled at ``rate`` (with
    rest padding and a clock offset when ``pad``) with white noise of ``noise`` [rad];
    returns the recording and the true onset on its clock [s]."""
    H = pb.T * pb.tau
    step = H / (X.shape[0] - 2)
    spline = CubicSpline(np.arange(-1, X.shape[0] - 1) * step, X, axis=0)
    if pad:
        offset = rng.uniform(0.0, 1.0 / rate)
        t = np.arange(-PAD_S - offset, H + PAD_S, 1.0 / rate)
    else:
        t = np.linspace(0.0, H, round(H * rate) + 1)
    inside = spline(np.clip(t, 0.0, H))
    q = np.where(t[:, None] <= 0, X[1], np.where(t[:, None] >= H, X[-1], inside))
    q = q + rng.normal(scale=noise, size=q.shape)
    rec = Recording(t=t - t[0], q=q, joint_names=pb.robot.joint_names, source="padded.csv")
    return rec, float(-t[0])


def run(rates: list[float], seed: int = 0, fine: int = 1) -> list[dict[str, Any]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = _motions(Path(tmp), fine)
        truth = np.array(list(THETA.values())) / sum(THETA.values())
        for rate in rates:
            for pad in (True, False):
                rng = np.random.default_rng(seed)
                demos, truths, onset_ms, end_ms = [], [], [], []
                for scene, X, y in motions:
                    rec, t0 = _recording(pb, X, rate, pad, rng)
                    d = to_demonstration(rec, pb, y, name=scene.name)
                    meta = d.metadata["recording"]
                    start = float(rec.t[meta["trimmed_start"]])
                    truths.append(t0 - start)  # the true onset from the import's x₀ sample
                    onset_ms.append(1e3 * (start - t0))
                    end_ms.append(1e3 * (start + meta["motion_duration_s"] - t0 - pb.T * pb.tau))
                    demos.append(d)
                for timing in ("fit", "import"):
                    res = ikkt.learn_robust(pb, demos, ikkt.RobustOptions(timing=timing))
                    rows.append(_row(res, pb, rate, pad, timing, truth, truths, onset_ms, end_ms))
    return rows


def _row(
    res: Any,
    pb: Any,
    rate: float,
    pad: bool,
    timing: str,
    truth: np.ndarray,
    onsets: list[float],
    onset_ms: list[float],
    end_ms: list[float],
) -> dict[str, Any]:
    est = np.array([res.theta[k] for k in THETA])
    std = np.array([res.std[k] for k in THETA])
    H = pb.T * pb.tau
    fitted = [f for f in res.demos if f.onset_s is not None]
    pairs = list(zip(fitted, onsets, strict=True)) if fitted else []
    return {
        "rate_hz": rate,
        "kind": "padded" if pad else "spans the horizon",
        "timing": timing,
        "onset_error_ms": onset_ms,
        "end_error_ms": end_ms,
        "fitted_onset_error_us": [1e6 * (f.onset_s - o) for f, o in pairs],
        "fitted_end_error_us": [1e6 * (f.onset_s + f.duration_s - o - H) for f, o in pairs],
        "misfit": res.misfit,
        "explained": res.explained,
        "theta_max_rel_error": float(np.max(np.abs(est - truth) / truth)),
        "theta_max_error_over_std": float(np.max(np.abs(est - truth) / std)),
    }


def calibration(rates: list[float], seeds: int, fine: int = 1) -> list[dict[str, Any]]:
    """Per rate, the padded recordings with the timing fitted over ``seeds`` noise draws and
    clock offsets: how often noise explains the fit, its χ²/dof, and θ's errors in its own
    standard deviations (``z``: mean ≈ 0 and RMS ≈ 1 when the reported σ are right)."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = _motions(Path(tmp), fine)
    truth = np.array(list(THETA.values())) / sum(THETA.values())
    for rate in rates:
        z, misfit, explained, err = [], [], 0, []
        for seed in range(seeds):
            rng = np.random.default_rng(100 + seed)
            demos = [
                to_demonstration(_recording(pb, X, rate, True, rng)[0], pb, y, name=sc.name)
                for sc, X, y in motions
            ]
            res = ikkt.learn_robust(pb, demos)
            est = np.array([res.theta[k] for k in THETA])
            z.append((est - truth) / np.array([res.std[k] for k in THETA]))
            misfit.append(res.misfit)
            explained += bool(res.explained)
            err.append(float(np.max(np.abs(est - truth) / truth)))
        zz = np.array(z)
        out.append(
            {
                "rate_hz": rate,
                "seeds": seeds,
                "explained": explained,
                "misfit_median": float(np.median(misfit)),
                "misfit_max": float(np.max(misfit)),
                "z_mean": zz.mean(axis=0).tolist(),
                "z_rms": np.sqrt((zz**2).mean(axis=0)).tolist(),
                "theta_error_median": float(np.median(err)),
                "theta_error_max": float(np.max(err)),
            }
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", help="write the rows as JSON")
    ap.add_argument("--rates", type=float, nargs="+", default=[25.0, 100.0, 500.0])
    ap.add_argument(
        "--seeds",
        type=int,
        default=0,
        help="also the calibration over this many noise draws per rate (padded, timing fitted)",
    )
    ap.add_argument(
        "--fine",
        type=int,
        default=1,
        help="make the motions on a grid this many times finer than the task's (1: on its grid)",
    )
    args = ap.parse_args(argv)
    rows = run(args.rates, fine=args.fine)
    for r in rows:
        on = ", ".join(f"{v:+.1f}" for v in r["onset_error_ms"])
        end = ", ".join(f"{v:+.1f}" for v in r["end_error_ms"])
        fit = ""
        if r["fitted_onset_error_us"]:
            fon = ", ".join(f"{v:+.0f}" for v in r["fitted_onset_error_us"])
            fend = ", ".join(f"{v:+.0f}" for v in r["fitted_end_error_us"])
            fit = f"; fitted onset [{fon}] µs, end [{fend}] µs"
        print(
            f"{r['rate_hz']:5.0f} Hz {r['kind']:<18} timing {r['timing']:<6}: import onset "
            f"[{on}] ms, end [{end}] ms{fit}: χ²/dof {r['misfit']:.3g} "
            f"({'explained' if r['explained'] else 'not explained'}), θ error "
            f"{100 * r['theta_max_rel_error']:.1f} % ({r['theta_max_error_over_std']:.2g} σ)"
        )
    cal = calibration(args.rates, args.seeds, args.fine) if args.seeds > 0 else []
    for c in cal:
        print(
            f"{c['rate_hz']:5.0f} Hz calibration over {c['seeds']} draws: explained "
            f"{c['explained']}/{c['seeds']}, χ²/dof median {c['misfit_median']:.3g} (max "
            f"{c['misfit_max']:.3g}), θ z mean {np.round(c['z_mean'], 2).tolist()} RMS "
            f"{np.round(c['z_rms'], 2).tolist()}, θ error median "
            f"{100 * c['theta_error_median']:.1f} % (max {100 * c['theta_error_max']:.1f} %)"
        )
    if args.output:
        out = {"fine": args.fine, "noise_rad": NOISE, "rows": rows, "calibration": cal}
        print(write_json_atomic(args.output, out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
