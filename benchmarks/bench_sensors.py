"""What real sensors do to robust learning: quantised encoders, offsets, filtered readings,
clock jitter and dropouts, against white noise.

Run: ``python benchmarks/bench_sensors.py [-o docs/sensor-models.json] [--rates 100 500]
[--seeds 5] [--sensors white quantized ...]``.

The motions are those of ``bench_padded_recordings.py`` (the workflow task of
``tests/test_cli_workflow.py``, Panda, 0.8 s at 25 Hz, θ* = (1, 0.5, 2), three scenes),
sampled at each rate from 0.5 s before to 0.5 s after the motion at a random clock offset,
then read through a sensor model:

* ``white``: white noise of σ = 1e-4 rad (the reference);
* ``quantized``: a 16-bit encoder, whole counts of 2π/2¹⁶ ≈ 9.6e-5 rad, count 0 at a random
  angle per joint, no other noise (rounding error σ = step/√12 = 2.8e-5 rad);
* ``quantized+noise``: 1e-4 rad of white noise, then the 16-bit counts;
* ``quantized14``: a 14-bit encoder (step 3.8e-4 rad, rounding σ 1.1e-4), no other noise;
* ``quantized12``: a 12-bit encoder (4096 counts per turn, as hobby servos report: step
  1.5e-3 rad, rounding σ 4.4e-4), no other noise;
* ``offset``: white noise 1e-4 plus a constant calibration offset per joint, uniform in
  ±1e-4 rad (the readings, not the motion, are off);
* ``colored``: white noise of 3e-4 through a first-order low-pass at 20 Hz added to the
  motion (noise with dynamics of its own — correlated from sample to sample —, the motion
  itself unfiltered);
* ``filtered20``, ``filtered50``: the readings — motion and 3e-4 of white noise — through a
  causal first-order low-pass at 20 / 50 Hz (a driver that filters its positions);
  ``butter20``: through a causal 2nd-order Butterworth at 20 Hz (each filter has run on the
  rest long before the recording starts); ``zerophase10``: smoothed offline, a 4th-order
  Butterworth at 10 Hz forwards and backwards (``scipy.signal.filtfilt`` with its defaults), as
  motion-capture pipelines do; each of the four also ``+declared``: imported with the filter
  declared (``to_demonstration(reading_filter=...)``: ``lowpass:20``, ``lowpass:50``,
  ``butter2:20``, ``butter4:10:zero-phase``);
* ``jitter``: white noise 1e-4, the time stamps jittered uniformly by ±0.5 ms (the values
  are at the true times);
* ``irregular``: white noise 1e-4, the samples taken unevenly (up to a fifth of a step early
  or late, as a polling loop takes them) and stamped at their true times;
* ``dropout``: white noise 1e-4, 40 ms of samples missing in the middle of the motion;
* ``lossy``: white noise 1e-4 as a ROS bag over a loaded network holds it: the stamps
  jittered by ±0.4 ms, 2 % of the samples lost one by one and 40 ms in the middle of the
  motion; ``butter20+lossy`` the ``butter20`` readings so (and ``+declared``);
  ``lossy+late``: the same losses, the stamps jittered by ±0.4 of a step (±4 ms at 100 Hz,
  ±0.8 ms at 500 Hz: a loaded machine's latency);

Each recording is imported with ``to_demonstration`` (defaults) and the three are learned
with ``learn_robust`` (defaults: the timing fitted at the recorded samples). Per sensor and
rate over ``--seeds`` draws (noise, clock offsets, encoder zeros) it reports how often noise
explains the fit, χ²/dof (median, max), θ's largest relative error (median, max) and θ's
errors in its own standard deviations (``z_rms`` per parameter: ≈ 1 when the reported σ are
right), the noise σ̂ of the fit (median over joints and draws), the residual's lag-1
correlation (``RobustResult.residual_correlation``: ≈ 0 for white noise; median and max) and
how often the verdict calls the residual correlated (``RobustResult.correlated``). With
``--heldout`` also, per draw, leave-one-out plans of each scene with θ learned from the other
two against uniform θ (:func:`ikkt.learning.crossval.cross_validate`): the median over draws
of the mean tool distance [mm] to the held-out recording.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt, lfilter, lfilter_zi

import ikkt
from ikkt.demos.noise import quantize
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.files import write_json_atomic

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_padded_recordings as padded  # noqa: E402

STEP16 = 2 * np.pi / 2**16
STEP14 = 2 * np.pi / 2**14
STEP12 = 2 * np.pi / 2**12
NOISE = 1e-4

Sensor = Callable[[np.ndarray, np.ndarray, float, Any], tuple[np.ndarray, np.ndarray]]


def _white(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
    return t, q + rng.normal(scale=NOISE, size=q.shape)


def _encoder(step: float, noise: float) -> Sensor:
    def read(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
        noisy = q + rng.normal(scale=noise, size=q.shape) if noise else q
        return t, quantize(noisy, step, rng.uniform(0.0, step, size=q.shape[1]))

    return read


def _offset(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
    bias = rng.uniform(-NOISE, NOISE, size=q.shape[1])
    return t, q + bias + rng.normal(scale=NOISE, size=q.shape)


def _colored(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
    a = np.exp(-2 * np.pi * 20.0 / rate)
    e = lfilter([1 - a], [1, -a], rng.normal(scale=3 * NOISE, size=q.shape), axis=0)
    return t, q + e


#: samples of rest the filters ran on before the recording starts (their state is the rest's,
#: noise included: the filter of a driver has run long before)
WARM = 2000


def _filtered(b: np.ndarray, a: np.ndarray) -> Sensor:
    """Readings (motion and noise) through the causal filter ``b/a``, run on the rest long
    before the recording starts."""

    def read(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
        q = np.vstack([np.repeat(q[:1], WARM, axis=0), q])
        noisy = q + rng.normal(scale=3 * NOISE, size=q.shape)
        state = lfilter_zi(b, a)[:, None] * q[0][None, :]
        return t, lfilter(b, a, noisy, axis=0, zi=state)[0][WARM:]

    return read


def _first_order(cut: float) -> Sensor:
    def read(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
        a = np.exp(-2 * np.pi * cut / rate)
        return _filtered(np.array([1 - a]), np.array([1.0, -a]))(t, q, rate, rng)

    return read


def _butter(cut: float) -> Sensor:
    def read(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
        b, a = butter(2, cut / (rate / 2))
        return _filtered(np.asarray(b), np.asarray(a))(t, q, rate, rng)

    return read


def _zero_phase(order: int, cut: float) -> Sensor:
    """Readings (motion and noise) smoothed offline by ``scipy.signal.filtfilt`` of a
    Butterworth low-pass, with its defaults (odd padding), as motion-capture pipelines do."""

    def read(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
        b, a = butter(order, cut, fs=rate)
        return t, filtfilt(b, a, q + rng.normal(scale=3 * NOISE, size=q.shape), axis=0)

    return read


def _jitter(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
    stamps = t + rng.uniform(-0.5e-3, 0.5e-3, size=t.shape)
    order = np.argsort(stamps)
    return stamps[order], (q + rng.normal(scale=NOISE, size=q.shape))[order]


def _irregular(
    t: np.ndarray, at: Callable[[np.ndarray], np.ndarray], rate: float, rng: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Samples taken unevenly (a polling loop: each up to a fifth of a step early or late) and
    stamped exactly: the motion ``at`` the stamps, white noise 1e-4."""
    stamps = t + rng.uniform(-0.2 / rate, 0.2 / rate, size=t.shape)
    q = at(stamps)
    return stamps, q + rng.normal(scale=NOISE, size=q.shape)


