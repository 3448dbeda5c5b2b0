"""``cross_validate(workers=N)`` and ``ikkt evaluate --workers N``: the folds in worker
processes give the report, the warnings and the plans file of one process (not the timings).

What a fold says in a worker (log lines, warn-once warnings, what its scoped collectors
collect) is said by the parent in fold order; a worker draws no progress; the context the
folds run in (``violations_warned_once``, ``options_in_task_file``) holds in the workers.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt import parallel, progress
from ikkt.cli import main
from ikkt.demos import Demonstration, add_noise
from ikkt.features import FramePosition, JointAcceleration, JointLimits, JointPosition
from ikkt.learning import dirichlet_thetas, kkt_learner, uniform_theta, violations_warned_once
from ikkt.learning.kkt import _WARNED, warn_once
from ikkt.learning.options import TASK_KEYS, options_in_task_file, task_keys
from ikkt.task import load_task

pytestmark = pytest.mark.skipif(not parallel.can_fork(), reason="fork-based workers: Linux only")

HAND = "panda_hand_tcp"
THETA = {"transition": 0.2, "goal": 0.5, "posture": 0.3}
GOALS = {"a": (0.45, 0.10, 0.40), "b": (0.40, -0.15, 0.45), "c": (0.55, 0.05, 0.30)}
log = logging.getLogger("ikkt.tests.crossval_workers")
theirs = logging.getLogger("a_users_learner")  # not an ikkt logger


@pytest.fixture(scope="module")
def problem() -> ikkt.MotionProblem:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=8, tau=0.1, order=2, name="reach")
    pb.add_cost(JointAcceleration(rob), "all", param="transition", weight=1e-2)
    pb.add_cost(FramePosition(rob, HAND, target="goal"), 8, param="goal", weight=1e3)
    pb.add_cost(JointPosition(rob, target=rob.home), "all", param="posture", weight=1.0)
    pb.add_ineq(JointLimits(rob), "all")
    return pb


@pytest.fixture(scope="module")
def demos(problem) -> list[Demonstration]:
    out = []
    for name, goal in GOALS.items():
        y = {"goal": np.array(goal)}
        sol = ikkt.optimize(problem, THETA, y)
        out.append(Demonstration.from_solution(problem, sol, y, name=name))
    return out


def _mean_motion(pb, train, y):
    return np.mean([d.x for d in train], axis=0)


def _same_arrays(a, b) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].keys() == b[key].keys()
        for scene in a[key]:
            assert np.array_equal(a[key][scene], b[key][scene])  # bit for bit


def test_two_workers_give_the_report_of_one(problem, demos) -> None:
    kw = {
        "frame": HAND,
        "learners": {"plain": kkt_learner()},
        "thetas": {"uniform": uniform_theta(problem), "random": dirichlet_thetas(problem, 3)},
        "predictors": {"mean": _mean_motion},
    }
    caches: list[dict] = [{}, {}]
    one = ikkt.cross_validate(problem, demos, workers=1, cache=caches[0], **kw)
    two = ikkt.cross_validate(problem, demos, workers=2, cache=caches[1], **kw)
    assert one.rows == two.rows and one.aggregate == two.aggregate
    assert one.thetas == two.thetas and one.failed == two.failed and one.fits == two.fits
    assert one.seconds.keys() == two.seconds.keys()
    _same_arrays(one.motions, two.motions)
    _same_arrays(one.draw_motions, two.draw_motions)
    assert one.summary() == two.summary()
    # the workers' plans reach the caller's cache
    assert caches[0].keys() == caches[1].keys() and len(caches[1]) == 3 * (1 + 1 + 3)
    # the process-wide setting is the default
    with parallel.workers(2):
        assert ikkt.cross_validate(problem, demos, **kw).rows == one.rows
    with pytest.raises(ikkt.errors.InvalidInputError, match="workers must be an integer ≥ 1"):
        ikkt.cross_validate(problem, demos, workers=0, **kw)


def _violating(problem, demos) -> list[Demonstration]:
    hi = problem.robot.upper[0]
    bad = []
    for d, over in zip(demos[:2], (0.010, 0.012), strict=True):
        x = d.x.copy()
        x[4, 0] = hi + over
        bad.append(d.copy(x=x))
    return bad + demos[2:]


def test_a_violation_is_summarised_once_from_the_workers(problem, demos, caplog) -> None:
    """The folds' violation notes come back from the workers: the same one line."""
    learner = kkt_learner(ikkt.LearnOptions(constraint_violations="report"))
    said = []
    for workers in (1, 2):
        caplog.clear()
        with caplog.at_level("WARNING"):
            ikkt.cross_validate(
                problem, _violating(problem, demos), frame=HAND, learners={"k": learner},
                workers=workers,
            )  # fmt: skip
        said.append([r.getMessage() for r in caplog.records])
    assert said[0] == said[1], said  # and the other warnings of the folds
    lines = [line for line in said[1] if "violate" in line]
    assert len(lines) == 1 and lines[0].startswith("in 3 of 3 folds, 2 training demonstrations")


