"""Encoder readings are quantised: a joint at rest reads the same count sample after sample.

The noise estimate took the median of high-order differences, which vanish over such rest:
on recordings of a 16-bit encoder (step 2π/2¹⁶ ≈ 9.6e-5 rad) with rest before and after the
motion σ̂ was 0 (the 1e-9 floor), χ²/dof 6e8 and the verdict "no θ in this feature family
explains these demonstrations" with θ 24 % off. The readings' lattice is now found
(:func:`ikkt.demos.noise.quantization_step`) and σ̂ is at least step/√12. A repeated count
repeats its rounding error: a run of one count weighs as one reading.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.demos.noise import QUANTIZATION_SIGMA, quantization_step, quantize
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.demos.recordings._rest import noise_facts, noise_sigma
from ikkt.errors import DemonstrationError
from ikkt.learning.robust.noise import estimate_noise

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_padded_recordings as bench  # noqa: E402
from test_padded_recordings import simulate_workflow  # noqa: E402

STEP = 2 * np.pi / 2**16


def _signals(rng: np.random.Generator) -> np.ndarray:
    t = np.linspace(0.0, 1.0, 400)
    moving = np.where(t > 0.5, np.sin(3 * (t - 0.5)), 0.0)  # at rest, then moving
    return np.stack([moving, 0.2 * moving + 0.3, np.full_like(t, 0.7)], axis=1)


def test_the_step_of_quantised_readings_is_found() -> None:
    rng = np.random.default_rng(0)
    q = _signals(rng)
    zero = rng.uniform(0, STEP, size=3)
    got = quantization_step(quantize(q, STEP, zero))
    np.testing.assert_allclose(got, STEP, rtol=1e-9)  # the still joint: the others' step
    # written with 6 decimals the lattice survives (0.5 % of a step)
    np.testing.assert_allclose(
        quantization_step(np.round(quantize(q, STEP, zero), 6)), STEP, rtol=1e-3
    )
    # continuous values, noisy or not, have none
    assert not np.any(quantization_step(q + 1e-4 * rng.standard_normal(q.shape)))
    assert not np.any(quantization_step(q[:, :2]))  # exact, repeating at rest, but no lattice
    # a ramp on an even grid is a lattice, but never repeats a reading: not taken as one
    assert not np.any(quantization_step(np.linspace(0, 1, 50)[:, None]))
    # fewer than six distinct values: no step inferred
    assert not np.any(quantization_step(np.repeat([0.0, 0.1, 0.3, 0.4, 0.7], 4)[:, None]))


def test_one_detector_finds_printed_digits_on_moving_joints() -> None:
    """Readings printed in degrees to 1e-6 (1.745e-8 rad) on moving joints never repeat: the
    import's ``encoder_step`` (repeats required, the step at most 64 times below the smallest
    gap between distinct values) was 0 while the robust verdict's floor found the step. One
    detector now serves both."""
    from ikkt.demos import noise
    from ikkt.learning.robust import resolution

    assert resolution.lattice_step is noise.lattice_step
    deg6 = np.pi / 180 * 1e-6
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.007, 0.013, 300))
    q = np.round(np.stack([np.sin(t), 0.3 * np.cos(2 * t)], axis=1) / deg6) * deg6
    assert np.mean(q[1:] == q[:-1]) == 0.0  # moving throughout: no reading repeats
    np.testing.assert_allclose(quantization_step(q), deg6, rtol=1e-9)
    np.testing.assert_allclose(resolution.value_steps(q), deg6, rtol=1e-9)
    with_still = np.column_stack([q, np.full(t.size, 0.5)])  # a still joint: the others' step
    facts = noise_facts(with_still, 0, np.full(3, 1e-9), trimmed=False)
    np.testing.assert_allclose(facts["encoder_step"], deg6, rtol=1e-9)


def test_quantize_rounds_to_the_encoder_lattice() -> None:
    q = np.array([[0.0, 1.0], [0.26, 1.24]])
    np.testing.assert_allclose(quantize(q, 0.1, [0.05, 0.0]), [[0.05, 1.0], [0.25, 1.2]])
    np.testing.assert_array_equal(quantize(q, 0.0), q)
    np.testing.assert_allclose(quantize(q, [0.5, 0.0]), [[0.0, 1.0], [0.5, 1.24]])
    with pytest.raises(DemonstrationError, match="step must be finite and ≥ 0"):
        quantize(q, -0.1)


def test_quantised_rest_gives_the_quantisation_noise_not_zero() -> None:
    q = quantize(_signals(np.random.default_rng(1)), STEP, 0.01)
    # more than half of the 4th differences are exactly 0 (rest, and the still joint)
    assert np.mean(np.diff(q, 4, axis=0) == 0) > 0.5
    assert np.all(noise_sigma(q) >= QUANTIZATION_SIGMA * STEP * (1 - 1e-9))


@pytest.fixture(scope="module")
def quantised() -> tuple[object, list[ikkt.Demonstration]]:
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    rng = np.random.default_rng(3)
    demos = []
    for scene, X, y in motions:
        rec, _ = bench._recording(pb, X, 100.0, True, rng, noise=0.0)
        zero = rng.uniform(0, STEP, size=pb.n)
        read = Recording(rec.t, quantize(rec.q, STEP, zero), rec.joint_names, source=rec.source)
        demos.append(to_demonstration(read, pb, y, name=scene.name))
    return pb, demos


def test_quantised_padded_recordings_are_explained_and_theta_recovered(quantised) -> None:
    pb, demos = quantised
    noise = estimate_noise(demos)
    assert np.all(noise.sigma >= QUANTIZATION_SIGMA * STEP * (1 - 1e-9)), noise.sigma
    res = ikkt.learn_robust(pb, demos)
    assert res.explained and res.misfit < 1.5, (res.misfit, res.verdict)
    truth = np.array(list(bench.THETA.values())) / sum(bench.THETA.values())
    est = np.array([res.theta[k] for k in bench.THETA])
    assert np.max(np.abs(est - truth) / truth) < 0.08, est


def test_cli_simulates_encoder_readings_and_learn_explains_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ikkt simulate --resolution``: whole counts of a 16-bit encoder, no other noise; the
    import's σ̂ is the quantisation's (not 0), and ``ikkt learn`` explains the recordings."""
    import json

    from ikkt.cli import main

    files, facts = simulate_workflow(
        tmp_path, "--rate", "100", "--rest", "0.5", "--resolution", str(STEP)
    )
    capsys.readouterr()
    assert facts["resolution_rad"] == pytest.approx(STEP)
    q = np.loadtxt(files[0], delimiter=",", skiprows=1)[:, 1:]
    np.testing.assert_allclose(quantization_step(q), STEP, rtol=1e-6)
    assert main(["inspect", str(files[0]), "--json"]) == 0
    seen = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(seen["encoder_step"], STEP, rtol=1e-6)
    assert min(seen["noise_sigma"]) >= QUANTIZATION_SIGMA * STEP * (1 - 1e-6)
    assert main(["inspect", str(files[0])]) == 0
    assert "readings in steps of [9.6e-05" in capsys.readouterr().out
    argv = ["import", *map(str, files), "--task", str(tmp_path / "task.toml")]
    argv += ["--env", str(tmp_path / "scenes.toml"), "-o", str(tmp_path / "demos"), "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["demonstrations"]
    for r in rows:
        assert min(r["noise_sigma"]) >= QUANTIZATION_SIGMA * STEP * (1 - 1e-6), r["noise_sigma"]
        np.testing.assert_allclose(r["encoder_step"], STEP, rtol=1e-6)
    assert main([*argv[:-1]]) == 0  # the text says what it saw
    assert (
        "readings in steps of 9.6e-05 rad (encoder counts or the file's digits)"
        in capsys.readouterr().out
    )
    demos = sorted(map(str, (tmp_path / "demos").glob("*.npz")))
    argv = ["learn", str(tmp_path / "task.toml"), *demos, "-o", str(tmp_path / "m.json")]
    assert main([*argv, "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)["robust"]
    assert rob["explained"] and rob["misfit"] < 1.5, rob["verdict"]
    assert not rob["correlated"] and abs(rob["residual_correlation"]) < 0.1  # counted once
    total = sum(bench.THETA.values())
    for k, v in bench.THETA.items():
        assert abs(rob["theta"][k] - v / total) < 0.1 * v / total, (k, rob["theta"])


def test_lag_correlation_tells_white_noise_from_correlated() -> None:
    from ikkt.learning.robust.judge import lag_correlation
    from ikkt.learning.robust.verdict import correlated

    rng = np.random.default_rng(0)
    white = rng.standard_normal((2000, 3))
    assert abs(lag_correlation(white)) < 4 / np.sqrt(white.size)
    ar = np.zeros_like(white)
    for t in range(1, ar.shape[0]):  # AR(1) with ρ = 0.8
        ar[t] = 0.8 * ar[t - 1] + white[t]
    assert lag_correlation(ar) == pytest.approx(0.8, abs=0.03)
    assert lag_correlation(white[:2]) == 0.0 and lag_correlation(np.zeros((5, 2))) == 0.0
    assert correlated(0.3, 2000) and not correlated(0.05, 2000)
    assert not correlated(0.3, 100)  # 4/√100 = 0.4: within what 100 white values give


def _white(rate: float, seed: int) -> tuple[object, list[ikkt.Demonstration]]:
    """The padded motions at ``rate`` with white noise of 1e-4 rad, imported."""
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    rng = np.random.default_rng(seed)
    demos = [
        to_demonstration(bench._recording(pb, X, rate, True, rng)[0], pb, y, name=sc.name)
        for sc, X, y in motions
    ]
    return pb, demos


def test_repeated_counts_count_once(quantised) -> None:
    """At rest and in slow motion an encoder repeats its count and its rounding error: taken
    as independent readings, the residual was correlated (lag-1 ≈ 0.4) and θ's standard
    deviations 1.6–5× too small (docs/sensor-models.json); each run of a repeated count now
    weighs as one reading (``TimedSamples.weights``), on the joints whose noise is the
    rounding (``NoiseEstimate.rounding``)."""
    pb, demos = quantised
    res = ikkt.learn_robust(pb, demos)
    assert res.noise_reference.rounding is not None and res.noise_reference.rounding.all()
    assert not res.correlated and abs(res.residual_correlation) < 0.1, res.residual_correlation
    assert res.dof < 0.7 * sum(f.samples for f in res.demos) * pb.n  # the runs count once
    assert "residual lag-1 correlation" in res.summary()
    # taken as independent (the weights off), the residual is correlated, and the verdict
    # says so and names the counts
    plain = ikkt.learn_robust(pb, demos, ikkt.RobustOptions(sigma=res.noise_reference.sigma))
    assert plain.correlated and plain.residual_correlation > 0.2, plain.residual_correlation
    assert "the residual is correlated from sample to sample" in plain.verdict
    # the same motions with white noise: nothing to say
    pb, white = _white(100.0, seed=5)
    ok = ikkt.learn_robust(pb, white)
    assert not ok.correlated and abs(ok.residual_correlation) < 0.05, ok.residual_correlation
    assert "correlated" not in ok.verdict


def _filtered(rate: float, seed: int) -> tuple[object, list[ikkt.Demonstration]]:
    """The padded motions at ``rate`` read through the sensor study's 20 Hz first-order
    low-pass (``benchmarks/bench_sensors.py``), imported."""
    import bench_sensors as sensors

    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    rng = np.random.default_rng(seed)
    demos = []
    for scene, X, y in motions:
        t, q = sensors.reading("colored", pb, X, rate, rng)
        read = Recording(t - t[0], q, pb.robot.joint_names, source="filtered.csv")
        demos.append(to_demonstration(read, pb, y, name=scene.name))
    return pb, demos


def test_filtered_readings_are_named_as_a_cause() -> None:
    """Readings through a first-order low-pass (a driver's filter) at 100 Hz, whose rests
    (25 samples each) are too short to show the correlation beyond doubt on most joints: the
    verdict says that the residual is correlated and what can make it so."""
    pb, demos = _filtered(100.0, seed=7)
    res = ikkt.learn_robust(pb, demos)
    assert res.correlated and res.residual_correlation > 0.15, res.residual_correlation
    assert "filtered readings" in res.verdict, res.verdict


def test_the_verdict_names_an_encoders_counts_when_they_correlate() -> None:
    from ikkt.learning.robust.noise import NoiseEstimate
    from ikkt.learning.robust.verdict import Misfit, misfit_verdict

    ref = NoiseEstimate(
        np.full(2, 3e-5), np.eye(2), "differences", True, 99, 4, 0, np.full(2, STEP)
    )
    m = Misfit(0.9, 500, True, False, ref, np.full(2, 3e-5), (), 1, 0.4, 1000)
    text, _ = misfit_verdict(m)
    assert text.startswith("noise explains the residual")
    assert "an encoder's whole counts (step 9.6e-05 rad)" in text and "≈ 1.5×" in text, text
    plain = Misfit(0.9, 500, True, False, ref, np.full(2, 3e-5), (), 1, 0.05, 1000)
    assert "correlated" not in misfit_verdict(plain)[0]


def test_the_verdict_names_no_encoder_when_the_step_is_far_below_the_noise() -> None:
    """Readings printed to 7 decimals (a step of 1e-7 rad) under 1e-4 rad of noise: their
    rounding is no cause of a correlated residual (a Z1 recording cut before its motion
    ended was blamed on "an encoder's whole counts (step 1e-07 rad)")."""
    from ikkt.learning.robust.noise import NoiseEstimate
    from ikkt.learning.robust.verdict import Misfit, misfit_verdict

    digits = NoiseEstimate(
        np.full(2, 1e-4), np.eye(2), "differences", True, 99, 4, 0, np.full(2, 1e-7)
    )
    text, _ = misfit_verdict(
        Misfit(1e5, 500, False, False, digits, np.full(2, 5e-2), (), 1, 0.99, 1000)
    )
    assert "correlated from sample to sample" in text, text
    assert "encoder" not in text and "offset of the readings" in text, text
    unknown = NoiseEstimate(np.full(2, 1e-4), np.eye(2), "given", True, 0, 4)  # not looked for
    text, _ = misfit_verdict(
        Misfit(1e5, 500, False, False, unknown, np.full(2, 5e-2), (), 1, 0.99, 1000)
    )
    assert "an encoder's repeated counts" in text, text


def test_jittered_stamps_are_read_on_the_clock_the_readings_are_smoother_at() -> None:
    """500 Hz with stamps jittered by ±0.5 ms around even sampling (up to a quarter sample):
    the readings are smoother on the recorder's clock than at the stamps, so the import reads
    them there (with a note) and the fit is explained (read at the stamps, as the quarter-step
    rule alone did in 8 of 10 study draws: χ²/dof 2.1). Forced to the stamps, the fit is not
    explained and the verdict names the stamps and ``--timing uniform``."""
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    rng = np.random.default_rng(11)
    recs = []
    for scene, X, y in motions:
        rec, _ = bench._recording(pb, X, 500.0, True, rng)
        stamps = rec.t + rng.uniform(-0.5e-3, 0.5e-3, size=rec.t.shape)
        stamps[0] = 0.0
        recs.append((scene, y, Recording(stamps, rec.q, rec.joint_names, source="j.csv")))
    demos = [to_demonstration(r, pb, y, name=sc.name) for sc, y, r in recs]
    meta = [d.metadata["recording"] for d in demos]
    assert all(m["timing"] == "uniform" for m in meta), meta
    assert all(m["timing_test"]["roughness_ratio"] > 1.2 for m in meta), meta
    assert any(m["jitter_s"] > 0.25 * 2e-3 for m in meta), "the quarter-step rule said stamps"
    late = [m for m in meta if m["jitter_s"] > 0.25 * 2e-3]
    assert all(any("smoother on the clock" in w for w in m["warnings"]) for m in late)
    ok = ikkt.learn_robust(pb, demos)
    assert ok.explained and "time stamps" not in ok.verdict, ok.verdict
    forced = [to_demonstration(r, pb, y, name=sc.name, timing="stamps") for sc, y, r in recs]
    res = ikkt.learn_robust(pb, forced)
    assert not res.explained and "were read at their time stamps" in res.verdict, res.verdict
    assert "--timing uniform" in res.verdict


def test_filtered_readings_with_rest_are_prewhitened_and_explained() -> None:
    """Readings through a 20 Hz first-order low-pass at 500 Hz (noise AR(1) with φ ≈ 0.78):
    the leading rests show the correlation without a model (``rest_noise``), the samples are
    compared prewhitened, and the fit is explained with θ within a few percent (it was
    χ²/dof ≈ 7.6, not explained; docs/sensor-models.json)."""
    from ikkt.learning.robust.noise import rest_correlation

    pb, demos = _filtered(500.0, seed=12)
    a = np.exp(-2 * np.pi * 20.0 / 500.0)  # the filter's pole: the noise's lag-1 correlation
    found = rest_correlation(demos)
    assert found is not None and np.all(np.abs(found[0] - a) < 0.08), found
    res = ikkt.learn_robust(pb, demos)
    assert res.noise.ar is not None and res.noise.ar_rests == 3
    assert res.explained and not res.correlated, (res.misfit, res.residual_correlation)
    truth = np.array(list(bench.THETA.values())) / sum(bench.THETA.values())
    est = np.array([res.theta[k] for k in bench.THETA])
    assert np.max(np.abs(est - truth) / truth) < 0.1, est
    assert "compared prewhitened (AR(1))" in res.summary()
    assert "if the recorder filters its readings" in res.verdict, res.verdict
    # white rests: no correlation found
    pb, white = _white(500.0, seed=13)
    assert rest_correlation(white) is None
