"""Which times the import reads a recording at: the recorder's even clock or the stamps,
chosen by which of the two the readings are smoother at (``_clock.smoother_at``), the
stamps' distance to the clock deciding only when the readings cannot tell."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ikkt.demos.recordings import time_model
from ikkt.demos.recordings._clock import SMOOTHER_RATIO, timing_note

NOISE = 1e-4


def _motion(t: np.ndarray) -> np.ndarray:
    """A minimum-jerk move of 0.8 s of 7 joints (0.2–0.6 rad) between rests."""
    s = np.clip(t / 0.8, 0.0, 1.0)
    return np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, np.linspace(0.2, 0.6, 7))


def _clock(rate: float) -> np.ndarray:
    return np.arange(-0.5, 1.3, 1.0 / rate)


@pytest.mark.parametrize("rate", [100.0, 500.0, 1000.0])
@pytest.mark.parametrize("seed", range(3))
def test_even_samples_with_latency_stamps_are_read_on_the_clock(rate: float, seed: int) -> None:
    """Samples taken evenly, stamped up to 0.3 of a step late or early (past the quarter-step
    rule, which read them at the stamps): read on the clock, to the true times."""
    rng = np.random.default_rng(seed)
    t = _clock(rate)
    q = _motion(t) + rng.normal(scale=NOISE, size=(t.size, 7))
    stamps = t + rng.uniform(-0.3, 0.3, size=t.size) / rate
    times, facts = time_model(stamps - stamps[0], "auto", q)
    assert facts["timing"] == "uniform", facts
    assert facts["timing_test"]["roughness_ratio"] > SMOOTHER_RATIO
    off = times - (t - stamps[0])  # the clock's times, up to the line's fitted offset
    assert np.max(np.abs(off - off.mean())) < 0.05 / rate
    assert np.max(np.abs(off)) < 0.25 * np.max(np.abs(stamps - t))
    assert "smoother on the clock" in str(timing_note(facts))
    _, rule_only = time_model(stamps - stamps[0], "auto")  # without readings: the rule
    assert rule_only["timing"] == "stamps"


@pytest.mark.parametrize("rate", [100.0, 500.0])
@pytest.mark.parametrize("seed", range(3))
def test_uneven_samples_stamped_exactly_are_read_at_the_stamps(rate: float, seed: int) -> None:
    """A polling loop: each sample up to a fifth of a step early or late, stamped exactly
    (within the quarter-step rule, which read them on an even clock: off by velocity × 2 ms at
    100 Hz, 16× the noise): read at the stamps."""
    rng = np.random.default_rng(seed)
    stamps = _clock(rate) + rng.uniform(-0.2, 0.2, size=_clock(rate).size) / rate
    q = _motion(stamps) + rng.normal(scale=NOISE, size=(stamps.size, 7))
    times, facts = time_model(stamps - stamps[0], "auto", q)
    assert facts["timing"] == "stamps", facts
    assert facts["timing_test"]["roughness_ratio"] < 1.0 / SMOOTHER_RATIO
    np.testing.assert_array_equal(times, stamps - stamps[0])
    assert "sampled unevenly" in str(timing_note(facts))
    _, rule_only = time_model(stamps - stamps[0], "auto")
    assert rule_only["timing"] == "uniform"


def test_readings_at_rest_leave_the_choice_to_the_stamps() -> None:
    """No motion: the readings cannot tell, the quarter-step rule decides (both ways)."""
    rng = np.random.default_rng(4)
    t = _clock(200.0)
    q = 0.3 + rng.normal(scale=NOISE, size=(t.size, 7))
    for spread, timing in ((0.1, "uniform"), (0.4, "stamps")):
        stamps = t + rng.uniform(-spread, spread, size=t.size) / 200.0
        _, facts = time_model(stamps - stamps[0], "auto", q)
        assert facts["timing"] == timing
        assert 1.0 / SMOOTHER_RATIO < facts["timing_test"]["roughness_ratio"] < SMOOTHER_RATIO
        assert timing_note(facts) is None


def test_even_stamps_are_unchanged_by_the_readings() -> None:
    """Stamps on an even clock: the same times with and without the readings, and the
    explicit timings ignore the readings."""
    t = _clock(250.0)
    q = _motion(t) + np.random.default_rng(5).normal(scale=NOISE, size=(t.size, 7))
    with_q, facts = time_model(t - t[0], "auto", q)
    without, _ = time_model(t - t[0], "auto")
    np.testing.assert_array_equal(with_q, without)
    assert facts["timing"] == "uniform" and timing_note(facts) is None
    stamps = t + np.random.default_rng(6).uniform(-0.3, 0.3, size=t.size) / 250.0
    for timing in ("uniform", "stamps"):
        forced, ff = time_model(stamps - stamps[0], timing, q)
        assert ff["timing"] == timing and "timing_test" not in ff
        np.testing.assert_array_equal(forced, time_model(stamps - stamps[0], timing)[0])


@pytest.mark.parametrize("spread", [0.2, 0.4])
def test_lost_samples_and_latency_stamps(spread: float) -> None:
    """Even samples with stamps jittered by 0.2 / 0.4 of a step and 12 samples lost in a row
    during the motion: read on the clock, the loss found, the test skipping the windows across
    the gap (at 0.4 the intervals round a tick off: the clock locked on the stamps' phase)."""
    rng = np.random.default_rng(7)
    t = _clock(500.0)
    q = _motion(t) + rng.normal(scale=NOISE, size=(t.size, 7))
    keep = np.ones(t.size, bool)
    keep[400:412] = False
    stamps = (t + rng.uniform(-spread, spread, size=t.size) / 500.0)[keep]
    times, facts = time_model(stamps - stamps[0], "auto", q[keep])
    assert facts["timing"] == "uniform" and facts["lost_samples"] == 12, facts
    assert facts["timing_test"]["samples"] == keep.sum() - 4 - 4  # 4 windows hold the gap
    assert facts["timing_test"]["roughness_ratio"] > SMOOTHER_RATIO
    off = times - (t[keep] - stamps[0])
    assert np.max(np.abs(off - off.mean())) < 0.05 / 500.0


def test_wrong_readings_shape_is_no_test() -> None:
    """Readings that are not one row per stamp are not compared (the rule decides)."""
    t = _clock(100.0)
    _, facts = time_model(t - t[0], "auto", np.zeros((t.size - 1, 7)))
    assert facts["timing"] == "uniform" and facts["timing_test"]["samples"] == 0


def test_prediction_errors_are_the_fourth_difference_at_even_times() -> None:
    """At even times the normalised cubic-prediction error is Δ⁴q/√70 (to rounding), and
    its scale is the noise's at uneven times too."""
    from ikkt.demos.noise import prediction_errors

    rng = np.random.default_rng(8)
    t = np.arange(400) * 0.01
    q = rng.normal(size=(400, 3))
    np.testing.assert_allclose(
        prediction_errors(t, q), np.diff(q, n=4, axis=0) / np.sqrt(70.0), atol=1e-12
    )
    uneven = t + rng.uniform(-0.002, 0.002, size=t.size)
    e = prediction_errors(uneven, 1e-4 * rng.normal(size=(400, 3)) + _motion(uneven)[:, :3])
    assert abs(np.std(e) / 1e-4 - 1.0) < 0.1


def test_learning_noise_of_uneven_samples_is_not_inflated_by_the_motion() -> None:
    """Samples taken up to a fifth of a step early or late at 100 Hz, read at their stamps:
    learning's σ̂ is the sensor's (4th differences at the uneven times had doubled it on the
    moving joints — the study's median 2.6e-4: χ²/dof 0.36 with the timing right, 1.6 on an
    even clock; evenly sampled readings of these motions give σ̂ up to 1.26× on a joint)."""
    import sys
    import tempfile
    from pathlib import Path

    from ikkt.demos.recordings import Recording, to_demonstration
    from ikkt.learning.robust.noise import estimate_noise

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_padded_recordings as padded
    import bench_sensors as sensors

    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = padded._motions(Path(tmp))
    rng = np.random.default_rng(9)
    demos = []
    for scene, X, y in motions:
        t, q = sensors.reading("irregular", pb, X, 100.0, rng)
        rec = Recording(t - t[0], q, pb.robot.joint_names, source="poll.csv")
        demos.append(to_demonstration(rec, pb, y, name=scene.name))
    assert all(d.metadata["recording"]["timing"] == "stamps" for d in demos)
    sig = estimate_noise(demos).sigma
    assert abs(np.median(sig) / NOISE - 1.0) < 0.1 and np.max(sig) < 1.3 * NOISE, sig


def test_inspect_names_readings_smoother_at_uneven_stamps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ikkt inspect`` of a polling loop's CSV (samples up to a fifth of a step uneven,
    stamped exactly): not an even clock, and it says why."""
    from ikkt.cli import main

    rng = np.random.default_rng(10)
    stamps = _clock(100.0) + rng.uniform(-0.2, 0.2, size=_clock(100.0).size) / 100.0
    q = _motion(stamps) + rng.normal(scale=NOISE, size=(stamps.size, 7))
    rows = [",".join(["t", *(f"j{k}" for k in range(7))])]
    rows += [
        ",".join(f"{v:.9g}" for v in (s - stamps[0], *r)) for s, r in zip(stamps, q, strict=True)
    ]
    path = tmp_path / "poll.csv"
    path.write_text("\n".join(rows) + "\n")
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Hz, an even clock" not in out and "sampled unevenly" in out, out


@pytest.mark.parametrize("rate", [200.0, 1000.0])
@pytest.mark.parametrize("seed", range(4))
def test_ticks_of_stamps_jittered_nearly_half_a_step(rate: float, seed: int) -> None:
    """Stamps jittered by ±0.4 of a step (their intervals round a tick off in 14 % of
    cases) with 2 % of the samples lost one by one and 20 in a row: every tick found."""
    from ikkt.demos.recordings._clock import sample_ticks

    rng = np.random.default_rng(20 + seed)
    t = np.arange(int(4 * rate)) / rate
    keep = rng.uniform(size=t.size) > 0.02
    keep[[0, -1]] = True
    keep[t.size // 2 : t.size // 2 + 20] = False
    stamps = (t + rng.uniform(-0.4, 0.4, size=t.size) / rate)[keep]
    n = sample_ticks(stamps - stamps[0], float(np.median(np.diff(stamps))))
    assert n is not None
    np.testing.assert_array_equal(n, np.round((t[keep] - t[keep][0]) * rate))


def test_samples_at_random_intervals_are_on_no_clock() -> None:
    """Samples at intervals uniform in 0.3..1.7 of a step: no ticks, read at the stamps."""
    from ikkt.demos.recordings._clock import sample_ticks

    rng = np.random.default_rng(30)
    stamps = np.cumsum(rng.uniform(0.3, 1.7, size=900)) / 500.0
    assert sample_ticks(stamps - stamps[0], float(np.median(np.diff(stamps)))) is None
    q = _motion(stamps - 0.5) + rng.normal(scale=NOISE, size=(stamps.size, 7))
    _, facts = time_model(stamps - stamps[0], "auto", q)
    assert facts["timing"] == "stamps"


def test_ticks_of_a_short_jittered_recording() -> None:
    """180 samples at 100 Hz, stamps ±0.4 of a step, 2 % lost and 4 in a row, 20 draws: every
    tick found (of few samples a noise peak of the phase search can be the highest: the
    next peaks are tried; the intervals' median can be 7 % off the step). Measured over 400
    draws: 4 give no clock (read at the stamps), none a wrong tick."""
    from ikkt.demos.recordings._clock import sample_ticks

    for seed in range(20):
        rng = np.random.default_rng(40 + seed)
        t = np.arange(180) / 100.0
        keep = rng.uniform(size=t.size) > 0.02
        keep[[0, -1]] = True
        keep[80:84] = False
        stamps = (t + rng.uniform(-0.4, 0.4, size=t.size) / 100.0)[keep]
        n = sample_ticks(stamps - stamps[0], float(np.median(np.diff(stamps))))
        assert n is not None, seed
        np.testing.assert_array_equal(n, np.round((t[keep] - t[keep][0]) * 100.0))


def test_no_clock_and_lost_samples_are_read_at_the_stamps() -> None:
    """Stamps on no clock (intervals 0.3–1.7 steps) with 30 samples missing: the indices'
    line is half a step and more off the stamps, so it is not offered to the readings."""
    rng = np.random.default_rng(31)
    stamps = np.cumsum(rng.uniform(0.3, 1.7, size=900)) / 500.0
    keep = np.ones(stamps.size, bool)
    keep[400:430] = False
    q = _motion(stamps - 0.5) + rng.normal(scale=NOISE, size=(stamps.size, 7))
    times, facts = time_model(stamps[keep] - stamps[0], "auto", q[keep])
    assert facts["timing"] == "stamps" and "timing_test" not in facts, facts
    np.testing.assert_array_equal(times, stamps[keep] - stamps[0])


def test_the_advice_to_take_samples_as_even_follows_the_readings() -> None:
    """An unexplained fit of recordings read at their stamps advised ``--timing uniform`` on
    the stamps' spread alone — also for a polling loop (7–13 ms apart, stamped exactly), whose
    stamps are on no even clock (θ 39 % off with that advice on the UR10 audit's recordings),
    and where the readings chose the stamps. Now only where the readings chose the clock or
    could not tell (or were not asked: ``timing='stamps'`` given)."""
    from dataclasses import dataclass
    from types import SimpleNamespace

    from ikkt.learning.robust.retime import stamps_note

    @dataclass(frozen=True)
    class Unexplained:  # what stamps_note reads of a RobustResult
        explained: bool = False
        verdict: str = "not explained"

    rng = np.random.default_rng(8)
    polling = np.cumsum(rng.uniform(0.007, 0.013, 180))
    uneven = _clock(100.0) + rng.uniform(-0.2, 0.2, size=_clock(100.0).size) / 100.0
    jittered = _clock(200.0) + rng.uniform(-0.4, 0.4, size=_clock(200.0).size) / 200.0
    cases = {  # name: (stamps, readings' times, timing, advised)
        "polling": (polling, polling - polling[0] - 0.4, "auto", False),
        "uneven": (uneven, uneven, "auto", False),
        "at_rest": (jittered, np.full(jittered.size, -1.0), "auto", True),
        "forced": (jittered, _clock(200.0), "stamps", True),
    }
    for name, (stamps, at, timing, advised) in cases.items():
        q = _motion(at) + rng.normal(scale=NOISE, size=(stamps.size, 7))
        _, facts = time_model(stamps - stamps[0], timing, q)
        assert facts["timing"] == "stamps", (name, facts)
        meta = {**facts, "rate_hz": 1.0 / float(np.median(np.diff(stamps)))}
        demo = SimpleNamespace(name=name, metadata={"recording": meta})
        said = stamps_note(Unexplained(), [demo]).verdict  # type: ignore[arg-type]
        assert ("--timing uniform" in said) is advised, (name, facts, said)
