"""Demonstrations wrapped without their prefix: the learners name the jump from x₀."""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest

import ikkt
from ikkt.experiments.reach import HAND, reach_problem
from ikkt.features import JointVelocity
from ikkt.learning import kkt_learner, violations_warned_once
from ikkt.learning.heldout_notes import LearnNote, learn_note_summary
from ikkt.learning.starts import StartJump, start_jump_message, start_jumps

THETA = {"transition": 1.0, "velocity": 0.5}
OFFSETS = ([0.2, 0, 0, 0, 0, 0, 0], [0, 0.15, 0, -0.15, 0, 0, 0], [0, 0, 0.1, 0, 0.1, 0, 0])


def problem(x0: np.ndarray | None = None, prefix: np.ndarray | None = None):
    pb, y = reach_problem(T=20)
    pb.add_cost(JointVelocity(pb.robot), "all", param="velocity")
    if x0 is not None or prefix is not None:
        pb.set_prefix(x0=x0, prefix=prefix)
    return pb, y


def scene(i: int, y: dict) -> dict:
    return {**y, "target": y["target"] + 0.04 * np.array([np.sin(i), np.cos(i), 0.5])}


@pytest.fixture(scope="module")
def cases():
    """Motions from other starts, with their prefix and wrapped without it."""
    pb, y = problem()
    kept, wrapped = [], []
    for i, off in enumerate(OFFSETS):
        pbi, _ = problem(x0=pb.x0 + np.array(off))
        yi = scene(i, y)
        sol = ikkt.optimize(pbi, THETA, yi)
        assert sol.converged, sol.reason
        kept.append(ikkt.Demonstration.from_solution(pbi, sol, yi, name=f"kept{i}"))
        wrapped.append(
            ikkt.Demonstration(
                sol.x, yi, name=f"d{i}", tau=pb.tau, joint_names=pb.robot.joint_names
            )
        )
    return pb, kept, wrapped


def test_plain_learning_names_the_jump_from_x0(cases, caplog) -> None:
    """Plain learn gave the transition weight 0 and blamed noise or suboptimality; now its
    notes, warning and summary name each demonstration, the joint and the jump."""
    pb, _, wrapped = cases
    with caplog.at_level(logging.WARNING, logger="ikkt"):
        res = ikkt.learn(pb, wrapped)
    assert len(res.notes) == 1
    note = res.notes[0]
    for i in range(3):
        assert re.search(rf"'d{i}' \(\|x₁ − x₀\| = 0\.(2|15|1)\d* at joint 'panda_joint", note)
    assert "its first change of step is" in note
    assert "jump at their first step x₁ − x₀, from the problem's x0" in note
    assert "wrapped without their prefix" in note
    said = " ".join(r.getMessage() for r in caplog.records)
    assert "'d1' (|x₁ − x₀| = 0.15" in said
    assert note in res.summary() and res.inconsistency_note().startswith(note)
    multi = ikkt.learning.learn_multi([pb] * len(wrapped), wrapped)
    assert multi.notes == res.notes


def test_robust_verdict_names_the_jump_from_x0(cases) -> None:
    """The robust verdict said "residual 1.9e7× the noise … filtered readings"; it now also
    names the demonstrations whose first step jumps."""
    pb, _, wrapped = cases
    res = ikkt.learn_robust(pb, wrapped)
    assert "jump at their first step x₁ − x₀" in res.verdict
    assert "'d0' (|x₁ − x₀| = 0.2" in res.verdict and "'d2'" in res.verdict


def test_demonstrations_with_their_start_are_not_flagged(cases) -> None:
    """The same motions with their prefix, or learned with a problem per start, are fine; so is
    a motion that continues a moving prefix (its first step equals the prefix's step)."""
    pb, kept, wrapped = cases
    assert ikkt.learn(pb, kept).notes == []
    own = [problem(x0=d.prefix[-1])[0] for d in kept]
    assert ikkt.learning.learn_multi(own, wrapped).notes == []
    x0 = pb.x0
    step = 0.02 * np.ones(pb.n)
    moving, y = problem(prefix=np.stack([x0 - step, x0]))
    sol = ikkt.optimize(moving, THETA, scene(0, y))
    demo = ikkt.Demonstration.from_solution(moving, sol, scene(0, y), name="moving")
    assert np.abs(sol.x[0] - x0).max() > 0.01  # a large first step, but no jump
    assert start_jumps([moving], [demo]) == []
    assert start_jumps([pb], [demo.copy(prefix=None)])  # the same motion from x0 at rest


