"""Samples the recorder lost: dropped messages in a ROS bag, missed control cycles.

An evenly sampling recorder numbers its samples by ticks; a lost sample leaves its tick empty.
The import fitted its clock line over the sample *indices*, so one 30 ms dropout made the stamps
look 16 ms off that line: the recording was read at its jittered stamps ("stamps timing"), and
robust learning said "no θ explains" (χ²/dof 5.1 on a Kinova reach) and advised
``--timing uniform``, which would have put every sample after the gap 30 ms early. Noise through a
declared filter was whitened as if the samples were consecutive: after a gap its predictor read
the wrong samples (a 2nd-order Butterworth at 20 Hz read at 500 Hz: innovation variance 1.8e4×;
with 2 % of the messages lost θ 322 % off, χ²/dof 1.4e5 in the sensor study's median). Now the
import finds the ticks (:func:`ikkt.demos.recordings._clock.sample_ticks`), and learning
whitens across gaps. Rows of a CSV with empty joint cells are samples not recorded.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.demos.filters import ReadingFilter
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.demos.recordings._clock import sample_ticks, time_model
from ikkt.errors import DemonstrationError
from ikkt.learning.robust.timing import TimedSamples

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_padded_recordings as bench  # noqa: E402
from test_padded_recordings import simulate_workflow  # noqa: E402


def _lossy_clock(K: int, step: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Ticks with 2 % lost one by one and 8 in a row lost, and their stamps on a clock 0.4 %
    slow with ±0.2 steps of jitter."""
    n = np.arange(K)
    keep = rng.uniform(size=K) > 0.02
    keep[300:308] = False
    keep[[0, -1]] = True
    n = n[keep]
    return n, 3.0 + 1.004 * step * n + rng.uniform(-0.2, 0.2, n.size) * step


def test_the_ticks_of_lost_samples_are_found() -> None:
    rng = np.random.default_rng(0)
    step = 0.002
    n, t = _lossy_clock(1000, step, rng)
    np.testing.assert_array_equal(sample_ticks(t, float(np.median(np.diff(t)))), n)
    times, facts = time_model(t)
    assert facts["timing"] == "uniform", facts
    assert facts["lost_samples"] == 999 - (n.size - 1) and facts["gaps"] >= 10
    assert facts["longest_gap_s"] == pytest.approx(8 * 1.004 * step, rel=1e-3)
    assert facts["jitter_s"] <= 0.22 * step  # ±0.2 steps about the fitted line
    assert facts["step_s"] == pytest.approx(1.004 * step, rel=1e-4)
    # the times are the clock's: within the jitter's standard error of the true line
    assert np.max(np.abs(times - (3.0 + 1.004 * step * n))) < 0.02 * step
    # a long gap read with the intervals' median (raised by the losses) came out a tick short
    # in 1 of 10 draws of the sensor study: the step is the short intervals' pooled slope
    for seed in range(40):
        r = np.random.default_rng(seed)
        ticks = np.flatnonzero(r.uniform(size=900) > 0.04)
        ticks = ticks[(ticks < 400) | (ticks > 420)]
        stamps = step * ticks + r.uniform(-0.2, 0.2, ticks.size) * step
        np.testing.assert_array_equal(
            sample_ticks(stamps, float(np.median(np.diff(stamps)))), ticks - ticks[0]
        )
    # without losses: the line over the indices, as before
    t0 = 3.0 + step * np.arange(50) + rng.uniform(-0.2, 0.2, 50) * step
    times, facts = time_model(t0)
    b, a = np.polyfit(np.arange(50.0), t0, 1)
    np.testing.assert_array_equal(times, a + b * np.arange(50.0))
    assert "lost_samples" not in facts
    # stamps closer than half a step have no ticks: read at the stamps
    bursty = np.sort(rng.uniform(0.0, 1.0, 200))
    assert sample_ticks(bursty, float(np.median(np.diff(bursty)))) is None
    assert time_model(bursty)[1]["timing"] == "stamps"


def test_a_recording_with_lost_samples_is_imported_at_its_ticks() -> None:
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    _, X, y = motions[0]
    rec, _ = bench._recording(pb, X, 500.0, True, rng)
    keep = np.ones(rec.K, bool)
    keep[200:215] = False  # 30 ms lost in the motion
    stamps = rec.t + rng.uniform(-0.3e-3, 0.3e-3, rec.K)
    lossy = Recording(stamps[keep], rec.q[keep], rec.joint_names, source="lossy.csv")
    demo = to_demonstration(lossy, pb, y)
    meta = demo.metadata["recording"]
    assert meta["timing"] == "uniform" and meta["lost_samples"] == 15 and meta["gaps"] == 1
    assert meta["jitter_s"] < 0.35e-3 and meta["rate_hz"] == pytest.approx(500.0, rel=1e-3)
    assert any("15 sample(s) missing from the recorder's even clock" in w for w in meta["warnings"])
    # the kept samples sit at the clock's ticks: 2 ms apart, 32 ms across the gap
    dt = np.diff(meta["timed"]["t_s"])
    assert np.allclose(np.sort(np.unique(np.round(dt / 2e-3))), [1.0, 16.0])