def test_no_theta_makes_them_optimal_is_said_once_for_every_fold(problem, demos, caplog) -> None:
    """Plain inverse KKT on noisy demonstrations: "no θ of this feature family makes
    demonstration(s) … optimal", said once for the run, names the training demonstrations of
    every fold (not fold 0's: b and c) with the range of their residuals, from the workers as
    from one process."""
    noisy = add_noise(demos, 2e-3, 0)
    said = []
    for workers in (1, 2):
        caplog.clear()
        with caplog.at_level("WARNING"), violations_warned_once():
            ikkt.cross_validate(
                problem, noisy, frame=HAND, learners={"k": kkt_learner()}, workers=workers
            )
        said.append([r.getMessage() for r in caplog.records])
    assert said[0] == said[1], said
    lines = [line for line in said[1] if "no θ of this feature family" in line]
    assert len(lines) == 1, said[1]
    start = "in 3 of 3 folds, no θ of this feature family makes demonstration(s) "
    assert lines[0].startswith(start)
    named = lines[0].split("demonstration(s) ")[1].split(" optimal")[0]
    assert [part.split(" (")[0] for part in named.split("), ")] == ["'b'", "'c'", "'a'"]
    assert lines[0].endswith("(said once for this run)")


def test_the_workers_log_lines_are_said_here_in_fold_order_and_once(problem, demos, caplog) -> None:
    """A worker's own log lines, and a warn-once warning said once for the run, as serially."""

    def chatty(pb, train):
        log.warning("trained on %s", ", ".join(d.name for d in train))
        theirs.warning("%d demonstrations", len(train))
        warn_once(log, "the same note", kind="tests-note")  # once for the run
        warn_once(log, f"note {len(train)}")  # once per text
        return THETA

    said = []
    for workers in (1, 2):
        caplog.clear()
        with caplog.at_level("WARNING"), violations_warned_once():
            ikkt.cross_validate(problem, demos, frame=HAND, learners={"c": chatty}, workers=workers)
        said.append([r.getMessage() for r in caplog.records])
    assert said[0] == said[1], said
    assert said[1] == [
        "trained on b, c",
        "2 demonstrations",
        "the same note (said once for this run)",
        "note 2",
        "trained on a, c",
        "2 demonstrations",
        "trained on a, b",
        "2 demonstrations",
    ]


def test_the_context_holds_in_the_workers(problem, demos) -> None:
    """``violations_warned_once`` and ``options_in_task_file`` hold in a worker as here (a
    forked process inherits the context at the fork); a learner that says so fails with it."""

    def telling(pb, train):
        raise RuntimeError(f"warned once: {_WARNED.get() is not None}; keys: {task_keys()}")

    learner = kkt_learner(ikkt.LearnOptions(constraint_violations="error"))
    failed = []
    for workers in (1, 2):
        with violations_warned_once(), options_in_task_file():
            rep = ikkt.cross_validate(
                problem, _violating(problem, demos), frame=HAND,
                learners={"t": telling, "k": learner}, workers=workers,
            )  # fmt: skip
        failed.append(rep.failed)
    assert failed[0] == failed[1]
    assert failed[1]["t/2"].endswith(f"warned once: True; keys: ; {TASK_KEYS}")
    assert TASK_KEYS in failed[1]["k/2"]  # the error names the task file's keys