def test_a_spike_in_a_grid_demonstration_is_named_in_the_verdict() -> None:
    """One time step 0.05 rad off in a demonstration built in Python (compared on its grid,
    where no sample is left out): the unexplained verdict names the demonstration, the time
    step and the joint instead of only "add the missing features"."""
    pb, y = reach_problem(30)
    sol = ikkt.optimize(pb, y=y)
    exact = [ikkt.Demonstration.from_solution(pb, sol, y, name=f"d{k}") for k in range(3)]
    demos = ikkt.add_noise(exact, 1e-4, 3)
    demos[1].x[14, 2] += 0.05
    res = ikkt.learn_robust(pb, demos)
    assert not res.explained
    assert "'d1' at t=15 (joint 'panda_joint3'" in res.verdict, res.verdict


def test_a_spike_is_named_at_its_joint_when_the_columns_are_not_the_robots() -> None:
    """A grid demonstration whose ``joint_names`` are the robot's reversed, with one step 0.05
    rad off on panda_joint3: the verdict names that joint and that step, and no other (the
    fitted motion, in the robot's order, was compared with the columns as given and the
    column's name taken from the demonstration's own order)."""
    pb, y = reach_problem(30)
    sol = ikkt.optimize(pb, y=y)
    exact = [ikkt.Demonstration.from_solution(pb, sol, y, name=f"d{k}") for k in range(3)]
    demos = ikkt.add_noise(exact, 1e-4, 3)
    demos[1].x[14, 2] += 0.05
    names = tuple(reversed(pb.robot.joint_names))
    order = [pb.robot.joint_names.index(j) for j in names]
    demos[1] = ikkt.Demonstration(demos[1].x[:, order], y, name="d1", tau=pb.tau, joint_names=names)
    res = ikkt.learn_robust(pb, demos)
    assert not res.explained
    spikes = re.findall(r"'d\d' at t=\d+ \(joint '[^']+'", res.verdict)
    assert spikes == ["'d1' at t=15 (joint 'panda_joint3'"], res.verdict


@pytest.mark.skipif(not ikkt.parallel.can_fork(), reason="fork-based workers: Linux only")
def test_cross_validation_names_the_jumps_of_every_fold_once(cases, caplog) -> None:
    """Three wrapped demonstrations and one from x0, four folds of plain inverse KKT: the line
    said once for the run named each fold's jumps again (four start-jump sentences, one per
    fold's training set, before "no θ … optimal"); it now names every demonstration that jumps
    in any fold once, with the folds counted, from 1 worker as from 2."""
    pb, _, wrapped = cases
    clean_y = scene(3, problem()[1])
    sol = ikkt.optimize(pb, THETA, clean_y)
    clean = ikkt.Demonstration.from_solution(pb, sol, clean_y, name="d3")
    said = []
    for workers in (1, 2):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="ikkt"), violations_warned_once():
            ikkt.cross_validate(
                pb, [*wrapped, clean], frame=HAND, learners={"k": kkt_learner()}, workers=workers
            )
        said.append([r.getMessage() for r in caplog.records])
    assert said[0] == said[1], said
    lines = [line for line in said[1] if "jump at their first step" in line]
    assert len(lines) == 1, said[1]
    (line,) = lines
    assert line.count("jump at their first step") == 1, line
    assert line.startswith("in 4 of 4 folds, demonstration(s) 'd1' (|x₁ − x₀| = 0.15"), line
    assert re.findall(r"'(d\d)' \(\|x₁", line) == ["d1", "d2", "d0"]  # as the folds met them
    assert "; in 4 of 4 folds, no θ of this feature family makes demonstration(s) 'd1' (" in line
    assert line.endswith("(said once for this run)")


def test_the_jumps_alone_are_summarised_over_the_folds() -> None:
    """Folds whose learn found jumps but every demonstration optimal: one start-jump line (its
    own kind) naming the jumps of every fold, counted over the folds."""
    d0 = StartJump("d0", 0.2, "j1", 30.0, 2, False)
    d1 = StartJump("d1", 0.1, "j2", 20.0, 2, False)
    per_fold = [[LearnNote((), (d1,))], [], [LearnNote((), (d0, d1))]]
    ((kind, line),) = learn_note_summary(per_fold)
    assert kind == "start_jump"
    assert line == f"in 2 of 3 folds, {start_jump_message([d1, d0])}"
    assert "no θ" not in line
    assert learn_note_summary([[], []]) == []
