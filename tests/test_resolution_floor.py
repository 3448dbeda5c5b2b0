"""Noise-free recordings are judged against their resolution, not against noise.

A UR10 audit recorded its optimal motions without noise, degrees printed to 1e-6 and stamps as
float64 nanoseconds since the epoch (256 ns apart): θ came out exact to 4e-7, yet the verdict
said "no θ in this feature family explains" (χ²/dof 2.05 against the difference-estimated σ),
five samples were left out as glitches at 8σ of 1e-8 rad, the verdict advised
``--timing uniform``, and a hidden restart from smoothed copies took 17–28 s while the summary
said 1.17 s. The residual was the stamps' rounding times the motion's speed plus the values'
rounding (:mod:`ikkt.learning.robust.resolution`). The same recordings here on the Panda task
of ``benchmarks/bench_padded_recordings.py`` (stamps float64 seconds since the epoch: 238 ns).
"""

from __future__ import annotations

import logging
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import ikkt
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.evaluation import TermViolation
from ikkt.learning.robust.noise import NoiseEstimate
from ikkt.learning.robust.resolution import AtResolution, lattice_step, stamp_step
from ikkt.learning.robust.verdict import Misfit, misfit_verdict

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_padded_recordings as bench  # noqa: E402

DEG6 = np.pi / 180 * 1e-6  # a reading printed in degrees to 6 decimals [rad]
EPOCH = 1.7e9  # float64 seconds since the epoch: 2.38e-7 s apart


def test_lattice_steps_of_rounded_readings_and_stamps() -> None:
    rng = np.random.default_rng(0)
    q = np.round(np.cumsum(rng.normal(0, 1e-3, 300)) / DEG6) * DEG6 + 0.3
    assert lattice_step(q) == pytest.approx(DEG6, rel=1e-9)
    t = np.cumsum(rng.uniform(0.007, 0.013, 300))
    assert stamp_step((EPOCH + t) - EPOCH) == pytest.approx(2**-22, rel=1e-9)  # 238 ns
    ns = (1_700_000_000_000_000_000 + np.round(t * 1e9)).astype(np.float64)
    assert stamp_step((ns - ns[0]) * 1e-9) == pytest.approx(256e-9, rel=1e-9)
    assert stamp_step(np.round(t, 3)) == pytest.approx(1e-3, rel=1e-9)  # millisecond stamps
    assert lattice_step(t) == 0.0 and lattice_step(rng.normal(size=300)) == 0.0  # continuous
    lost = np.delete(np.arange(300) * 0.002, [7, 50])
    assert stamp_step(lost) == 0.0  # an even clock's ticks, some lost: not a rounding


def _exact_recordings(seed: int = 0) -> tuple[object, list[ikkt.Demonstration]]:
    """The task's optimal motions sampled by a polling loop (7–13 ms apart), without noise:
    readings rounded to 1e-6 degrees, stamps float64 seconds since the epoch."""
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    rng = np.random.default_rng(seed)
    H = pb.T * pb.tau
    demos = []
    for scene, X, y in motions:
        spline = CubicSpline(np.arange(-1, X.shape[0] - 1) * H / pb.T, X, axis=0)
        t = np.cumsum(rng.uniform(0.007, 0.013, 200))
        t = t[t < H + 0.6]
        q = np.round(spline(np.clip(t - 0.3 - rng.uniform(0, 0.01), 0.0, H)) / DEG6) * DEG6
        stamps = (EPOCH + t) - EPOCH
        rec = Recording(stamps - stamps[0], q, pb.robot.joint_names, source=f"{scene.name}.csv")
        demos.append(to_demonstration(rec, pb, y, name=scene.name))
    return pb, demos


def test_noise_free_recordings_are_exact_to_their_resolution(monkeypatch) -> None:
    """Before: not explained (χ²/dof 8.3), three samples left out as glitches, the advice to
    re-import with ``--timing uniform``, and a restart from smoothed copies."""
    from ikkt.learning import robust

    pb, demos = _exact_recordings()

    def no_restart(*args, **kwargs):  # pragma: no cover - fails the test when reached
        raise AssertionError("restarted from smoothed copies although explained")

    monkeypatch.setattr(robust, "_from_smoothed", no_restart)
    res = ikkt.learn_robust(pb, demos)
    assert res.misfit > 2.0  # against the difference-estimated σ alone
    assert res.explained and res.resolution_misfit is not None
    assert res.resolution_misfit <= 1.5, res.resolution_misfit
    assert res.verdict.startswith("exact to the recordings' resolution"), res.verdict
    assert "steps of 1.75e-08 rad" in res.verdict and "steps of 2.38e-07 s" in res.verdict
    assert "--timing uniform" not in res.verdict and "glitch" not in res.verdict
    assert all(not f.dropped for f in res.demos)
    assert res.restart_misfit is None and res.restart_seconds == 0.0
    truth = np.array(list(bench.THETA.values())) / sum(bench.THETA.values())
    est = np.array([res.theta[k] for k in bench.THETA])
    assert np.max(np.abs(est / truth - 1)) < 1e-4
    assert "restart" not in res.summary().splitlines()[0]