class _FileReporter:
    """Writes ``pid start|advance label`` lines to a file: seen from any process."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def _line(self, what: str, task: progress.Task) -> None:
        with self.path.open("a") as f:
            f.write(f"{os.getpid()} {what} {task.label}\n")

    def start(self, task: progress.Task) -> None:
        self._line("start", task)

    def advance(self, task: progress.Task, n: int) -> None:
        self._line("advance", task)
        if task.label == "cross-validation folds" and os.environ.get("IKKT_TEST_INTERRUPT"):
            raise KeyboardInterrupt

    def finish(self, task: progress.Task) -> None:
        self._line("finish", task)


def test_one_bar_over_the_folds_and_none_in_the_workers(problem, demos, tmp_path) -> None:
    path = tmp_path / "progress.txt"
    with progress.reporting(_FileReporter(path)):
        ikkt.cross_validate(problem, demos, frame=HAND, learners={}, thetas={"u": THETA}, workers=2)
    lines = path.read_text().splitlines()
    me = str(os.getpid())
    assert lines == [f"{me} start cross-validation folds"] + [
        f"{me} advance cross-validation folds"
    ] * 3 + [f"{me} finish cross-validation folds"]


def test_an_error_in_a_worker_is_raised_here_and_ctrl_c_stops_them(
    problem, demos, tmp_path, monkeypatch
) -> None:
    def solve(pb, theta, y):
        if np.allclose(y["goal"], GOALS["b"]):
            raise ValueError("no plan for b")
        return ikkt.optimize(pb, theta, y)

    for workers in (1, 2):
        with pytest.raises(ValueError, match="no plan for b"):
            ikkt.cross_validate(
                problem, demos, frame=HAND, learners={}, thetas={"u": THETA}, solve=solve,
                workers=workers,
            )  # fmt: skip
    assert not multiprocessing.active_children()
    monkeypatch.setenv("IKKT_TEST_INTERRUPT", "1")  # Ctrl-C at the first fold's step
    with progress.reporting(_FileReporter(tmp_path / "p.txt")):
        with pytest.raises(KeyboardInterrupt):
            ikkt.cross_validate(
                problem, demos, frame=HAND, learners={}, thetas={"u": THETA}, workers=2
            )
    assert not multiprocessing.active_children()  # the workers were stopped


TASK = """
name = "reach"
[robot]
bundled = "panda"
[horizon]
duration = 0.8
rate = 10
order = 2
[env.target]
shape = [3]
default = [0.3, 0.1, 0.4]
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "panda_hand_tcp", target = "target" }
times = "final"
[[terms]]
name = "posture"
feature = "JointPosition"
"""


def test_evaluate_with_two_workers_says_and_writes_what_one_does(tmp_path, capsys) -> None:
    (tmp_path / "task.toml").write_text(TASK)
    pb = load_task(tmp_path / "task.toml").problem()
    theta = {"transition": 0.2, "reach": 0.5, "posture": 0.3}
    files = []
    for name, target in GOALS.items():
        y = {"target": np.array(target)}
        demo = Demonstration.from_solution(pb, ikkt.optimize(pb, theta, y), y, name=name)
        files.append(str(demo.save(tmp_path / f"{name}.npz")))
    out = []
    for w in ("1", "2"):
        plans = tmp_path / f"plans{w}.json"
        args = ["evaluate", str(tmp_path / "task.toml"), *files, "--draws", "2"]
        assert main([*args, "--workers", w, "--plans", str(plans)]) == 0
        text = capsys.readouterr().out.replace(str(plans), "PLANS")
        body = json.loads(plans.read_text())
        assert body.pop("seconds").keys() == {
            f"{m}/{i}" for m in ("robust", "plain") for i in range(3)
        }
        out.append((text, body))
    assert out[0] == out[1]
    with pytest.raises(SystemExit):
        main(["evaluate", "t.toml", "a.npz", "b.npz", "--workers", "0"])
    assert "--workers" in capsys.readouterr().err
