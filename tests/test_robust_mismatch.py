"""Robust learning from demonstrations of a richer cost than the learner's feature family: no
θ makes them optimal, so Newton on the KKT conditions from the recording does not converge
from any start; the learner then starts from the forward solver's optimal motions and returns
the maximum-likelihood θ of its family with the verdict that the family misses something."""

from __future__ import annotations

import numpy as np
import pytest

import ikkt
from ikkt import progress
from ikkt.demos import add_noise
from ikkt.errors import LearningError
from ikkt.experiments import box_slide as bs
from ikkt.experiments import mismatch as mm
from ikkt.learning.robust import fit as robust_fit
from ikkt.learning.task_fit import target_distance

T = 20
ALPHA = 0.05  # the hidden posture term's weight beside Σθ* = 1


@pytest.fixture(scope="module")
def case():
    """The box-slide learner's problem and one noisy demonstration of the hidden cost."""
    demos = mm.demonstrations(mm.hidden_problem(T), bs.default_placements()[:1], ALPHA)
    train = add_noise(demos, 2e-4, np.random.default_rng(0))
    return bs.box_slide_problem(T=T), train


class _Stages:
    """A progress reporter that keeps the paths of the tasks started."""

    def __init__(self) -> None:
        self.started: list[tuple[str, ...]] = []

    def start(self, task: progress.Task) -> None:
        self.started.append(task.path)

    def advance(self, task: progress.Task, n: int) -> None:
        pass

    def finish(self, task: progress.Task) -> None:
        pass


def _rms_to_recording(pb: ikkt.MotionProblem, theta: dict, demo: ikkt.Demonstration) -> float:
    x, _, env = demo.check(pb)
    sol = ikkt.optimize(pb, theta, y=env, init=x)
    assert sol.converged
    return float(np.sqrt(np.mean((sol.x - x) ** 2)))


def test_mismatched_demonstrations_get_the_best_theta_of_the_family(case) -> None:
    pb, train = case
    rec = _Stages()
    with progress.reporting(rec):  # the longer way is told to the command line's bars
        res = ikkt.learn_robust(pb, train)
    assert ("robust learning from the forward solver's motions",) in rec.started
    assert ("robust learning from the forward solver's motions", "robust fit") in rec.started
    assert res.converged
    assert not res.explained and "no θ in this feature family explains" in res.verdict
    assert res.from_forward and "started from the forward solver's motions" in res.verdict
    assert res.misfit > 1e3  # the residual is far above the noise: the family misses a term
    fit = res.demos[0]
    x, _, env = train[0].check(pb)
    # x̃ is the problem's optimal motion for θ̂: the forward solver from x̂ ends there
    sol = ikkt.optimize(pb, res.theta, y=env, init=x)
    assert sol.converged
    assert np.max(np.abs(sol.x - fit.x)) < 1e-5
    # the maximum-likelihood θ̂ fits the recording better than the true weights of the
    # learner's features (θ* without the hidden term) and than uniform weights
    uniform = dict.fromkeys(pb.parameters, 1.0 / len(pb.parameters))
    assert fit.rms < 0.9 * _rms_to_recording(pb, bs.THETA_TRUE, train[0])
    assert fit.rms < 0.9 * _rms_to_recording(pb, uniform, train[0])


def test_without_the_forward_fallback_every_start_fails(case, monkeypatch) -> None:
    """The case above needs the fallback: Newton alone finds no KKT point near x̂."""
    pb, train = case

    def no_fallback(*args, **kwargs):
        raise LearningError("forward fallback switched off by the test")

    monkeypatch.setattr(robust_fit, "forward_state", no_fallback)
    with pytest.raises(LearningError, match="from any start"):
        ikkt.learn_robust(pb, train)


def test_an_ik_tracked_teacher_gets_a_theta_and_the_verdict() -> None:
    """The PR2 drawer teacher (minimum-jerk task path tracked by IK, smooth noise): no θ of
    the family makes its demonstrations optimal. Newton from the recordings ends at saddles
    (the Lagrangian Hessian indefinite on the constraints' null space) and the one-step
    starts put weight 0 where the motion then is undetermined; from the ranked starts' own θ
    the forward motions are strict minima, and the fit ends with the verdict (it raised
    before)."""
    from ikkt.experiments import drawer as dr

    pb = dr.drawer_problem(T=25)
    demos = dr.teacher_demos(pb, dr.default_drawers(), noise_sigma=dr.TEACHER_NOISE, seed=0)
    train = [d for d in demos if d.name in dr.TRAIN]
    res = ikkt.learn_robust(pb, train)
    assert not res.explained and "no θ in this feature family explains" in res.verdict
    assert res.from_forward
    assert res.theta["Transition"] > 0.0
    for d, fit in zip(train, res.demos, strict=True):
        x, _, env = d.check(pb)
        sol = ikkt.optimize(pb, res.theta, y=env, init=fit.x)
        assert sol.converged
        assert np.max(np.abs(sol.x - fit.x)) < 1e-4  # x̃ is the optimal motion for θ̂
    # here robust's θ is the better one in the task's terms (ikkt learn keeps the closer θ)
    plain = ikkt.learn(pb, train, ikkt.LearnOptions(constraint_violations="report"))
    assert target_distance(pb, res.theta, train) < 0.5 * target_distance(pb, plain.theta, train)
