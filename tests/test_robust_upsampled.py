"""Robust learning from recordings sparser than the task's grid (imported with interpolation):
the noise level, the misfit verdict and θ's uncertainty are measured at the recorded samples."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from ikkt.cli import main
from ikkt.demos import Demonstration, add_noise
from ikkt.learning import estimate_noise, learn_robust
from ikkt.learning.robust.samples import recorded_samples, sparser_than_grid
from ikkt.learning.robust.timing import TimedSamples
from ikkt.task import load_task

TASK = """\
name = "reach"
scaling = "auto"
[robot]
bundled = "panda"
[horizon]
duration = 2.0
rate = {rate}
order = 2
[start]
x0 = "home"
[env.target]
shape = [3]
default = [0.306891, 0.1, 0.386882]
[[terms]]
name = "transition"
feature = "JointAcceleration"
{extra}
[[terms]]
name = "reach"
feature = "FramePosition"
args = {{ frame = "panda_hand_tcp", target = "target" }}
times = "final"
[[terms]]
feature = "JointLimits"
kind = "ineq"
"""
VELOCITY = '[[terms]]\nname = "velocity"\nfeature = "JointVelocity"\n'
SCENES = """\
[scenes.a]
target = [0.35, 0.1, 0.35]
[scenes.b]
target = [0.33, 0.15, 0.37]
[scenes.c]
target = [0.37, 0.05, 0.33]
"""
SIGMA = 1e-4


def _cli(*argv: str) -> None:
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(list(argv)) == 0


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("upsampled")
    (d / "t.toml").write_text(TASK.format(rate=25, extra=""))
    (d / "full.toml").write_text(TASK.format(rate=25, extra=VELOCITY))
    (d / "t10.toml").write_text(TASK.format(rate=10, extra=""))
    (d / "s.toml").write_text(SCENES)
    return d


def _recorded(folder: Path, name: str, task: str, *extra: str, onto: str = "t.toml") -> Path:
    """Simulate ``task`` at 10 Hz with noise, import onto ``onto``'s grid: the demo folder."""
    rec, out = folder / f"rec_{name}", folder / f"demos_{name}"
    if not out.exists():
        env = ["--env", str(folder / "s.toml")]
        _cli("simulate", str(folder / task), *env, "--noise", str(SIGMA), "--rate", "10",
             *extra, "-o", str(rec))  # fmt: skip
        csvs = [str(p) for p in sorted(rec.glob("*.csv"))]
        _cli("import", *csvs, "--task", str(folder / onto), *env, "--start-tol", "1e-3",
             "-o", str(out))  # fmt: skip
    return out


def _learn(folder: Path, demos: Path, task: str = "t.toml", **opts: float):
    problem = load_task(folder / task).problem()
    loaded = [Demonstration.load(p) for p in sorted(demos.glob("*.npz"))]
    from ikkt.learning import RobustOptions

    return learn_robust(problem, loaded, RobustOptions(**opts)), loaded