def _dropout(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
    keep = ~((t > 0.30) & (t < 0.34))
    return t[keep], (q + rng.normal(scale=NOISE, size=q.shape))[keep]


def _lossy(base: Sensor) -> Sensor:
    """``base``'s readings as a ROS bag over a loaded network holds them: stamps jittered by
    ±0.4 ms (a fifth of a sample at 500 Hz), 2 % of the messages lost one by one at random and
    40 ms lost in the middle of the motion."""

    def read(t: np.ndarray, q: np.ndarray, rate: float, rng: Any) -> tuple[np.ndarray, np.ndarray]:
        t, q = base(t, q, rate, rng)
        keep = (rng.uniform(size=t.shape) > 0.02) & ~((t > 0.30) & (t < 0.34))
        keep[[0, -1]] = True
        stamps = t + rng.uniform(-0.4e-3, 0.4e-3, size=t.shape)
        return stamps[keep], q[keep]

    return read


def _lossy_late(
    t: np.ndarray, q: np.ndarray, rate: float, rng: Any
) -> tuple[np.ndarray, np.ndarray]:
    """``lossy``'s losses with stamps jittered by ±0.4 of a step (a loaded machine's latency:
    the intervals round a tick off)."""
    q = q + rng.normal(scale=NOISE, size=q.shape)
    keep = (rng.uniform(size=t.shape) > 0.02) & ~((t > 0.30) & (t < 0.34))
    keep[[0, -1]] = True
    stamps = t + rng.uniform(-0.4 / rate, 0.4 / rate, size=t.shape)
    return stamps[keep], q[keep]


SENSORS: dict[str, Sensor] = {
    "white": _white,
    "quantized": _encoder(STEP16, 0.0),
    "quantized+noise": _encoder(STEP16, NOISE),
    "quantized14": _encoder(STEP14, 0.0),
    "quantized12": _encoder(STEP12, 0.0),
    "offset": _offset,
    "colored": _colored,
    "filtered20": _first_order(20.0),
    "filtered50": _first_order(50.0),
    "butter20": _butter(20.0),
    "zerophase10": _zero_phase(4, 10.0),
    "jitter": _jitter,
    "dropout": _dropout,
    "lossy": _lossy(_white),
    "lossy+late": _lossy_late,
    "butter20+lossy": _lossy(_butter(20.0)),
}
#: sensors that take their samples at their own times: given the even times and the motion
Timed = Callable[
    [np.ndarray, Callable[[np.ndarray], np.ndarray], float, Any], tuple[np.ndarray, np.ndarray]
]
TIMED: dict[str, Timed] = {"irregular": _irregular}
#: the same readings imported with their filter declared (``to_demonstration(reading_filter=)``)
DECLARED: dict[str, tuple[str, str]] = {
    "filtered20+declared": ("filtered20", "lowpass:20"),
    "filtered50+declared": ("filtered50", "lowpass:50"),
    "butter20+declared": ("butter20", "butter2:20"),
    "zerophase10+declared": ("zerophase10", "butter4:10:zero-phase"),
    "butter20+lossy+declared": ("butter20+lossy", "butter2:20"),
}


def _sampled(
    pb: Any, X: np.ndarray, rate: float, rng: Any
) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """The sample times at ``rate`` with 0.5 s of rest each side of the motion ``X`` at a random
    clock offset (on the motion's clock: onset at 0), and the motion's exact values at any
    times."""
    H = pb.T * pb.tau
    step = H / (X.shape[0] - 2)
    spline = CubicSpline(np.arange(-1, X.shape[0] - 1) * step, X, axis=0)
    t = np.arange(-padded.PAD_S - rng.uniform(0.0, 1.0 / rate), H + padded.PAD_S, 1.0 / rate)

    def at(times: np.ndarray) -> np.ndarray:
        inside = spline(np.clip(times, 0.0, H))
        return np.where(times[:, None] <= 0, X[1], np.where(times[:, None] >= H, X[-1], inside))

    return t, at


def reading(
    sensor: str, pb: Any, X: np.ndarray, rate: float, rng: Any
) -> tuple[np.ndarray, np.ndarray]:
    """The motion ``X`` sampled at ``rate`` (:func:`_sampled`) and read through ``sensor``."""
    t, at = _sampled(pb, X, rate, rng)
    return (
        TIMED[sensor](t, at, rate, rng) if sensor in TIMED else SENSORS[sensor](t, at(t), rate, rng)
    )


#: the workflow task's tool frame (its reach term's)
FRAME = "panda_hand_tcp"


def _heldout_mm(pb: Any, demos: list) -> tuple[float, float]:
    """Leave-one-out (:func:`ikkt.learning.crossval.cross_validate`): the mean tool distance
    [mm] of the plans of each left-out scene to its recording, robust θ and uniform θ."""
    from ikkt.learning.crossval import cross_validate
    from ikkt.learning.heldout import uniform_theta

    report = cross_validate(
        pb,
        demos,
        frame=FRAME,
        learners={"robust": ikkt.learning.robust_learner()},
        thetas={"uniform": uniform_theta(pb)},
    )
    agg = report.aggregate
    return 1e3 * float(agg["robust"]["rms_task_mean"]), 1e3 * float(agg["uniform"]["rms_task_mean"])


def measure(
    sensor: str, rate: float, seeds: int, pb: Any, motions: list, heldout: bool = False
) -> dict[str, Any]:
    truth = np.array(list(padded.THETA.values())) / sum(padded.THETA.values())
    misfit, err, z, sig, rho, failed, held = [], [], [], [], [], [], []
    explained = flagged = 0
    for seed in range(seeds):
        rng = np.random.default_rng(1000 + seed)
        demos = []
        for scene, X, y in motions:
            base, declared = DECLARED.get(sensor, (sensor, None))
            t, q = reading(base, pb, X, rate, rng)
            rec = Recording(t - t[0], q, pb.robot.joint_names, source=f"{sensor}.csv")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                demos.append(to_demonstration(rec, pb, y, name=scene.name, reading_filter=declared))
        try:
            res = ikkt.learn_robust(pb, demos)
        except ikkt.IkktError as exc:  # reported, not a number
            failed.append(f"seed {seed}: {type(exc).__name__}: {exc}")
            continue
        est = np.array([res.theta[k] for k in padded.THETA])
        std = np.array([res.std[k] for k in padded.THETA])
        misfit.append(res.misfit)
        explained += bool(res.explained)
        err.append(float(np.max(np.abs(est - truth) / truth)))
        z.append((est - truth) / std)
        sig.append(float(np.median(res.noise.sigma)))
        rho.append(res.residual_correlation)
        flagged += bool(res.correlated)
        if heldout:
            held.append(_heldout_mm(pb, demos))
    zz = np.array(z) if z else np.zeros((0, truth.size))
    done = len(misfit)
    return {
        "sensor": sensor,
        "rate_hz": rate,
        "seeds": seeds,
        "fitted": done,
        "failed": failed,
        "explained": explained,
        "correlated": flagged,
        "misfit_median": float(np.median(misfit)) if done else None,
        "misfit_max": float(np.max(misfit)) if done else None,
        "theta_error_median": float(np.median(err)) if done else None,
        "theta_error_max": float(np.max(err)) if done else None,
        "z_rms": np.sqrt((zz**2).mean(axis=0)).tolist() if done else None,
        "sigma_median": float(np.median(sig)) if done else None,
        "residual_correlation_median": float(np.median(rho)) if done else None,
        "residual_correlation_max": float(np.max(rho)) if done else None,
        "heldout_robust_mm_median": float(np.median([h[0] for h in held])) if held else None,
        "heldout_uniform_mm_median": float(np.median([h[1] for h in held])) if held else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="docs/sensor-models.json")
    ap.add_argument("--rates", type=float, nargs="+", default=[100.0, 500.0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sensors", nargs="+", default=[*SENSORS, *TIMED, *DECLARED])
    ap.add_argument(
        "--heldout",
        action="store_true",
        help="also leave-one-out plans per draw: robust θ against uniform θ [mm] (4× the time)",
    )
    args = ap.parse_args(argv)
    logging.getLogger("ikkt").setLevel(logging.ERROR)  # the import's notes, per recording
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = padded._motions(Path(tmp))
    rows = []
    head = f"{'sensor':>16} {'Hz':>5} {'expl':>5} {'χ²/dof':>9} {'max':>9} {'θ err':>7} {'max':>7}"
    print(head + "  z RMS per parameter   σ̂ [rad]   ρ med   max  correlated")
    for sensor in args.sensors:
        for rate in args.rates:
            r = measure(sensor, rate, args.seeds, pb, motions, args.heldout)
            rows.append(r)
            if not r["fitted"]:
                print(f"{sensor:>16} {rate:>5.0f} failed: {r['failed'][0]}")
                continue
            zs = " ".join(f"{v:5.2f}" for v in r["z_rms"])
            print(
                f"{sensor:>16} {rate:>5.0f} {r['explained']:>2}/{r['fitted']:<2} "
                f"{r['misfit_median']:>9.3g} {r['misfit_max']:>9.3g} "
                f"{r['theta_error_median']:>7.3f} {r['theta_error_max']:>7.3f}  {zs}   "
                f"{r['sigma_median']:.2e} {r['residual_correlation_median']:5.2f} "
                f"{r['residual_correlation_max']:5.2f}  {r['correlated']:>2}/{r['fitted']}"
                + (f"  ({len(r['failed'])} failed)" if r["failed"] else "")
                + (
                    f"  held out: robust {r['heldout_robust_mm_median']:.3g} mm, uniform "
                    f"{r['heldout_uniform_mm_median']:.3g} mm"
                    if args.heldout and r["fitted"]
                    else ""
                )
            )
    write_json_atomic(Path(args.output), {"rows": rows, "noise_rad": NOISE, "theta": padded.THETA})
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