def test_a_demonstration_csv_with_missing_rows_is_refused(tmp_path) -> None:
    t = 0.02 * np.r_[np.arange(10), np.arange(12, 20)]
    rows = "\n".join(f"{v:.4f},{0.1 * i:.3f}" for i, v in enumerate(t))
    (tmp_path / "d.csv").write_text("time,j1\n" + rows + "\n")
    with pytest.raises(DemonstrationError, match="2 row.s. of its even grid are missing"):
        ikkt.Demonstration.from_csv(tmp_path / "d.csv")


def _whitening(ts: TimedSamples, joints: int) -> np.ndarray:
    """``(m, joints, m)``: the whitening of :class:`TimedSamples` as a matrix per joint."""
    m = ts.count
    return ts._weighted(np.repeat(np.eye(m)[:, None, :], joints, axis=1))


TICKS = np.r_[np.arange(0, 60), np.arange(80, 140), np.arange(141, 200), np.arange(203, 230)]


def _timed(ticks: np.ndarray, n: int, **kw: object) -> TimedSamples:
    dt = 1 / 500
    return TimedSamples(
        times=dt * (ticks + 1.0), values=np.zeros((ticks.size, n)), onset=0.0, step=0.02, T=20,
        k=2, **kw,
    )  # fmt: skip


def test_ar1_noise_is_whitened_exactly_across_gaps() -> None:
    phi = np.array([0.8, 0.3])
    ts = _timed(TICKS, 2, ar=phi)
    W = _whitening(ts, 2)
    for j in range(2):
        S = phi[j] ** np.abs(np.subtract.outer(TICKS, TICKS))
        np.testing.assert_allclose(W[:, j] @ S @ W[:, j].T, np.eye(TICKS.size), atol=1e-12)
    # taken as consecutive (the samples' own gaps ignored) it was far off
    W = _whitening(replace(ts, times=(np.arange(TICKS.size) + 1) / 500), 2)
    S = phi[0] ** np.abs(np.subtract.outer(TICKS, TICKS))
    assert np.abs(W[:, 0] @ S @ W[:, 0].T - np.eye(TICKS.size)).max() > 1


@pytest.mark.parametrize("spec", ["lowpass:20:rate=500", "butter2:20:rate=500"])
def test_noise_through_a_filter_is_whitened_across_gaps_as_without_them(spec: str) -> None:
    """The whitened noise's covariance with samples lost is as close to the identity as the
    predictor of that order makes it on consecutive samples (exact for the first-order
    low-pass's AR(1) noise); with a white share (``floor``) as well."""
    f = ReadingFilter.parse(spec)
    floor = np.array([0.0, 0.3])
    consecutive = np.arange(TICKS.size)
    devs = []
    for ticks in (TICKS, consecutive):
        W = _whitening(_timed(ticks, 2, ar=np.zeros(2), filter=f, floor=floor), 2)
        rho_f = f.noise_correlation(int(ticks[-1]), 1 / 500)
        dev = 0.0
        for j, share in enumerate(floor):
            rho = (1 - share) * rho_f + share * (np.arange(rho_f.size) == 0)
            S = rho[np.abs(np.subtract.outer(ticks, ticks))]
            C = W[:, j] @ S @ W[:, j].T
            np.testing.assert_allclose(np.diag(C), 1.0, atol=1e-9)
            dev = max(dev, float(np.abs(C - np.eye(ticks.size)).max()))
        devs.append(dev)
    assert devs[0] <= devs[1] + 1e-9, devs
    if spec.startswith("lowpass"):
        assert devs[0] < 1e-7, devs
    # taken as consecutive, the predictor after a gap read the wrong samples
    ts = _timed(TICKS, 2, ar=np.zeros(2), filter=f, floor=floor)
    ts.__dict__["_gaps"] = None  # what the whitening did before it knew the gaps
    W = _whitening(ts, 2)
    rho = f.noise_correlation(int(TICKS[-1]), 1 / 500)
    C = W[:, 0] @ rho[np.abs(np.subtract.outer(TICKS, TICKS))] @ W[:, 0].T
    assert np.abs(C - np.eye(TICKS.size)).max() > 0.3


def _lossy_recordings(rate: float, seed: int, declared: str | None) -> tuple[object, list]:
    """The sensor study's ``butter20+lossy`` readings (``declared``) or ``lossy`` ones."""
    import bench_sensors as sensors

    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    rng = np.random.default_rng(seed)
    name = "butter20+lossy" if declared else "lossy"
    demos = []
    for scene, X, y in motions:
        t, q = sensors.reading(name, pb, X, rate, rng)
        rec = Recording(t - t[0], q, pb.robot.joint_names, source=f"{name}.csv")
        demos.append(to_demonstration(rec, pb, y, name=scene.name, reading_filter=declared))
    return pb, demos