def test_upsampled_recordings_are_judged_at_their_recorded_samples(folder: Path) -> None:
    """With the import's timing (``timing="import"``, and for files without the timed
    samples): the samples recovered from the grid values."""
    demos = _recorded(folder, "plain", "t.toml")
    res, loaded = _learn(folder, demos, timing="import")
    # the samples are recovered exactly from the cubic interpolation of the import
    rows = np.loadtxt(folder / "rec_plain" / "a.csv", delimiter=",", skiprows=1)[:, 1:]
    rec = recorded_samples(loaded[0], "import")
    assert rec is not None and rec.count == 20 and rec.rate_hz == 10.0
    # the first sample, within --start-tol of the task's x0, was snapped to it (sensor noise)
    np.testing.assert_allclose(rec.values[0], loaded[0].prefix[-1], atol=1e-9)
    assert np.max(np.abs(rec.values[0] - rows[0])) <= 1e-3
    assert np.max(np.abs(rec.values[1:] - rows[1:])) <= 1e-9
    # the grid's 4th differences see the spline, not the noise; the samples' see the noise
    assert np.all(estimate_noise(loaded, recorded=[None] * 3).sigma < 0.2 * SIGMA)
    ref = res.noise_reference
    assert ref.recorded == 3 and np.all(ref.sigma > 0.5 * SIGMA) and np.all(ref.sigma < 2 * SIGMA)
    assert res.dof == 3 * 20 * 7 - 1
    assert res.explained and 0.6 < res.misfit < 1.6, res.summary()
    assert "noise explains the residual" in res.verdict and "recordings' samples" in res.verdict
    text = res.summary()
    assert "of the recorded samples of 3 demos" in text
    for fit in res.demos:
        assert fit.recorded and fit.samples == 20 and 0.6 < fit.rms_over_sigma < 1.5
        assert f"at its 20 recorded samples = {fit.rms_over_sigma:.2f}× the difference-" in text
    assert "σ̂, " not in text  # the per-demo ratios name the σ they are relative to


def test_upsampled_recordings_with_their_timing_fitted(folder: Path) -> None:
    """By default the same recordings are compared at their samples as the import kept them
    (the start, snapped to the task's x0, among them), with each motion's onset and
    duration fitted: explained, θ within its uncertainty of the truth."""
    demos = _recorded(folder, "plain", "t.toml")
    res, loaded = _learn(folder, demos)
    rows = np.loadtxt(folder / "rec_plain" / "a.csv", delimiter=",", skiprows=1)[:, 1:]
    rec = recorded_samples(loaded[0])
    # all 21: the first sample, snapped to the task's x0, is an observation of the rest there
    assert isinstance(rec, TimedSamples) and rec.count == 21
    np.testing.assert_array_equal(rec.values, rows)
    assert res.dof == 3 * 21 * 7 - 1 - 3 * 2  # θ on the simplex, two timing parameters each
    assert res.explained and 0.6 < res.misfit < 1.6, res.summary()
    ref = res.noise_reference
    assert ref.recorded == 3 and np.all(ref.sigma > 0.5 * SIGMA) and np.all(ref.sigma < 2 * SIGMA)
    for fit in res.demos:
        assert fit.recorded and fit.samples == 21 and abs(fit.onset_s) < 0.01
        assert abs(fit.duration_s - 2.0) < 0.01
    # the truth is θ = (0.5, 0.5); two timing parameters per 20 samples cost precision:
    # std 0.13 against 0.044 with the import's timing taken as exact (measured: 0.126)
    assert abs(res.theta["reach"] - 0.5) < 2 * res.std["reach"]
    grid, _ = _learn(folder, demos, timing="import")
    assert grid.std["reach"] < res.std["reach"] < 4 * grid.std["reach"]


