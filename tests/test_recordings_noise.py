"""Noisy recordings → Demonstration: rest trimming and the start x₀ know the sensor noise.

The reference is the Panda reach of tests/recording_data.py (T = 100, τ = 0.02 s), sampled
from its spline at 50 or 200 Hz with σ = 1e-4 rad of encoder noise on every joint, with or
without 0.5 s of rest before and after. Also: starts far from the task's x0, recorded joints
that the robot model locks.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import ikkt
from ikkt.demos.recordings import Recording, read_csv, to_demonstration
from ikkt.experiments.reach import reach_problem
from recording_data import GRIPPER, grid_motion, reach, truth, write_table

SIGMA = 1e-4


def noisy(rate: float, pad: float = 0.0, seed: int = 0, sigma: float = SIGMA) -> Recording:
    """The reference motion sampled at ``rate`` [Hz] from x₀ (time 0) to x_T (2 s), with
    ``pad`` seconds of rest before and after and white noise of ``sigma``."""
    pb = reach()[0]
    t = np.arange(int(round(2 * rate)) + 1) / rate
    X = truth()(t)
    n = int(round(pad * rate))
    q = np.vstack([np.tile(X[0], (n, 1)), X, np.tile(X[-1], (n, 1))])
    q = q + sigma * np.random.default_rng(seed).standard_normal(q.shape)
    return Recording(np.arange(q.shape[0]) / rate, q, pb.robot.joint_names, source="noisy.csv")


def test_noise_sigma_from_high_order_differences() -> None:
    from ikkt.demos.recordings._rest import noise_sigma

    rec = noisy(200)
    sig = noise_sigma(rec.q)
    assert sig.shape == (7,) and np.all(np.abs(sig / SIGMA - 1) < 0.2), sig
    assert np.max(noise_sigma(noisy(200, sigma=0).q)) < 1e-9  # a smooth motion: no noise
    assert np.max(noise_sigma(noisy(20, sigma=0).q)) < 1e-6  # ... also at 20 Hz
    demo = to_demonstration(rec, reach()[0])
    np.testing.assert_allclose(demo.metadata["recording"]["noise_sigma"], sig)


@pytest.mark.parametrize("rate", [50, 200])
def test_a_noisy_recording_spanning_the_horizon_is_not_trimmed(rate: int) -> None:
    """Its smooth start stays below rest_tol for a while; it is motion, not rest (the horizon
    is the recording's duration): nothing is cut and nothing is time-scaled."""
    pb, y, _ = reach()
    for seed in range(5):
        meta = to_demonstration(noisy(rate, seed=seed), pb, y).metadata["recording"]
        assert (meta["trimmed_start"], meta["trimmed_end"]) == (0, 0), (seed, meta["trim"])
        assert meta["time_scale"] == pytest.approx(1, abs=1e-12) and not meta["warnings"]
        assert meta["trim"] == "kept: the recording spans the horizon T·τ = 2 s"
    rec = noisy(rate, pad=0.1)  # 2.2 s: longer than the horizon, trimmed
    meta = to_demonstration(rec, pb, y).metadata["recording"]
    assert meta["trim"].startswith("rest ends where a joint leaves it by more than rest_tol")


@pytest.mark.parametrize("rate", [50, 200])
def test_trimming_backs_off_to_the_noise_band(rate: int) -> None:
    """0.5 s of noisy rest before and after: the start is found within the noise band of the
    rest, not where the motion passes rest_tol; the end exactly (the motion ends moving)."""
    pb, y, _ = reach()
    n = rate // 2
    starts, ends, rules = [], [], []
    for seed in range(10):
        meta = to_demonstration(noisy(rate, 0.5, seed), pb, y).metadata["recording"]
        starts.append(meta["trimmed_start"] - n)  # samples of motion cut at the start
        ends.append(meta["trimmed_end"] - n)  # < 0: rest kept as motion at the end
        rules.append(meta.get("trim"))
    assert ends == [0] * 10, ends  # "while the deviation shrinks" stopped at noise: -1, -2
    assert min(starts) >= 0 and max(starts) <= (1 if rate == 50 else 5), starts
    assert np.mean(starts) <= (0.2 if rate == 50 else 3.5), starts  # it was 5.2 at 200 Hz
    said = re.compile(r"backed off to within 3 σ̂ \(σ̂ ≤ (1(\.\d)?e-4|9\.\de-5)\)$")
    assert all(said.search(str(r)) for r in rules), rules


def test_a_recording_stopped_before_the_motion_ended_warns() -> None:
    """Rest before the motion, none after it, the joints still moving at the last sample (a
    recorder stopped 0.8 s before the 2 s motion ended): the import says so. Before, it only
    time-scaled the motion by 1.67 and suggested --duration keep; robust learning from such a
    Z1 recording among four whole ones lost θ and blamed joint order and encoder counts."""
    pb, y, _ = reach()
    whole = noisy(200, 0.5)
    meta = to_demonstration(whole, pb, y).metadata["recording"]
    assert not any("ends while" in w for w in meta["warnings"]), meta["warnings"]
    keep = whole.t < 1.7  # 0.5 s of rest, then 1.2 s of the motion
    cut = Recording(whole.t[keep], whole.q[keep], whole.joint_names, source="cut.csv")
    meta = to_demonstration(cut, pb, y).metadata["recording"]
    (said,) = [w for w in meta["warnings"] if "ends while" in w]
    assert said.startswith(
        "cut.csv: the recording ends while the robot moves (a joint moved by "
    ), said
    assert re.search(r"after 10\d samples of rest before the motion and none after it", said)
    assert "stopped before the motion ended?" in said, said
    # said once: the duration's note does not repeat it
    assert not any("if the recorder stopped" in w for w in meta["warnings"]), meta["warnings"]


def test_noisy_first_sample_is_the_task_x0() -> None:
    """Within 5 σ̂ of problem.x0 the first sample is sensor noise around it: the start is
    problem.x0 exactly (the prefix holds no noise), and the rule says why."""
    pb, y, _ = reach()
    rec = noisy(200)
    demo = to_demonstration(rec, pb, y)
    meta = demo.metadata["recording"]
    assert meta["start"].startswith("task's x0 (first sample within "), meta["start"]
    assert "of it: sensor noise σ̂ ≈ 1" in meta["start"] and "e-4)" in meta["start"]
    assert meta["x0_offset"] == pytest.approx(np.max(np.abs(rec.q[0] - pb.x0)))
    np.testing.assert_array_equal(demo.prefix, np.tile(pb.x0, (2, 1)))
    assert not meta["warnings"]
    for tol, start in ((0, "first sample is x0"), (1e-3, "task's x0 (first sample within 0.001")):
        d = to_demonstration(rec, pb, y, start_tol=tol)
        assert d.metadata["recording"]["start"].startswith(start)
    ext = to_demonstration(rec, pb, y, prefix="extrapolate")  # from problem.x0, too
    np.testing.assert_allclose(ext.prefix[-1], pb.x0, rtol=0, atol=0)
    trimmed = to_demonstration(noisy(200, 0.5), pb, y).metadata["recording"]
    assert trimmed["start"].startswith("task's x0 (the leading rest's mean of "), trimmed["start"]
    with pytest.raises(ikkt.InvalidInputError, match='start_tol must be a number ≥ 0 or "auto"'):
        to_demonstration(rec, pb, y, start_tol="loose")  # type: ignore[arg-type]


def test_a_rest_off_the_task_x0_by_more_than_its_standard_error_is_its_own_start() -> None:
    """A robot resting 2e-4 rad from its commanded start (a controller's steady-state error)
    with 1e-4 rad of noise: one sample cannot tell, the mean of the first half of the
    0.5 s rest can (≈ 50 samples: its standard error 1.4e-5 rad). Snapping it to the task's
    x0 put that offset into every fitted motion; now the start is the rest's mean. Without
    the offset it is the task's."""
    pb, y, _ = reach()
    rec = noisy(200, 0.5, seed=4)
    on = to_demonstration(rec, pb, y)
    assert on.metadata["recording"]["start"].startswith("task's x0 (the leading rest's mean of ")
    np.testing.assert_array_equal(on.prefix[-1], pb.x0)
    off = Recording(rec.t, rec.q + 2e-4, rec.joint_names, source="off.csv")
    demo = to_demonstration(off, pb, y)
    meta = demo.metadata["recording"]
    assert meta["start"].startswith("x0 is the mean of the leading rest's first "), meta["start"]
    # the rest's mean: within its standard error of the robot's rest, not the task's x0
    assert np.max(np.abs(demo.prefix[-1] - (pb.x0 + 2e-4))) < 5 * SIGMA / np.sqrt(45)
    assert not meta["warnings"]  # 2e-4 is below rest_tol: nothing to warn about


def test_exact_recordings_stay_exact() -> None:
    """Without noise σ̂ ≈ 0: a start 1e-4 from problem.x0 is the recording's own start."""
    pb, y, sol = reach()
    t, X = grid_motion()
    X = X.copy()
    X[:, 0] += 1e-4
    demo = to_demonstration(Recording(t, X, pb.robot.joint_names, source="off.csv"), pb, y)
    meta = demo.metadata["recording"]
    assert meta["start"] == "first sample is x0" and not meta["warnings"]
    np.testing.assert_allclose(demo.prefix, np.tile(X[0], (2, 1)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(demo.x, X[1:], rtol=0, atol=1e-12)


def test_a_start_far_from_the_task_x0_warns() -> None:
    """Radians marked as degrees, swapped columns: the start is 1.08 rad off at one joint."""
    pb, y, _ = reach()
    t, X = grid_motion()
    X = X.copy()
    X[:, 3] += 1.08
    rec = Recording(t, X, pb.robot.joint_names, source="far.csv")
    meta = to_demonstration(rec, pb, y).metadata["recording"]
    assert meta["start"] == "first sample is x0" and meta["x0_offset"] == pytest.approx(1.08)
    (w,) = meta["warnings"]
    assert w == (  # one joint alone: its offset, or its column another joint's
        "far.csv: starts 1.08 rad from the task's x0 at panda_joint4; the other joints start "
        "within 0.001 of it: if the robot started at x0, panda_joint4's readings are offset "
        "(its encoder's zero or calibration: every sample of it is, so subtract the offset "
        "before importing) or its column is another joint's; its prefix is its own start"
    )
    X[:, 3] -= 1.08 - 5e-4  # within rest_tol: a start of its own, not a warning
    near = Recording(t, X, pb.robot.joint_names, source="near.csv")
    assert not to_demonstration(near, pb, y).metadata["recording"]["warnings"]


def test_a_recorded_locked_joint_that_differs_from_its_lock_warns(tmp_path) -> None:
    """The model locks the fingers at 0.01 m; the recording has them at 0.04 m."""
    pb, y = reach_problem(T=100, duration=2.0, robot=ikkt.robots.panda(finger_width=0.02))
    t, X = grid_motion()
    J = list(pb.robot.joint_names)
    for value, warned in ((0.04, True), (0.0105, False)):
        path = write_table(
            tmp_path / "grip.csv", ["time", *J, GRIPPER], [t, *X.T, np.full(t.size, value)]
        )
        rec = read_csv(path, robot=pb.robot)  # reads the locked joint's column too
        assert rec.joint_names == (*J, GRIPPER) and rec.ignored_columns == ()
        meta = to_demonstration(rec, pb, y).metadata["recording"]
        assert meta["ignored_joints"] == [GRIPPER]
        if warned:
            (w,) = meta["warnings"]
            assert w.startswith(
                f"{path}: joint {GRIPPER} is locked at 0.01 in the robot model but recorded at "
                "up to 0.04 (a difference of 0.03)"
            ), w
        else:
            assert not meta["warnings"]
    rec = read_csv(path, robot=pb.robot, degrees=True)  # the locked column is not converted
    assert rec.q[0, -1] == 0.0105


def test_a_locked_gripper_that_moves_in_the_recording_is_said_so(tmp_path) -> None:
    """A gripper that closes during the recording (0 → 0.04 m) is no value to lock it at: the
    warning says that it moves and whether the task's terms use a frame beyond it (a Z1
    pick-and-place whose gripper closed was told to "lock it at the recorded value", though
    its tool frame sits before the gripper joint)."""
    pb, y = reach_problem(T=100, duration=2.0)
    t, X = grid_motion()
    J = list(pb.robot.joint_names)
    closing = np.clip((t - 0.8) / 0.4, 0.0, 1.0) * 0.04
    path = write_table(tmp_path / "grip.csv", ["time", *J, GRIPPER], [t, *X.T, closing])
    (w,) = to_demonstration(read_csv(path, robot=pb.robot), pb, y).metadata["recording"]["warnings"]
    assert w.startswith(f"{path}: joint {GRIPPER} is locked at 0 in the robot model but "), w
    assert "it moves in the recording (between 0 and 0.04:" in w and "lock it at" not in w, w
    assert "no term of the task uses a frame beyond it" in w, w
    finger = reach_problem(T=100, duration=2.0)[0]  # a term on a fingertip
    tip = ikkt.features.FramePosition(finger.robot, "panda_leftfinger")
    finger.add_cost(tip, "final", param="f")
    (w,) = to_demonstration(read_csv(path, robot=pb.robot), finger, y).metadata["recording"][
        "warnings"
    ]
    assert "the task's terms use frames beyond it (panda_leftfinger)" in w, w
    assert "make it a moving joint" in w, w


def test_a_noise_excursion_past_rest_tol_is_not_the_motion_start() -> None:
    """Two samples 1.5e-3 rad off in the rest (past rest_tol = 1e-3), 0.4 s before the
    motion: the motion starts where the recording leaves the rest and stays out, not there
    (filtered readings of 2e-4 rad at 100 Hz strayed so: their motion came out 0.4 s long)."""
    pb, y, _ = reach()
    rec = noisy(200, 0.5, seed=2)
    q = rec.q.copy()
    q[20:22, 2] += 1.5e-3
    clean = to_demonstration(rec, pb, y).metadata["recording"]
    meta = to_demonstration(Recording(rec.t, q, rec.joint_names, source="s.csv"), pb, y)
    got = meta.metadata["recording"]
    assert got["trimmed_start"] == clean["trimmed_start"] > 90, got["trimmed_start"]


def test_the_rest_measures_the_noise_and_its_correlation() -> None:
    """``metadata["recording"]["rest_noise"]``: the first half of the leading rest's spread
    and lag-1 autocorrelation, about 0 for white noise, φ for AR(1) noise, 0 (and σ 0) for a
    joint that reads one value."""
    from scipy.signal import lfilter

    pb, y, _ = reach()
    white = to_demonstration(noisy(200, 0.5, seed=3), pb, y).metadata["recording"]["rest_noise"]
    assert white["samples"] >= 45
    assert np.all(np.abs(np.array(white["sigma"]) / SIGMA - 1) < 0.35), white["sigma"]
    assert abs(np.mean(white["lag1"])) < 0.15 and np.all(np.abs(white["lag1"]) < 0.45), white
    rec = noisy(200, 0.5, seed=3, sigma=0.0)
    rng = np.random.default_rng(3)
    e = lfilter([1.0], [1.0, -0.8], rng.normal(scale=SIGMA, size=rec.q.shape), axis=0)
    q = rec.q + e
    q[:, 6] = rec.q[:, 6]  # one joint exact: at rest it reads one value
    filt = to_demonstration(Recording(rec.t, q, rec.joint_names, source="f.csv"), pb, y)
    got = filt.metadata["recording"]["rest_noise"]
    assert np.mean(got["lag1"][:6]) > 0.5 and min(got["lag1"][:6]) > 0.1, got["lag1"]
    assert got["lag1"][6] == 0.0 and got["sigma"][6] == 0.0
    spanning = to_demonstration(noisy(200), pb, y).metadata["recording"]
    assert spanning["rest_noise"] is None  # nothing trimmed: no rest to read


def test_filtered_noise_does_not_walk_the_start_back_into_the_rest() -> None:
    """Noise through a low-pass (AR(1), φ = 0.9, 2e-4 rad) hides from the 4th differences:
    a band of 3 σ̂ is narrower than the rest's own spread and the walk-back ran deep into the
    rest (the motion 0.1–0.2 s too long); the band is now the rest's spread."""
    from scipy.signal import lfilter

    pb, y, _ = reach()
    n = 100  # 0.5 s of rest at 200 Hz
    for seed in range(3):
        rec = noisy(200, 0.5, seed=seed, sigma=0.0)
        rng = np.random.default_rng(seed)
        e = lfilter(
            [np.sqrt(1 - 0.81)], [1.0, -0.9], rng.normal(scale=2e-4, size=rec.q.shape), axis=0
        )
        read = Recording(rec.t, rec.q + e, rec.joint_names, source="f.csv")
        meta = to_demonstration(read, pb, y).metadata["recording"]
        assert n - 3 <= meta["trimmed_start"] <= n + 8, (seed, meta["trimmed_start"])


def test_a_glitchy_first_sample_or_loud_noise_does_not_start_the_motion() -> None:
    """The motion is where the recording leaves its first samples' median by more than
    rest_tol and 8 σ̂: one first sample 1.5e-3 rad off (a filter's start, a glitch) made every
    sample "moving" from the start; noise of 3e-4 rad past rest_tol = 1e-3 started it inside
    the rest in 1 recording of 16."""
    pb, y, _ = reach()
    n = 100
    for seed in range(4):
        rec = noisy(200, 0.5, seed=seed)
        q = rec.q.copy()
        q[0, 1] += 1.5e-3
        meta = to_demonstration(Recording(rec.t, q, rec.joint_names, source="g.csv"), pb, y)
        assert n - 3 <= meta.metadata["recording"]["trimmed_start"] <= n + 8, seed
        loud = to_demonstration(noisy(200, 0.5, seed=seed, sigma=3e-4), pb, y)
        got = loud.metadata["recording"]
        assert n - 3 <= got["trimmed_start"] <= n + 12, (seed, got["trimmed_start"])
        assert "and 8 σ̂" in got["trim"], got["trim"]