def test_a_restart_that_fails_is_timed_and_named(monkeypatch) -> None:
    """The restart from smoothed copies counts in ``seconds`` and the summary names it (it
    was hidden: 1.17 s printed of a 19–32 s learning)."""
    from ikkt.errors import LearningError
    from ikkt.learning import robust

    pb, demos = _exact_recordings()
    learn, calls = robust._learn, []

    def first_fit_only(*args, **kwargs):  # the restart's fits fail
        calls.append(True)
        if len(calls) > 1:
            raise LearningError("no KKT point near the smoothed copies")
        return learn(*args, **kwargs)

    monkeypatch.setattr(robust, "_learn", first_fit_only)
    opt = ikkt.RobustOptions(misfit_threshold=0.5)  # not explained: the restart runs
    res = ikkt.learn_robust(pb, demos, opt)
    assert len(calls) == 2 and not res.explained
    assert res.restart_misfit is not None and np.isnan(res.restart_misfit)
    assert 0.0 < res.restart_seconds <= res.seconds
    assert "the restart from smoothed copies, which failed" in res.summary().splitlines()[0]
    assert res.model().provenance["restart_seconds"] == res.restart_seconds


def _misfit(misfit: float, resolution: AtResolution | None = None) -> Misfit:
    ref = NoiseEstimate(np.full(2, 1e-4), np.eye(2) * 1e-8, "differences", True, 99, 4, 5)
    explained = misfit <= 2.0 or (resolution is not None and resolution.misfit <= 2.0)
    return Misfit(
        misfit, 500, explained, False, ref, np.full(2, 1e-4), (), 5, 0.0, 1000, 0, resolution
    )


def test_a_misfit_of_thousands_of_noise_levels_names_the_import_first() -> None:
    """Two wrist joints swapped in the joint map: χ²/dof 1.95e6. The verdict named filters,
    encoders and ``--timing uniform``, never the joint order or units."""
    text, _ = misfit_verdict(_misfit(1.95e6))
    assert "1396.4× the difference-estimated noise level" in text
    assert "joint order and the units (ikkt import --joint-map, --degrees" in text
    near, _ = misfit_verdict(_misfit(50.0))
    assert "--joint-map" not in near and near.endswith(
        "add the missing features or check the recordings"
    )


def test_the_verdict_at_the_resolution_names_it() -> None:
    res = AtResolution(0.8, 2.56e-7, DEG6, 1e-10)
    text, _ = misfit_verdict(_misfit(2.05, res))
    assert text.startswith("exact to the recordings' resolution: the residual, 1.43×"), text
    assert "χ²/dof 0.80 against it" in text and "steps of 2.56e-07 s" in text
    assert "no θ" not in text


def test_the_constraint_warning_names_the_task_files_learn_table(caplog) -> None:
    """``ikkt learn`` users set these options only in the task file's ``[learn]`` table: said
    inside :func:`options_in_task_file` (the commands that learn from a task file), not to
    Python code or ``ikkt reproduce``, which have no task file (they were told it too)."""
    from ikkt.learning.kkt import constraint_violations
    from ikkt.learning.options import options_in_task_file

    over = [TermViolation("obstacle", "ineq", 0.0284, 41, 0, 1)]
    opt = ikkt.LearnOptions(constraint_violations="report")
    with caplog.at_level(logging.WARNING), options_in_task_file():
        constraint_violations("run_a", over, opt)
    text = caplog.records[-1].getMessage()
    assert "term 'obstacle' (ineq) by 0.0284 at t=41" in text
    assert "keys of the task file's [learn] table: constraint_tol = 0.05" in text
    with pytest.raises(ikkt.errors.DemonstrationError, match=r"task file's \[learn\] table"):
        with options_in_task_file():
            constraint_violations("run_a", over, ikkt.LearnOptions())
    with caplog.at_level(logging.WARNING):
        constraint_violations("run_b", over, opt)
    text = caplog.records[-1].getMessage()
    assert "run_b" in text and text.endswith("(learning anyway: constraint_violations='report')")
    with pytest.raises(ikkt.errors.DemonstrationError) as exc:
        constraint_violations("run_a", over, ikkt.LearnOptions())
    assert "task file" not in str(exc.value)
    assert str(exc.value).endswith("set LearnOptions(constraint_violations='report')")