def test_ikkt_learn_json_says_when_the_given_sigma_is_too_large(
    folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """ikkt learn's JSON had the verdict but not RobustResult.sigma_too_large."""
    demos = [str(p) for p in sorted(_recorded(folder, "plain", "t.toml").glob("*.npz"))]
    for sigma, too_large in (("0.1", True), (str(SIGMA), False)):
        argv = ["learn", str(folder / "t.toml"), *demos, "-o", str(folder / "m.json")]
        assert main([*argv, "--sigma", sigma, "--json"]) == 0
        robust = json.loads(capsys.readouterr().out)["robust"]
        assert robust["sigma_too_large"] is too_large
        assert robust["from_forward"] is False  # Newton from the recordings sufficed
        assert robust["verdict"].startswith("the given σ is larger") is too_large


def test_upsampled_recordings_still_flag_a_missing_feature(folder: Path) -> None:
    demos = _recorded(folder, "velocity", "full.toml", "--theta", "transition=1,velocity=1,reach=1")
    lacking, _ = _learn(folder, demos)
    assert not lacking.explained and lacking.misfit > 100.0
    assert "no θ in this feature family explains" in lacking.verdict
    assert "add the missing features" in lacking.verdict
    full, _ = _learn(folder, demos, "full.toml")
    assert full.explained and 0.6 < full.misfit < 1.6
    assert max(abs(v - 1 / 3) for v in full.theta.values()) < 0.05


def test_upsampled_uncertainty_is_that_of_the_recorded_samples(folder: Path) -> None:
    """The same 20 samples per demonstration (the same noise draws) on a 25 Hz and a 50 Hz
    grid give the same standard deviations of θ: the information is the samples'. Independent
    noise at every grid step would count each sample 2.5 or 5 times (std ratio 1/√2)."""
    (folder / "t50.toml").write_text(TASK.format(rate=50, extra=""))
    on25, _ = _learn(folder, _recorded(folder, "plain", "t.toml"))
    on50, _ = _learn(folder, _recorded(folder, "g50", "t50.toml", onto="t50.toml"), "t50.toml")
    assert on50.explained and all(f.recorded and f.samples == 21 for f in on50.demos)
    ratio = on50.std["transition"] / on25.std["transition"]
    assert 0.85 < ratio < 1.18, (on25.std, on50.std)


def _stamped(folder: Path, seed: int = 0) -> list[Demonstration]:
    """The task's optimal motions sampled at irregular times (10 Hz ± 30 ms, stamped exactly)
    with noise, imported onto the 25 Hz grid: timing 'stamps'."""
    from scipy.interpolate import CubicSpline

    from ikkt import optimize
    from ikkt.demos.recordings import Recording, to_demonstration
    from ikkt.task import load_scenes

    task = load_task(folder / "t.toml")
    rng = np.random.default_rng(seed)
    out = []
    for scene in load_scenes(folder / "s.toml"):
        pb, y = task.problem(), task.environment(scene)
        sol = optimize(pb, {"transition": 1.0, "reach": 1.0}, y)
        points = pb.extended(sol.x, sol.prefix)
        spline = CubicSpline((np.arange(points.shape[0]) - pb.order + 1) * pb.tau, points, axis=0)
        t = np.arange(21) * 0.1 + np.r_[0.0, rng.uniform(-0.03, 0.03, 19), 0.0]
        q = spline(t) + SIGMA * rng.standard_normal((21, pb.n))
        rec = Recording(t, q, pb.robot.joint_names, source=f"{scene.name}.csv")
        out.append(to_demonstration(rec, pb, y, name=scene.name, start_tol=1e-3))
    return out


def test_stamped_recordings_record_where_their_samples_lie(folder: Path) -> None:
    loaded = _stamped(folder)
    meta = loaded[0].metadata["recording"]
    assert meta["timing"] == "stamps" and len(meta["sample_steps"]) == 21
    res = learn_robust(load_task(folder / "t.toml").problem(), loaded)
    assert all(f.recorded for f in res.demos)
    assert res.explained and "noise explains" in res.verdict, res.summary()


def test_unrecoverable_upsampled_recordings_say_the_test_does_not_apply(folder: Path) -> None:
    loaded = _stamped(folder)
    for d in loaded:  # an older import of stamped recordings: no sample positions or times
        del d.metadata["recording"]["sample_steps"], d.metadata["recording"]["timed"]
    res = learn_robust(load_task(folder / "t.toml").problem(), loaded)
    assert not any(f.recorded for f in res.demos)
    assert not res.explained
    assert res.verdict.startswith("the χ² test does not apply: 3 demonstration(s) (a, b, c)")
    assert "no evidence of missing features" in res.verdict
    assert "add the missing features" not in res.verdict


def test_noise_added_after_the_import_stays_on_the_grid(folder: Path) -> None:
    loaded = [Demonstration.load(p) for p in sorted(_recorded(folder, "plain", "t.toml").glob("*"))]
    assert recorded_samples(loaded[0]) is not None
    noisy = add_noise(loaded, 1e-4, np.random.default_rng(0))
    assert recorded_samples(noisy[0]) is None  # no longer the import's interpolation
    resampled = loaded[0].resample(40)
    assert recorded_samples(resampled) is None


def test_a_demonstration_resampled_to_more_steps_is_judged_at_its_own_values(
    folder: Path,
) -> None:
    """Demonstration.resample(T) to a larger T interpolates: its noise on the new grid is
    correlated. It records where its values land (sample_steps, 'linear'), as the import does
    for sparser recordings, so robust learning judges the fit there: χ²/dof 1.12 instead of
    24 ("no θ in this feature family explains", or "the test does not apply" for an import)."""
    # the 10 Hz recordings imported onto the 10 Hz grid: its values are the recorded samples
    demos = _recorded(folder, "g10", "t.toml", onto="t10.toml")
    loaded = [Demonstration.load(p) for p in sorted(demos.glob("*.npz"))]
    problem = load_task(folder / "t.toml").problem()
    made = [d.copy(metadata={}) for d in loaded]  # the same, made in Python: no record
    for ds in (loaded, made):
        up = [d.resample(problem.T) for d in ds]
        meta = up[0].metadata["recording"]
        assert meta["method"] == "linear" and meta["sample_steps"] == [2.5 * k for k in range(21)]
        rec = recorded_samples(up[0])
        assert rec is not None and rec.count == 20
        np.testing.assert_allclose(rec.values[1:], ds[0].x, atol=1e-12)
        res = learn_robust(problem, up)
        assert all(f.recorded and f.samples == 20 for f in res.demos)
        assert res.explained and 0.6 < res.misfit < 1.6, res.summary()


def test_an_upsampled_import_resampled_again_says_its_samples_are_unrecovered(
    folder: Path,
) -> None:
    """Interpolated twice (cubic at the import, linear by resample), the recorded samples are
    not recovered; their positions move onto the new grid and still say 'sparser'."""
    d = Demonstration.load(sorted(_recorded(folder, "plain", "t.toml").glob("*.npz"))[0])
    up = d.resample(75)
    steps = np.asarray(d.metadata["recording"]["sample_steps"])
    np.testing.assert_allclose(up.metadata["recording"]["sample_steps"], 1.5 * steps)
    assert up.metadata["recording"]["method"] == d.metadata["recording"]["method"]
    assert recorded_samples(up) is None and sparser_than_grid(up)


def test_a_parameter_inert_at_plain_s_theta_is_kept(tmp_path: Path) -> None:
    """Two noisy reach recordings at 50 Hz (σ = 1e-4, seed 3): plain inverse KKT gives
    θ ≈ (transition 9e-6, reach 1), where reach's sensitivity is 9e-7 of the largest; judged
    there alone, reach was dropped as "NOT identifiable" and the fit ended at transition = 1
    with χ²/dof 5e5. Confirmed at every start, reach stays and noise explains the residual."""
    _cli("init", "--robot", "panda", "-o", str(tmp_path / "t.toml"))  # the starter task
    scenes = "[scenes.a]\ntarget = [0.35, 0.1, 0.35]\n[scenes.b]\ntarget = [0.3, 0.15, 0.4]\n"
    (tmp_path / "s.toml").write_text(scenes)
    env = ["--env", str(tmp_path / "s.toml")]
    _cli("simulate", str(tmp_path / "t.toml"), *env, "--noise", str(SIGMA), "--rate", "50",
         "--seed", "3", "-o", str(tmp_path / "rec"))  # fmt: skip
    csvs = [str(p) for p in sorted((tmp_path / "rec").glob("*.csv"))]
    _cli("import", *csvs, "--task", str(tmp_path / "t.toml"), *env, "-o", str(tmp_path / "d"))
    res, _ = _learn(tmp_path, tmp_path / "d")
    assert res.explained and "reach" not in res.unidentifiable, res.summary()
    assert abs(res.theta["reach"] - 0.5) < 3 * res.std["reach"], res.summary()
