"""Demonstrations a lab really has, spoiled the ways real ones are: what the learner and the
import say about them must be true and name the right cause.

* one recorded demonstration: the noise line says "1 demo", not "1 demos";
* recordings so noisy that no parameter is 2 standard deviations from 0: the summary says that
  θ is not determined, not that every term is "θ ≈ 0" (θ sums to 1);
* an encoder offset on one joint: the import's far-start warning names that joint's offset,
  not only the joint order and units (a swap moves two joints, units every joint);
* a fit that noise does not explain is restarted from smoothed copies of the demonstrations:
  the copies' constraint violations are not warned about under the recordings' names.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.cli import main
from ikkt.demos import Demonstration
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.features import FramePosition, JointAcceleration, JointLimits
from ikkt.learning import RobustOptions, learn_robust
from reach_cases import GOALS, HAND, optimal_demos, reach_problem
from recording_data import grid_motion, reach

SIGMA = 1e-4


@pytest.fixture(scope="module")
def one_recorded() -> ikkt.learning.RobustResult:
    """Robust learning from one noisy recording imported at its samples."""
    pb, y, _ = reach()
    t, X = grid_motion()
    rng = np.random.default_rng(3)
    noisy = X + rng.normal(0.0, SIGMA, X.shape)
    noisy[0] = X[0]
    rec = Recording(t, noisy, pb.robot.joint_names, source="one.csv")
    return learn_robust(pb, [to_demonstration(rec, pb, y)])


def test_one_recorded_demonstration_is_one_demo(one_recorded) -> None:
    text = one_recorded.summary()
    assert "recorded samples of 1 demo)" in text, text  # was "of 1 demos"
    assert "1 demos" not in text


def test_every_parameter_unsupported_says_theta_is_not_determined(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """θ sums to 1, so "θ ≈ 0 within noise" for every parameter at once is false: what the
    data say is that none is determined (σ = 1e-2 rad on the tutorial's wipe: all five
    parameters ±0.11–0.95)."""
    pb = reach_problem(T=20)
    rng = np.random.default_rng(1)
    demos = [
        Demonstration(d.x + rng.normal(0.0, SIGMA, d.x.shape), d.y, prefix=d.prefix, name=d.name)
        for d in optimal_demos(pb)
    ]
    res = learn_robust(pb, demos)
    assert len(res.fitted) > 1
    lost = replace(res, unsupported=list(res.fitted))
    text = lost.summary()
    assert "θ ≈ 0 within noise" not in text, text
    assert "θ is not determined by these data: no parameter is above 2 of its standard" in text
    assert "no sign that a term is irrelevant" in text
    assert res.explained and "noise explains the fit, and swamps what the demonstrations" in text
    # not explained (hand-edited waypoints, a 40 ms lag between joints: θ went to one vertex,
    # std ∞): no advice to record with less noise, and no "two weighting one feature"
    stuck = replace(lost, explained=False, std=dict.fromkeys(res.std, np.inf))
    text = stuck.summary()
    assert "noise does not explain the fit either (the verdict): no θ of this family" in text
    assert "less noise" not in text and "two weighting one feature" not in text, text
    assert "(NOT identifiable at this θ, where a fit that noise does not explain stopped" in text
    # the model file says it too: ikkt inspect printed θ alone, without its uncertainty
    path = tmp_path / "m.json"
    lost.model("reach").save(path)
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    std = res.std[res.fitted[0]]
    assert (
        f"θ {res.fitted[0]:<16} = {res.theta[res.fitted[0]]:.6g} ± {std:.2g}  (not supported" in out
    )
    assert "θ is not determined by these data: no parameter is clear of its standard" in out, out
    # some unsupported, the others determined: those are named as before
    some = replace(res, unsupported=[res.fitted[0]])
    assert f"unsupported (θ ≈ 0 within noise): {res.fitted[0]}" in some.summary()


def test_an_offset_on_one_joint_is_named_as_its_offset() -> None:
    """A constant 0.01 rad on one joint (an encoder's zero): the start is off at that joint
    alone. The warning said "check the joint order/units", which cannot move one joint by
    0.01 rad."""
    pb, y, _ = reach()
    t, X = grid_motion()
    X = X.copy()
    X[:, 2] += 0.01
    meta = to_demonstration(Recording(t, X, pb.robot.joint_names, source="off.csv"), pb, y)
    (w,) = meta.metadata["recording"]["warnings"]
    joint = pb.robot.joint_names[2]
    assert w.startswith(f"off.csv: starts 0.01 rad from the task's x0 at {joint}; the other "), w
    assert f"{joint}'s readings are offset (its encoder's zero or calibration" in w, w
    assert "check the joint order/units" not in w
    # two joints off (swapped columns): the joint order and units, as before
    X[:, 3] += 0.02
    meta = to_demonstration(Recording(t, X, pb.robot.joint_names, source="two.csv"), pb, y)
    (w,) = meta.metadata["recording"]["warnings"]
    assert "check the joint order/units" in w and "offset" not in w, w


def test_smoothed_copies_are_not_warned_about(caplog: pytest.LogCaptureFixture) -> None:
    """An offset on one joint of demonstrations that must reach their goal exactly: each
    violates the goal by millimetres and the fit is not explained, so it is restarted from
    smoothed copies, whose violations (other sizes, under the same names) were warned about
    again as if they were the user's demonstrations."""
    pb = reach_problem(T=20)
    pb.add_eq(FramePosition(pb.robot, HAND, target="goal"), pb.T, name="at_goal")
    exact = optimal_demos(pb, dict(GOALS, d=(0.5, 0.0, 0.35)))
    rng = np.random.default_rng(0)
    demos = []
    for d in exact:
        x = d.x + rng.normal(0.0, SIGMA, d.x.shape)
        x[:, 1] += 0.01
        demos.append(Demonstration(x, d.y, prefix=d.prefix, name=d.name))
    with caplog.at_level(logging.WARNING, logger="ikkt"):
        res = learn_robust(pb, demos, RobustOptions())
    assert not res.explained and res.restart_misfit is not None, res.summary()
    said = [r.getMessage() for r in caplog.records if "violates the problem's" in r.getMessage()]
    for d in demos:
        mine = [m for m in said if f"demonstration {d.name!r}" in m]
        assert len(mine) <= 1, mine
    assert said, "the demonstrations themselves violate the goal: that is said"
    # the misfit sits at the offset joint: the verdict names it and its readings
    joint = pb.robot.joint_names[1]
    said = f"the residual sits at one joint: {joint} (residual-implied σ"
    assert said in res.verdict, res.verdict
    assert "an offset (its encoder's zero or calibration)" in res.verdict


def test_a_recording_cut_while_moving_says_it_may_have_stopped_early() -> None:
    """A recorder stopped at 80 % of the motion, with no rest before or after it: the import
    said only that the motion lasts 1.6 s and time-scaled it (a faster demonstrator), while it
    may as well be the beginning of the whole motion; both are said."""
    pb, y, _ = reach()
    t, X = grid_motion()
    keep = t <= 0.8 * t[-1] + 1e-9
    rec = Recording(t[keep], X[keep], pb.robot.joint_names, source="cut.csv")
    said = " ".join(to_demonstration(rec, pb, y).metadata["recording"]["warnings"])
    assert "cut.csv: the motion lasts 1.6 s but the problem's horizon is" in said, said
    assert "it has no rest after it and still moves at its last sample (a joint moved by" in said
    assert "if the recorder stopped before the motion ended" in said
    assert "if the demonstrator was faster, it is time-scaled by 1.25" in said
    # a whole motion that is faster, with rest after it: only the time scaling
    tail = t[-1] * 0.8 + 0.016 * np.arange(1, 20)
    fast = Recording(np.concatenate([t * 0.8, tail]), np.vstack([X, np.tile(X[-1], (19, 1))]),
                     pb.robot.joint_names, source="fast.csv")  # fmt: skip
    said = " ".join(to_demonstration(fast, pb, y).metadata["recording"]["warnings"])
    assert "; time-scaled by 1.25" in said and "stopped before" not in said, said


def test_a_recording_without_motion_says_so() -> None:
    """The robot standing still for the horizon's duration: the recording is kept whole (it
    spans the horizon), and the import said only that it violates a constraint, "often a
    mapping mistake"; trimming such a recording refuses it."""
    pb, y, _ = reach()
    t, X = grid_motion()
    still = np.tile(X[0], (t.size, 1)) + np.random.default_rng(2).normal(0, SIGMA, X.shape)
    rec = Recording(t, still, pb.robot.joint_names, source="still.csv")
    said = " ".join(to_demonstration(rec, pb, y).metadata["recording"]["warnings"])
    assert "still.csv: the recording holds no motion: no joint moves by more than" in said, said
    assert "leave it out" in said
    moving = Recording(t, X, pb.robot.joint_names, source="moving.csv")
    assert "no motion" not in " ".join(
        to_demonstration(moving, pb, y).metadata["recording"]["warnings"]
    )


def test_one_demonstration_unlike_the_others_is_named() -> None:
    """Four optimal reaches and one of the robot standing still: the unexplained verdict named
    no demonstration (the per-demonstration lines, 4193× against 285× on the wipe, were the
    only trace)."""
    pb = reach_problem(T=20)
    goals = dict(GOALS, d=(0.5, 0.0, 0.35), e=(0.42, 0.12, 0.42))
    rng = np.random.default_rng(4)
    demos = []
    for d in optimal_demos(pb, goals):
        x = d.x if d.name != "e" else np.tile(d.prefix[-1], (d.x.shape[0], 1))
        x = x + rng.normal(0.0, SIGMA, x.shape)
        demos.append(Demonstration(x, d.y, prefix=d.prefix, name=d.name))
    res = learn_robust(pb, demos, RobustOptions(smoothed_start=False))
    assert not res.explained, res.summary()
    assert "the residual sits at one demonstration: e (RMS" in res.verdict, res.verdict
    fine = learn_robust(pb, demos[:4], RobustOptions(smoothed_start=False))
    assert "the residual sits at one demonstration" not in fine.verdict


def test_exact_demonstrations_of_a_richer_cost_name_the_missing_term() -> None:
    """Exact optimal reaches of a teacher who also keeps a posture, learned without that term:
    plain inverse KKT's NOT OPTIMAL said "noisy, suboptimal or disagree with each other" —
    the demonstrations are exact, optimal and agree; what they lack is a feature."""
    demos = optimal_demos(reach_problem(T=20))
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=20, tau=0.1, order=2, name="reach")
    pb.add_cost(JointAcceleration(rob), "all", param="transition", weight=1e-2)
    pb.add_cost(FramePosition(rob, HAND, target="goal"), pb.T, param="goal", weight=1e3)
    pb.add_ineq(JointLimits(rob), "all")
    res = ikkt.learn(pb, demos)
    assert "optimal for a cost with a term these features lack" in res.summary(), res.summary()