def test_filtered_readings_with_lost_messages_are_explained() -> None:
    """Readings through a 2nd-order Butterworth at 20 Hz (declared) at 500 Hz, 2 % of the
    messages lost and 40 ms in a row, stamps jittered by ±0.4 ms: read at their ticks and
    whitened across the gaps, noise explains the fit and θ is within a few percent (before:
    χ²/dof 1.4e5, θ 322 % off, the sensor study's median)."""
    pb, demos = _lossy_recordings(500.0, 3, "butter2:20")
    assert all(d.metadata["recording"]["timing"] == "uniform" for d in demos)
    assert all(d.metadata["recording"]["lost_samples"] > 10 for d in demos)
    res = ikkt.learn_robust(pb, demos)
    assert res.explained, (res.misfit, res.verdict)
    truth = np.array(list(bench.THETA.values())) / sum(bench.THETA.values())
    est = np.array([res.theta[k] for k in bench.THETA])
    assert np.max(np.abs(est - truth) / truth) < 0.15, est


def test_cli_simulates_lost_samples_and_imports_them_at_their_ticks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ikkt simulate --lose`` (jittered stamps, 5 % of the samples lost), ``ikkt inspect``
    and ``ikkt import``: an even clock, the samples lost counted and named, ``ikkt learn``
    explained; a share the clock could not tell is refused."""
    import json

    from ikkt.cli import main

    opts = ["--rate", "200", "--noise", "1e-4", "--rest", "0.3", "--jitter", "0.8"]
    files, facts = simulate_workflow(tmp_path, *opts, "--lose", "0.05")
    capsys.readouterr()
    assert facts["lost_share"] == 0.05
    lost = {Path(r["file"]).stem: r["lost_samples"] for r in facts["recordings"]}
    assert all(v > 0 for v in lost.values()), lost
    assert main(["inspect", str(files[0])]) == 0
    out = capsys.readouterr().out
    assert "(200 Hz, an even clock)" in out
    assert f"{lost[files[0].stem]} sample(s) missing from the even clock" in out
    argv = ["import", *map(str, files), "--task", str(tmp_path / "task.toml")]
    argv += ["--env", str(tmp_path / "scenes.toml"), "-o", str(tmp_path / "demos"), "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["demonstrations"]
    for r in rows:
        assert r["timing"] == "uniform", r
        assert any(
            f"{lost[Path(r['recording']).stem]} sample(s) missing" in w for w in r["warnings"]
        )
    demos = sorted(map(str, (tmp_path / "demos").glob("*.npz")))
    learn = ["learn", str(tmp_path / "task.toml"), *demos, "-o", str(tmp_path / "m.json")]
    assert main([*learn, "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)["robust"]
    assert rob["explained"] and rob["misfit"] < 1.5, rob["verdict"]
    bad = ["simulate", str(tmp_path / "task.toml"), "--env", str(tmp_path / "scenes.toml")]
    assert main([*bad, "--lose", "0.7", "-o", str(tmp_path / "x")]) == 2
    assert "share of samples lost must be in [0, 0.5]" in capsys.readouterr().err


def test_rows_with_empty_joint_cells_are_samples_not_recorded(tmp_path: Path) -> None:
    """A CSV that joins two topics (as PlotJuggler exports them): rows of the other topic have
    empty joint cells. They are left out with a warning; the joint samples keep their
    times, and a lost one is found on the clock. ``empty_cells="error"`` refuses them; a joint
    empty on every row is an error."""
    from ikkt.demos.recordings import RecordingError, read_csv

    t = 0.01 * np.arange(40)
    lines = ["time,j1,j2,gripper"]
    for i, v in enumerate(t):
        if i != 17:  # one joint sample lost
            lines.append(f"{v:.4f},{np.sin(v):.6f},{np.cos(v):.6f},")
        if i % 10 == 3:  # the gripper's own topic, at its own times
            lines.append(f"{v + 0.004:.4f},,,0.04")
    path = tmp_path / "joined.csv"
    path.write_text("\n".join(lines) + "\n")
    rec = read_csv(path, joints=["j1", "j2"])
    assert rec.K == 39
    assert any(
        "left out 4 of 43 sample(s) with an empty or NaN joint value" in w for w in rec.warnings
    )
    _, facts = time_model(rec.t)
    assert facts["timing"] == "uniform" and facts["lost_samples"] == 1
    with pytest.raises(RecordingError, match=r"line 6, column 'j1' is empty"):
        read_csv(path, joints=["j1", "j2"], empty_cells="error")
    with pytest.raises(RecordingError, match="every sample has a joint that is empty or NaN"):
        read_csv(path, joints=["j1", "gripper"])
    (tmp_path / "never.csv").write_text("time,j1,j2\n0,1,\n0.01,2,\n0.02,3,\n")
    with pytest.raises(RecordingError, match=r"joint\(s\) \['j2'\] are empty or NaN"):
        read_csv(tmp_path / "never.csv")
    with pytest.raises(RecordingError, match="empty_cells must be 'skip' or 'error'"):
        read_csv(path, joints=["j1"], empty_cells="fill")
