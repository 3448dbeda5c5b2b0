"""A recorder's declared filter (:class:`ikkt.demos.filters.ReadingFilter`): the readings are the
filtered motion plus noise, and robust learning reads the fitted motion through the filter.

Undeclared, a 2nd-order Butterworth at 20 Hz on 500 Hz readings (white noise after it) biased θ
by 9–10 % (3.5–3.9 of its standard deviations) while χ²/dof said explained; declared, θ is
0.3–2.5 % off, within 1.5 standard deviations (4 draws).
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.signal import butter, filtfilt, lfilter, lfilter_zi

import ikkt
from ikkt.demos.filters import ReadingFilter, reading_filter
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.errors import InvalidInputError
from ikkt.learning.robust.timing import TimedSamples

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_padded_recordings as bench  # noqa: E402
from test_padded_recordings import simulate_workflow  # noqa: E402


def test_the_text_form_round_trips_and_bad_text_is_named() -> None:
    f = ReadingFilter.parse("butter4:6Hz:zero-phase:rate=100")
    assert (f.kind, f.order, f.cutoff_hz, f.zero_phase, f.rate_hz) == (
        "butterworth", 4, 6.0, True, 100.0,
    )  # fmt: skip
    assert ReadingFilter.parse(f.spec) == f and ReadingFilter.from_dict(f.to_dict()) == f
    assert ReadingFilter.parse("lowpass:20") == ReadingFilter("lowpass", 20.0)
    assert reading_filter("lowpass:20") == ReadingFilter("lowpass", 20.0)
    assert reading_filter(None) is None
    assert "2nd-order Butterworth low-pass at 20 Hz" in ReadingFilter.parse("butter2:20").describe()
    for bad, why in [
        ("", "expected KIND:CUTOFF_HZ"),
        ("kalman:20", "unknown kind 'kalman'"),
        ("lowpass:fast", "'fast' is not a frequency"),
        ("lowpass:-3", "must be positive"),
        ("butter9:20", "order 9"),
        ("lowpass:20:causal", "unknown part 'causal'"),
        ("butter2:60:rate=100", "not below half the rate 100 Hz"),
    ]:
        with pytest.raises(InvalidInputError, match=why):
            ReadingFilter.parse(bad)
    with pytest.raises(InvalidInputError, match="no rate"):
        ReadingFilter.parse("lowpass:20").coefficients()
    with pytest.raises(InvalidInputError, match="not below half the rate"):
        ReadingFilter.parse("butter2:60").at_rate(100.0)
    with pytest.raises(InvalidInputError, match="expected a ReadingFilter"):
        reading_filter(20.0)  # type: ignore[arg-type]


def test_the_filter_is_scipys_at_steady_state() -> None:
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.standard_normal((300, 3)), axis=0)
    lp = ReadingFilter.parse("lowpass:20:rate=500")
    a = np.exp(-2 * np.pi * 20 / 500)
    want = lfilter([1 - a], [1, -a], x, axis=0, zi=a * x[:1])[0]  # at rest on x[0] before
    np.testing.assert_allclose(lp.apply(x), want, rtol=0, atol=1e-12)
    b2, a2 = butter(2, 20, fs=500)
    bw = ReadingFilter.parse("butter2:20:rate=500")
    zi = lfilter_zi(b2, a2)[:, None] * x[:1]
    np.testing.assert_allclose(bw.apply(x), lfilter(b2, a2, x, axis=0, zi=zi)[0], atol=1e-12)
    zp = ReadingFilter.parse("butter4:6:zero-phase:rate=100")
    b4, a4 = butter(4, 6, fs=100)
    np.testing.assert_allclose(zp.apply(x), filtfilt(b4, a4, x, axis=0, padtype=None), atol=1e-10)
    for f in (lp, bw, zp):
        np.testing.assert_allclose(f.apply(np.full((50, 2), 0.7)), 0.7, atol=1e-12)  # rest
        # linear: values and derivatives alike (the Jacobian of the readings is the filter's)
        y = rng.standard_normal(x.shape)
        np.testing.assert_allclose(f.apply(2 * x - y), 2 * f.apply(x) - f.apply(y), atol=1e-9)
        # the transient has died out after settle() samples
        h = f.apply(np.concatenate([np.zeros((1, 1)), np.ones((f.settle() + 1, 1))]))
        assert abs(h[-1, 0] - 1.0) < 1e-8


def _samples(filt: ReadingFilter | None, rate: float = 200.0) -> tuple[TimedSamples, np.ndarray]:
    T, k, n = 20, 2, 2
    t = np.arange(-0.1, 0.6, 1.0 / rate)
    ts = TimedSamples(
        times=t, values=np.zeros((t.size, n)), onset=0.0131, step=0.4 / T, T=T, k=k,
        imported=0.4, filter=filt,
    )  # fmt: skip
    s = np.linspace(0, 1, T)[:, None]
    x = np.hstack([np.sin(2.5 * s), 0.3 - s**2])
    return ts, x


@pytest.mark.parametrize(
    "spec", ["lowpass:30:rate=200", "butter2:25:rate=1000", "butter3:15:zero-phase:rate=200"]
)
def test_timed_samples_read_the_motion_through_the_filter(spec: str) -> None:
    filt = ReadingFilter.parse(spec)
    ts, x = _samples(filt)
    prefix = np.repeat(x[:1] * 0, ts.k, axis=0)
    raw, _ = _samples(None)
    # the motion on the filter's grid (at rest before the first sample), filtered, at the samples
    dt = 1.0 / float(filt.rate_hz or 0)
    grid = ts.times[0] + dt * np.arange(
        -filt.settle(), round((ts.times[-1] - ts.times[0]) / dt) + filt.settle() + 1
    )
    on_grid = TimedSamples(
        times=grid, values=np.zeros((grid.size, 2)), onset=ts.onset, step=ts.step, T=ts.T, k=ts.k
    ).motion(x, prefix)
    want = CubicSpline(grid, filt.apply(on_grid), axis=0)(ts.times)
    np.testing.assert_allclose(ts.motion(x, prefix), want, atol=1e-12)
    assert np.max(np.abs(ts.motion(x, prefix) - raw.motion(x, prefix))) > 1e-3  # it matters
    # the derivatives: with respect to the grid values (apply) and the timing (jacobian)
    eps = 1e-6
    d = np.random.default_rng(1).standard_normal((ts.T, 2))
    fd = (ts.residual(x + eps * d, prefix) - ts.residual(x - eps * d, prefix)) / (2 * eps)
    np.testing.assert_allclose(ts.apply(d[:, :, None])[:, :, 0], fd, atol=1e-7)
    J = ts.jacobian(x, prefix)
    for j in range(2):
        e = np.eye(2)[j] * eps
        fd = (ts.retimed(e).residual(x, prefix) - ts.retimed(-e).residual(x, prefix)) / (2 * eps)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-6 * max(1.0, np.max(np.abs(fd))))


@pytest.fixture(scope="module")
def motions() -> tuple[object, list]:
    with tempfile.TemporaryDirectory() as tmp:
        return bench._motions(Path(tmp))


def _filtered_demos(
    pb, motions, spec: str, declare: bool, seed: int, through: bool = False, rest: bool = True
) -> list:
    """The study's padded recordings at 500 Hz (``rest``: else over the horizon only), the
    motion through ``spec``, then white noise (``through``: the noise first, 3e-4, then the
    filter, run long before on the rest)."""
    rng = np.random.default_rng(seed)
    filt = ReadingFilter.parse(spec).at_rate(500.0)
    demos = []
    for scene, X, y in motions:
        rec, _ = bench._recording(pb, X, 500.0, rest, rng, noise=0.0)
        if through:
            pad = filt.settle()
            q = np.vstack([np.repeat(rec.q[:1], pad, axis=0), rec.q])
            q = filt.apply(q + rng.normal(scale=3e-4, size=q.shape))[pad:]
        else:
            q = filt.apply(rec.q) + rng.normal(scale=1e-4, size=rec.q.shape)
        read = Recording(rec.t, q, rec.joint_names, source=rec.source)
        demos.append(
            to_demonstration(read, pb, y, name=scene.name, reading_filter=spec if declare else None)
        )
    return demos


def test_a_declared_filter_removes_its_bias_from_theta(motions) -> None:
    pb, scenes = motions
    truth = np.array(list(bench.THETA.values())) / sum(bench.THETA.values())
    z = {}
    for declare in (False, True):
        res = ikkt.learn_robust(pb, _filtered_demos(pb, scenes, "butter2:15", declare, 1))
        est = np.array([res.theta[k] for k in bench.THETA])
        std = np.array([res.std[k] for k in bench.THETA])
        z[declare] = float(np.max(np.abs(est - truth) / std))
        assert all((f.reading_filter == "butter2:15:rate=500") == declare for f in res.demos)
        if declare:
            assert res.explained and res.misfit < 1.3, res.verdict
            assert np.max(np.abs(est - truth) / truth) < 0.05, est
            assert abs(res.residual_correlation) < 0.1
    # undeclared 16 % off, 5.4 standard deviations (seeds 0-3: 4.2-5.4); declared 0.2-1.5
    assert z[True] < 2.0 and z[False] > 4.0, z
    # declared but compared on the grid: the verdict says the filter was not modelled
    demos = _filtered_demos(pb, scenes, "butter2:15", True, 1)
    res = ikkt.learn_robust(pb, demos, ikkt.learning.RobustOptions(timing="import"))
    assert "declare a reading filter that was not modelled" in res.verdict


def test_the_noise_predictor_whitens_filtered_noise() -> None:
    from scipy.linalg import solve_toeplitz

    from ikkt.demos.filters import predictor
    from ikkt.learning.robust.timing import _innovations

    lp = ReadingFilter.parse("lowpass:20:rate=500")
    a = np.exp(-2 * np.pi * 20 / 500)
    np.testing.assert_allclose(lp.noise_correlation(4), a ** np.arange(5), atol=1e-12)
    np.testing.assert_allclose(lp.noise_correlation(2, 2 / 500), a ** np.array([0, 2, 4]))
    bw = ReadingFilter.parse("butter2:20:rate=500")
    rho = bw.noise_correlation(8)
    phis, v = predictor(np.stack([rho, a ** np.arange(9)], axis=1), 6)
    np.testing.assert_allclose(phis[5][:, 0], solve_toeplitz(rho[:6], rho[1:7]), rtol=1e-9)
    np.testing.assert_allclose(phis[0][:, 1], [a])
    np.testing.assert_allclose(phis[3][1:, 1], 0, atol=1e-12)
    np.testing.assert_allclose(v[1:, 1], 1 - a * a)  # AR(1): exact from order 1 on
    # white noise through the filter, whitened: unit variance, no correlation left
    rng = np.random.default_rng(0)
    e = bw.apply(rng.standard_normal((40000 + 200, 1)))[200:]
    e /= np.std(e)
    phis, v = predictor(bw.noise_correlation(16)[:, None], 16)
    w = _innovations(e, phis, v)[16:, 0]
    assert abs(np.std(w) - 1) < 0.02 and abs(np.corrcoef(w[1:], w[:-1])[0, 1]) < 0.03


def test_noise_through_a_declared_filter_is_whitened_by_its_model(motions) -> None:
    """A 2nd-order Butterworth at 20 Hz on the readings, noise included (the driver's filter
    after the sensor's noise): the rests' lag-1 is the filter's, the samples are whitened with
    its noise model — χ²/dof ≈ 1, no correlation left, θ within its standard deviations."""
    pb, scenes = motions
    truth = np.array(list(bench.THETA.values())) / sum(bench.THETA.values())
    res = ikkt.learn_robust(pb, _filtered_demos(pb, scenes, "butter2:20", True, 2, through=True))
    assert res.noise.floor is not None and np.all(res.noise.floor < 0.1), res.noise.floor
    assert res.explained and 0.7 < res.misfit < 1.4 and abs(res.residual_correlation) < 0.1
    est = np.array([res.theta[k] for k in bench.THETA])
    std = np.array([res.std[k] for k in bench.THETA])
    assert np.max(np.abs(est - truth) / std) < 3.0, (est, std)
    assert "whitened with its noise model" in res.summary()
    assert "compared as noise through the recorders' declared filter" in res.verdict
    # white noise after the filter: the rests show it white, the noise is compared as white
    res = ikkt.learn_robust(pb, _filtered_demos(pb, scenes, "butter2:20", True, 2))
    assert res.noise.floor is None and "declared filter (" not in res.verdict


def _rest_demo(samples: int, lag1: float, spec: str | None, rate: float) -> ikkt.Demonstration:
    """A demonstration whose metadata holds a leading rest's noise (``rest_noise``)."""
    meta = {
        "rest_noise": {"samples": samples, "sigma": [1e-4, 1e-4], "lag1": [lag1, lag1]},
        "timed": {"t_s": list(np.arange(50) / rate)},
        "reading_filter": None
        if spec is None
        else ReadingFilter.parse(spec).at_rate(rate).to_dict(),
    }
    return ikkt.Demonstration(np.zeros((5, 2)), metadata={"recording": meta})


def test_without_rests_the_differences_say_whether_the_noise_went_through(motions) -> None:
    """Recordings over the horizon, no rest: the readings' 4th differences are white noise's
    (lag-1 −0.8) or the filter's (≈ 0 for a 2nd-order Butterworth at 20 Hz read at 500 Hz)."""
    from ikkt.learning.robust.filtered import _difference_gain

    bw = ReadingFilter.parse("butter2:20:rate=500")
    b, a = butter(2, 20, fs=500)
    h = lfilter(b, a, np.r_[1.0, np.zeros(3000)])
    exact = np.sum(np.diff(np.r_[np.zeros(4), h], 4) ** 2) / (70 * np.sum(h * h))
    assert _difference_gain([(bw, None)], 4) == pytest.approx(exact, rel=1e-6)
    pb, scenes = motions
    res = ikkt.learn_robust(
        pb, _filtered_demos(pb, scenes, "butter2:20", True, 0, through=True, rest=False)
    )
    assert res.noise.floor is not None and res.noise.ar_rests == 0
    assert res.explained and res.misfit < 1.3 and abs(res.residual_correlation) < 0.1
    res = ikkt.learn_robust(pb, _filtered_demos(pb, scenes, "butter2:20", True, 0, rest=False))
    assert res.noise.floor is None and res.explained and res.misfit < 1.3


def test_the_rests_say_whether_the_noise_went_through_the_filter() -> None:
    from ikkt.learning.robust.filtered import filter_floor
    from ikkt.learning.robust.noise import NoiseEstimate, pooled_rests

    noise = NoiseEstimate(np.full(2, 1e-9), np.eye(2) * 1e-18, "differences", True, 100, 4)

    def floor(demos: list) -> np.ndarray | None:
        phi, _, _, n = pooled_rests(demos)
        return filter_floor(demos, phi, n, noise)

    a = np.exp(-2 * np.pi * 20 / 500)  # the low-pass's lag-1 at 500 Hz
    through = [_rest_demo(125, a - 0.02, "lowpass:20", 500.0) for _ in range(3)]
    np.testing.assert_allclose(floor(through), 0.0, atol=1e-9)  # no white noise seen
    assert floor([_rest_demo(125, 0.0, "lowpass:20", 500.0) for _ in range(3)]) is None  # white
    # one rest without a declared filter: no filter model
    assert floor([*through[:2], _rest_demo(125, a, None, 500.0)]) is None
    # at 100 Hz the low-pass's lag-1 0.29 is within the spread of 3 rests of 26: through
    slow = [_rest_demo(26, 0.05, "lowpass:20", 100.0) for _ in range(3)]
    assert np.all(np.isfinite(floor(slow)))
    # differences that see more than the filtered noise's part: white noise beside it, its
    # share of the rests' variance the more, the more the differences see
    phi, _, _, n = pooled_rests(through)
    shares = [
        filter_floor(through, phi, n, replace(noise, sigma=np.full(2, s)))[0]
        for s in (0.8e-4, 0.85e-4, 0.9e-4)
    ]
    assert 0.0 < shares[0] < shares[1] < shares[2] < 0.99, shares


def test_cli_imports_a_declared_filter_and_learn_models_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ikkt simulate --filter`` (readings, motion and noise, through a driver's first-order
    low-pass), ``ikkt import --filter``, ``ikkt learn``: explained, θ close, the filter named."""
    import json

    from ikkt.cli import main

    opts = ["--rate", "500", "--noise", "1e-4", "--rest", "0.5", "--filter", "lowpass:20"]
    files, facts = simulate_workflow(tmp_path, *opts)
    capsys.readouterr()
    assert facts["filter"]["spec"] == "lowpass:20:rate=500"
    argv = ["import", *map(str, files), "--task", str(tmp_path / "task.toml")]
    argv += ["--env", str(tmp_path / "scenes.toml"), "-o", str(tmp_path / "demos")]
    assert main([*argv, "--filter", "lowpass:20", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["demonstrations"]
    assert all(r["reading_filter"]["spec"] == "lowpass:20:rate=500" for r in rows)
    assert main([*argv, "--filter", "lowpass:20"]) == 0
    out = capsys.readouterr().out
    assert "readings filtered by a first-order low-pass at 20 Hz (run at 500 Hz" in out
    assert "filtered readings?" not in out  # the import's guess, not when declared
    plain = [*argv[:-1], str(tmp_path / "undeclared")]
    assert main(plain) == 0  # undeclared: the rest's correlation points to --filter
    assert "filtered readings? if the driver filters its positions, declare it: --filter" in (
        capsys.readouterr().out
    )
    assert main([*argv, "--filter", "butter2:300"]) == 2
    assert "not below half the rate 500 Hz" in capsys.readouterr().err
    with pytest.raises(SystemExit) as usage:  # argparse: a usage error
        main([*argv, "--filter", "kalman"])
    assert usage.value.code == 2 and "expected KIND:CUTOFF_HZ" in capsys.readouterr().err
    demos = sorted(map(str, (tmp_path / "demos").glob("*.npz")))
    assert main(["inspect", demos[0]]) == 0
    assert "readings filtered by a first-order low-pass at 20 Hz" in capsys.readouterr().out
    learn = ["learn", str(tmp_path / "task.toml"), *demos, "-o", str(tmp_path / "m.json")]
    assert main([*learn, "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)["robust"]
    assert rob["explained"] and rob["misfit"] < 1.5, rob["verdict"]
    assert "read through the recorders' declared filters" in rob["verdict"]
    assert all(t["reading_filter"] == "lowpass:20:rate=500" for t in rob["timing"])
    total = sum(bench.THETA.values())
    for k, v in bench.THETA.items():
        assert abs(rob["theta"][k] - v / total) < 0.1 * v / total, (k, rob["theta"])


def test_zero_phase_smoothing_leaves_its_edge_transient_out(motions) -> None:
    """``filtfilt`` starts the smoothed readings on the first reading: a first reading 3e-3
    rad off (a glitch, or noise) leaves a transient the import took for the motion's onset.
    With the zero-phase filter declared, the recording's first and last span are left out."""
    pb, scenes = motions
    scene, X, y = scenes[0]
    rng = np.random.default_rng(5)
    rec, onset = bench._recording(pb, X, 500.0, True, rng, noise=1e-4)
    raw = rec.q.copy()
    raw[0] += 3e-3
    b, a = butter(4, 10, fs=500)
    read = Recording(rec.t, filtfilt(b, a, raw, axis=0), rec.joint_names, source=rec.source)
    plain = to_demonstration(read, pb, y, name=scene.name)
    assert plain.metadata["recording"]["trimmed_start"] < 10  # the transient taken as onset
    demo = to_demonstration(read, pb, y, name=scene.name, reading_filter="butter4:10:zero-phase")
    meta = demo.metadata["recording"]
    edge = meta["edges_left_out"]
    assert edge == 60 and any(
        "left out the first and last 60 samples" in w for w in meta["warnings"]
    )
    # the motion's onset found near the true one (0.5 s of rest before it, 0.12 s left out)
    start = edge + meta["trimmed_start"]
    assert abs(rec.t[start] - onset) < 0.15, (rec.t[start], onset)