CUT_TASK = """
name = "via"
[robot]
bundled = "panda"
[horizon]
duration = 2.0
rate = 10
order = 2
[env.via]
shape = [3]
default = [0.45, 0.0, 0.45]
[env.target]
shape = [3]
default = [0.35, 0.25, 0.3]
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "pass"
feature = "FramePosition"
kind = "eq"
args = { frame = "panda_hand_tcp", target = "via" }
times = { phase = 0.5 }
[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "panda_hand_tcp", target = "target" }
times = "final"
"""


def test_a_violation_after_time_scaling_names_the_scaling(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A recording stopped at 75 % of a motion that passes a via point at half time: scaled
    onto the horizon, the via step lands where the motion had not got yet, and the warning
    blamed only the joint order and units ("often a mapping mistake")."""
    (tmp_path / "t.toml").write_text(CUT_TASK)
    (tmp_path / "s.toml").write_text("[scenes.a]\nvia = [0.45, 0.0, 0.45]\n")
    task, rec = str(tmp_path / "t.toml"), tmp_path / "rec"
    args = ["--env", str(tmp_path / "s.toml"), "--rate", "50", "-o", str(rec)]
    assert main(["simulate", task, *args]) == 0
    lines = (rec / "a.csv").read_text().splitlines()
    (rec / "a.csv").write_text("\n".join(lines[: 1 + 76]) + "\n")  # 0..1.5 s of 2 s
    capsys.readouterr()
    assert main(["import", str(rec / "a.csv"), "--task", task, "-o", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "the demonstration violates constraint 'pass' (eq)" in out, out
    assert "the motion was time-scaled by 1.33333 onto the horizon (said above), so" in out, out
