"""The timed samples of a recording (:mod:`ikkt.learning.robust.timing`): the motion at the
samples, its derivative with respect to the timing, the projection and the timing's step."""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.demos.sampling import grid_digest
from ikkt.learning.robust.samples import recorded_samples
from ikkt.learning.robust.timing import TimedSamples, timed_samples

T, K, N = 12, 2, 3
MOVE = np.array([0.5, -0.3, 0.2, -0.4, 0.1, 0.3, -0.2])


def _grid(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth grid trajectory ``x_1..x_T`` leaving ``x₀`` at rest, and its prefix."""
    rng = np.random.default_rng(seed)
    s = np.arange(1, T + 1) / T
    shape = 3 * s**2 - 2 * s**3  # rest at both ends
    x0 = rng.normal(size=N)
    x = x0 + np.outer(shape, rng.normal(size=N))
    return x, np.tile(x0, (K, 1))


def _samples(onset: float, step: float, rate: float = 97.0, fitted: bool = True) -> TimedSamples:
    times = np.arange(-0.05, T * 0.04 + 0.08, 1.0 / rate)
    return TimedSamples(times, np.zeros((times.size, N)), onset, step, T, K, fitted)


def test_samples_on_the_grid_read_its_values() -> None:
    x, pre = _grid()
    times = np.arange(0, T + 3) * 0.04  # steps 0..T and two after the end
    ts = timed_samples(times, np.zeros((times.size, N)), T, K, T * 0.04)
    assert ts.count == T + 2  # x₀'s sample (time 0) is not compared
    assert ts.duration == pytest.approx(T * 0.04)
    got = ts.motion(x, pre)
    np.testing.assert_allclose(got[:T], x, atol=1e-12)
    np.testing.assert_allclose(got[T:], np.tile(x[-1], (2, 1)), atol=1e-12)  # rest after


def test_before_the_onset_the_motion_is_at_rest() -> None:
    x, pre = _grid()
    ts = _samples(onset=0.013, step=0.04)
    before = ts.positions <= 0
    assert np.any(before)
    np.testing.assert_allclose(ts.motion(x, pre)[before], np.tile(pre[-1], (before.sum(), 1)))


@pytest.mark.parametrize("fitted", [True, False])
def test_timing_jacobian_matches_finite_differences(fitted: bool) -> None:
    x, pre = _grid(1)
    ts = _samples(onset=0.0071, step=0.0413, fitted=fitted)
    ts = TimedSamples(ts.times, np.random.default_rng(2).normal(size=(ts.count, N)), *(
        ts.onset, ts.step, T, K, fitted))  # fmt: skip
    J = ts.jacobian(x, pre)
    assert J.shape == (ts.count, N, 2 if fitted else 1)
    eps = 1e-6
    for j in range(J.shape[2]):
        d = np.zeros(2)
        d[j] = eps
        up, down = ts.retimed(d).residual(x, pre), ts.retimed(-d).residual(x, pre)
        np.testing.assert_allclose((up - down) / (2 * eps), J[:, :, j], atol=1e-6)
    assert np.max(np.abs(J)) > 1e-2  # the samples inside the motion move with the timing


def test_projection_removes_the_timing_directions() -> None:
    x, pre = _grid(3)
    ts = _samples(onset=0.004, step=0.04)
    W = np.diag([2.0, 0.5, 1.0])
    G = np.einsum("ij,mjq->miq", W, ts.jacobian(x, pre)).reshape(-1, 2)
    A = np.random.default_rng(4).normal(size=(ts.count * N, 3))
    P = ts.project(A, x, pre, W)
    np.testing.assert_allclose(G.T @ P, 0.0, atol=1e-9)
    np.testing.assert_allclose(ts.project(P, x, pre, W), P, atol=1e-12)


def test_the_timing_step_finds_onset_and_duration() -> None:
    x, pre = _grid(5)
    true = _samples(onset=0.0123, step=0.0417)
    rec = TimedSamples(true.times, true.motion(x, pre), 0.0, 0.04, T, K)  # exact samples
    W = np.eye(N) / 1e-4
    for _ in range(8):
        change, rec = rec.step_to(x, pre, W)
    assert abs(rec.onset - true.onset) < 1e-9 and abs(rec.step - true.step) < 1e-10
    assert change < 1e-3  # in the timing's standard deviations
    assert not rec.at_bound


def test_the_timing_stays_within_its_bound() -> None:
    times = np.arange(0, 0.6, 0.01)
    ts = timed_samples(times, np.zeros((times.size, N)), T, K, T * 0.04)
    assert ts.bound == pytest.approx(3 * 0.01 + 0.04)  # 3 samples and a grid step
    far = ts.retimed(np.array([50.0, 0.0]))  # 2 s later: clipped
    assert far.onset == pytest.approx(ts.bound) and far.at_bound
    assert far.onset + far.duration <= ts.imported + ts.bound + 1e-12
    long = ts.retimed(np.array([0.0, 0.5]))  # 65 % longer: clipped at the end's bound
    assert long.duration == pytest.approx(ts.imported + ts.bound) and long.at_bound
    assert not ts.retimed(np.array([0.1, 0.01])).at_bound


def test_the_import_keeps_the_samples_of_a_trimmed_recording() -> None:
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=20, tau=0.04)
    t = np.arange(0, 1.6, 0.01)
    s = np.clip((t - 0.4) / 0.8, 0, 1)
    q = pb.x0 + np.outer(3 * s**2 - 2 * s**3, MOVE)
    q = q + np.random.default_rng(0).normal(scale=1e-4, size=q.shape)
    rec = Recording(t=t, q=q, joint_names=robot.joint_names, source="rec.csv")
    d = to_demonstration(rec, pb)
    meta = d.metadata["recording"]
    timed = meta["timed"]
    assert meta["trimmed_start"] > 0 and meta["trimmed_end"] > 0
    s0, e0 = meta["trimmed_start"], len(t) - 1 - meta["trimmed_end"]
    # x₀ snapped to the task's: a lead of rest before it and a tail after the end, 10 % each
    assert meta["start"].startswith("task's x0") and timed["x0_is_sample"] is False
    extra = max(2, int(np.ceil(0.1 * (e0 - s0))))
    assert len(timed["t_s"]) == (e0 - s0 + 1) + 2 * extra
    assert timed["t_s"][extra] == 0.0 and timed["t_s"][0] == pytest.approx(-extra * 0.01)
    np.testing.assert_allclose(timed["q"], q[s0 - extra : e0 + 1 + extra])
    assert timed["duration_s"] == pytest.approx(meta["motion_duration_s"])
    assert timed["grid_digest"] == grid_digest(d.x)
    ts = recorded_samples(d)
    assert isinstance(ts, TimedSamples) and ts.count == len(timed["t_s"])  # all compared
    # a start that is not the task's: x₀ is the mean of the first half of the leading rest
    # (its noise σ/√N, far from a slow start), and the lead is kept as well
    own = to_demonstration(rec, pb, start_tol=0.0)
    head = (s0 + 2) // 2
    assert own.metadata["recording"]["start"].startswith("x0 is the mean of the leading rest")
    np.testing.assert_allclose(own.prefix[-1], q[:head].mean(axis=0), atol=1e-12)
    assert own.metadata["recording"]["timed"]["x0_is_sample"] is False
    # no leading rest to average (nothing trimmed): the first sample is x₀, not compared
    first = to_demonstration(rec, pb, start_tol=0.0, trim_rest=False)
    mine = first.metadata["recording"]["timed"]
    assert mine["x0_is_sample"] is True and mine["t_s"][0] == 0.0
    assert recorded_samples(first).count == len(mine["t_s"]) - 1  # type: ignore[union-attr]
    assert ts.step == pytest.approx(meta["motion_duration_s"] / 20)
    assert recorded_samples(d, "import") is None
    assert recorded_samples(d, "onset").duration_fitted is False  # type: ignore[union-attr]
    # values changed after the import (noise, smoothing, edits): compared on the grid
    assert not isinstance(recorded_samples(d.copy(x=d.x + 1e-6)), TimedSamples)


def test_timed_samples_survive_a_file(tmp_path) -> None:
    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=20, tau=0.04)
    t = np.arange(0, 1.6, 0.01)
    s = np.clip((t - 0.4) / 0.8, 0, 1)
    q = pb.x0 + np.outer(3 * s**2 - 2 * s**3, MOVE)
    d = to_demonstration(Recording(t=t, q=q, joint_names=robot.joint_names, source="r"), pb)
    back = ikkt.Demonstration.load(d.save(tmp_path / "d.npz"))
    a, b = recorded_samples(d), recorded_samples(back)
    assert isinstance(a, TimedSamples) and isinstance(b, TimedSamples)
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.values, b.values)


def test_timing_option_is_checked() -> None:
    with pytest.raises(ikkt.InvalidInputError, match="RobustOptions.timing"):
        ikkt.RobustOptions(timing="guess")


def test_glitches_leave_the_samples_and_are_recorded() -> None:
    ts = _samples(onset=0.0, step=0.04)
    z = np.zeros((ts.count, N))
    bad = np.zeros(ts.count, dtype=bool)
    bad[[3, 7]] = True
    z[3, 1], z[7, 2] = 40.0, -90.0
    out = ts.without(bad, z)
    assert out.count == ts.count - 2 and not np.isin(ts.times[[3, 7]], out.times).any()
    assert out.dropped == ((float(ts.times[3]), 1, 40.0), (float(ts.times[7]), 2, 90.0))
    again = out.without(np.eye(out.count, dtype=bool)[0], np.full((out.count, N), 9.0))
    assert len(again.dropped) == 3  # accumulated


def test_a_halved_timing_step_lies_between() -> None:
    import sys

    import ikkt.learning.robust  # noqa: F401

    toward = sys.modules["ikkt.learning.robust.retime"]._toward
    a = _samples(onset=0.0, step=0.04)
    b = a.retimed(np.array([0.8, 0.04]))
    half = toward(a, b, 0.5)
    assert half.onset == pytest.approx(0.5 * b.onset)
    assert half.step == pytest.approx(np.sqrt(a.step * b.step))
    assert toward(a, b, 1.0) is b


def test_run_weights_count_a_repeated_reading_once() -> None:
    from ikkt.learning.robust.timing import run_weights

    v = np.array([[1.0, 5.0], [1.0, 6.0], [1.0, 6.0], [2.0, 7.0], [3.0, 7.0], [3.0, 8.0]])
    w = run_weights(v, np.array([True, True]))
    np.testing.assert_allclose(w[:, 0], 1 / np.sqrt([3, 3, 3, 1, 2, 2]))
    np.testing.assert_allclose(w[:, 1], 1 / np.sqrt([1, 2, 2, 2, 2, 1]))
    assert np.allclose((w**2).sum(axis=0), [3, 4])  # one per run
    np.testing.assert_array_equal(run_weights(v, np.array([False, True]))[:, 0], 1.0)


def test_weighted_samples_weight_residual_derivatives_and_count() -> None:
    """With weights the residual, its derivative in the trajectory (``apply``) and in the
    timing (``jacobian``) are the unweighted ones times the weights (the timing's against
    finite differences), and the independent values are Σ w²; glitches take their weights."""
    x, pre = _grid(3)
    base = _samples(onset=0.0071, step=0.0413)
    vals = np.round(np.random.default_rng(4).normal(size=(base.count, N)), 0)  # repeats
    ts = TimedSamples(base.times, vals, base.onset, base.step, T, K)
    wts = ts.with_run_weights(np.array([True, False, True]))
    assert wts.weights is not None and np.any(wts.weights < 1)
    w = wts.weights
    np.testing.assert_allclose(wts.residual(x, pre), w * ts.residual(x, pre))
    d = np.random.default_rng(5).normal(size=(T, N, 2))
    np.testing.assert_allclose(wts.apply(d), w[:, :, None] * ts.apply(d))
    J = wts.jacobian(x, pre)
    np.testing.assert_allclose(J, w[:, :, None] * ts.jacobian(x, pre))
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-6
        fd = (wts.retimed(e).residual(x, pre) - wts.retimed(-e).residual(x, pre)) / 2e-6
        np.testing.assert_allclose(fd, J[:, :, j], atol=1e-6)
    assert wts.compared == ts.compared == ts.count * N
    assert wts.independent == round(float(np.sum(w**2))) < ts.independent == ts.compared
    assert ts.with_run_weights(np.zeros(N, dtype=bool)) is ts
    bad = np.zeros(ts.count, dtype=bool)
    bad[2] = True
    out = wts.without(bad, np.zeros((ts.count, N)))
    assert out.weights is not None
    np.testing.assert_array_equal(out.weights, np.delete(w, 2, axis=0))


def test_prewhitened_samples_filter_residual_and_derivatives_alike() -> None:
    """With ``ar`` = φ per joint the residual after its first sample is the AR(1)
    innovation ``(r_i − φ r_{i−1})/√(1 − φ²)``; ``apply`` and ``jacobian`` are filtered the
    same way (the timing's against finite differences)."""
    x, pre = _grid(6)
    base = _samples(onset=0.0053, step=0.0407)
    vals = np.random.default_rng(7).normal(size=(base.count, N))
    ts = TimedSamples(base.times, vals, base.onset, base.step, T, K)
    phi = np.array([0.8, 0.0, 0.5])
    ar = ts.with_ar(phi)
    r = ts.residual(x, pre)
    want = r.copy()
    want[1:] = (r[1:] - phi * r[:-1]) / np.sqrt(1 - phi**2)
    np.testing.assert_allclose(ar.residual(x, pre), want, rtol=1e-12, atol=1e-15)
    d = np.random.default_rng(8).normal(size=(T, N, 2))
    a = ts.apply(d)
    np.testing.assert_allclose(
        ar.apply(d)[1:], (a[1:] - phi[None, :, None] * a[:-1]) / np.sqrt(1 - phi**2)[None, :, None]
    )
    J = ar.jacobian(x, pre)
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-6
        fd = (ar.retimed(e).residual(x, pre) - ar.retimed(-e).residual(x, pre)) / 2e-6
        np.testing.assert_allclose(fd, J[:, :, j], atol=1e-6)
    assert ts.with_ar(np.zeros(N)).ar is None and ts.with_ar(None).ar is None
