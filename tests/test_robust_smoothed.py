"""The robust fit's restart from smoothed demonstrations (RobustOptions.smoothed_start).

Under large noise the fit from the usual starts can stop in a local minimum of the misfit
(box-slide with 7 candidate features at σ = 1e-2: 6 of 10 draws at χ²/dof 107–1,370, `ikkt bench
robust`); the θ fitted to copies smoothed in time is then a start from which the recordings
reach the noise level. The real effect is measured by the benchmark (docs/robust-learning.md);
here the mechanism and the filter."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import ikkt.learning.robust as rpkg
from ikkt.bench import robust as bench
from ikkt.demos import Demonstration, add_noise
from ikkt.learning import RobustOptions
from ikkt.learning.robust.smooth import NOISE_GAIN, WINDOW, smoothed
from ikkt.problem import MotionProblem


@pytest.fixture(scope="module")
def noisy_box() -> tuple[MotionProblem, list[Demonstration]]:
    pb, demos, _ = bench.hidden_feature_demos(T=20, D=4)
    return pb, add_noise(demos, 1e-4, np.random.default_rng(0))


def _spy(monkeypatch, first_misfit: float, later_misfit: float | None = None) -> list[int]:  # type: ignore[no-untyped-def]
    """Replace the one-fit function by one that makes the first fit unexplained at
    ``first_misfit`` (and the later ones at ``later_misfit``, else as they come); returns the
    list that grows by one per fit."""
    real = rpkg._learn
    seen: list[int] = []

    def spy(problems, demo_list, opt, t0, start=None):  # type: ignore[no-untyped-def]
        seen.append(1)
        res = real(problems, demo_list, opt, t0, start)
        misfit = first_misfit if len(seen) == 1 else later_misfit
        return res if misfit is None else replace(res, explained=False, misfit=misfit)

    monkeypatch.setattr(rpkg, "_learn", spy)
    return seen


def test_the_filter_keeps_cubics_and_the_prefix_and_damps_white_noise(noisy_box) -> None:
    pb, demos = noisy_box
    t = np.arange(pb.T, dtype=float)[:, None]
    cubic = 0.1 + 0.02 * t - 1e-3 * t**2 + 2e-5 * t**3 + np.zeros((1, pb.n))
    pre = np.vstack([0.1 + 0.02 * k - 1e-3 * k**2 + 2e-5 * k**3 + np.zeros(pb.n) for k in (-2, -1)])
    d = demos[0].copy(x=cubic, prefix=pre)
    (out,) = smoothed([d], [pb])  # type: ignore[misc]
    np.testing.assert_allclose(out.x, cubic, rtol=0, atol=1e-12)  # Savitzky–Golay: exact
    np.testing.assert_array_equal(out.prefix, pre)
    rng = np.random.default_rng(1)
    noise = rng.normal(size=(4000, pb.n))  # its own prefix: the problem's is not read
    noisy = Demonstration(noise, prefix=np.zeros((2, pb.n)))
    (sm,) = smoothed([noisy], [pb])  # type: ignore[misc]
    ratio = float(np.std(sm.x[10:-10]) / np.std(noise[10:-10]))
    assert ratio == pytest.approx(NOISE_GAIN, rel=0.05)  # 0.577
    short = Demonstration(np.zeros((WINDOW - 3, pb.n)), prefix=np.zeros((2, pb.n)))
    assert smoothed([short], [pb]) is None


def test_an_unexplained_fit_is_restarted_from_the_smoothed_theta(noisy_box, monkeypatch) -> None:
    """The first fit made unexplained (χ²/dof 500, below restart_misfit_max): the smoothed
    copies are fitted with the reference σ times the filter's gain, the recordings again from
    that θ, and that explained fit is returned, flagged and said in the verdict. Without the
    option: one fit."""
    pb, demos = noisy_box
    calls: list[tuple[list[Demonstration], RobustOptions, object]] = []
    real = rpkg._learn

    def spy(problems, demo_list, opt, t0, start=None):  # type: ignore[no-untyped-def]
        calls.append((demo_list, opt, start))
        res = real(problems, demo_list, opt, t0, start)
        return replace(res, explained=False, misfit=500.0) if len(calls) == 1 else res

    monkeypatch.setattr(rpkg, "_learn", spy)
    res = rpkg.learn_robust(pb, demos, RobustOptions())
    assert len(calls) == 3
    (first_demos, first_opt, _), (sm_demos, sm_opt, _), (again, again_opt, start) = calls
    assert first_opt.smoothed_start and not sm_opt.smoothed_start and not again_opt.smoothed_start
    assert not np.allclose(sm_demos[0].x, demos[0].x) and again[0] is first_demos[0]
    ref = real(pb, demos, RobustOptions(smoothed_start=False), 0.0).noise_reference.sigma
    np.testing.assert_allclose(sm_opt.sigma, ref * NOISE_GAIN)
    assert start is not None and start.sum() == pytest.approx(1.0)
    assert res.smoothed_start and res.misfit < 500.0 and "smoothed in time" in res.verdict
    calls.clear()
    off = rpkg.learn_robust(pb, demos, RobustOptions(smoothed_start=False))
    assert len(calls) == 1 and not off.smoothed_start and off.misfit == 500.0


@pytest.mark.parametrize("again_misfit", [7.0, 3.0])
def test_a_restart_that_noise_does_not_explain_is_dropped(
    noisy_box, monkeypatch, again_misfit: float
) -> None:
    """Worse, or lower but still not explained (a family that misses part of the cost: on
    the PR2 drawer the lower misfit planned the held-out drawers 27 mm off instead of 10 mm):
    the first fit is returned."""
    pb, demos = noisy_box
    seen = _spy(monkeypatch, 5.0, again_misfit)
    res = rpkg.learn_robust(pb, demos, RobustOptions())
    assert len(seen) == 3 and res.misfit == 5.0 and not res.smoothed_start


def test_an_explained_fit_is_not_restarted(noisy_box, monkeypatch) -> None:
    pb, demos = noisy_box
    seen: list[int] = []
    real = rpkg._learn

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(rpkg, "_learn", spy)
    res = rpkg.learn_robust(pb, demos, RobustOptions())
    assert res.explained and len(seen) == 1 and not res.smoothed_start


def test_no_restart_far_above_the_noise_level(noisy_box, monkeypatch) -> None:
    """χ²/dof above restart_misfit_max (a family missing part of the cost: 7e4–2e6 on the
    mismatch experiment and the drawer): one fit, no restart; below it, the restart."""
    pb, demos = noisy_box
    seen = _spy(monkeypatch, 2e4)
    res = rpkg.learn_robust(pb, demos, RobustOptions())
    assert len(seen) == 1 and res.misfit == 2e4 and not res.smoothed_start
    seen.clear()
    res = rpkg.learn_robust(pb, demos, RobustOptions(restart_misfit_max=1e5))
    assert len(seen) == 3 and res.smoothed_start
