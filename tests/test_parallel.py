"""ikkt.parallel: loops in worker processes give what one process gives, in order."""

from __future__ import annotations

import os

import numpy as np
import pytest

import ikkt
from ikkt import parallel
from ikkt.errors import InvalidInputError, LearningError
from ikkt.learning import dirichlet_thetas, uniform_theta

needs_fork = pytest.mark.skipif(not parallel.can_fork(), reason="fork-based workers: Linux only")


def _pid_and_square(v: int) -> tuple[int, int]:
    return os.getpid(), v * v


@needs_fork
def test_results_come_in_order_from_other_processes() -> None:
    out = list(parallel.ordered_map(_pid_and_square, range(12), workers=2))
    assert [sq for _, sq in out] == [v * v for v in range(12)]
    pids = {pid for pid, _ in out}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    # one process: here, the same values
    assert list(parallel.ordered_map(_pid_and_square, range(3), workers=1)) == [
        (os.getpid(), v * v) for v in range(3)
    ]


@needs_fork
def test_the_process_wide_setting_and_nested_loops() -> None:
    def nested(v: int) -> tuple[int, list[int]]:
        inner = list(parallel.ordered_map(_pid_and_square, range(3)))
        return os.getpid(), [pid for pid, _ in inner]

    assert parallel.current() == 1
    with parallel.workers(2):
        assert parallel.current() == 2
        out = list(parallel.ordered_map(nested, range(4)))
    assert parallel.current() == 1
    for pid, inner in out:  # a worker runs its own loops itself
        assert pid != os.getpid() and inner == [pid] * 3
    # even when asked for more workers (cross_validate passes its count on)
    out = list(parallel.ordered_map(lambda v: nested(v)[1], range(2), workers=2))
    assert all(len(set(inner)) == 1 and os.getpid() not in inner for inner in out)


@needs_fork
def test_in_worker_is_true_in_a_worker_only() -> None:
    assert not parallel.in_worker()
    assert (
        list(parallel.ordered_map(lambda v: parallel.in_worker(), range(3), workers=2))
        == [True] * 3
    )
    assert (
        list(parallel.ordered_map(lambda v: parallel.in_worker(), range(3), workers=1))
        == [False] * 3
    )
    assert not parallel.in_worker()


@needs_fork
def test_a_worker_error_is_raised_here_with_its_type() -> None:
    def failing(v: int) -> int:
        if v == 3:
            raise LearningError(f"scene {v} failed")
        return v

    with pytest.raises(LearningError, match="scene 3 failed"):
        list(parallel.ordered_map(failing, range(6), workers=2))

    class Local(Exception):  # a class pickle cannot find by name
        pass

    def unpicklable(v: int) -> int:
        raise Local("local trouble")

    with pytest.raises(RuntimeError, match="Local in a worker process: local trouble"):
        list(parallel.ordered_map(unpicklable, range(2), workers=2))


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_worker_counts_are_checked(bad) -> None:
    with pytest.raises(InvalidInputError, match="workers must be an integer ≥ 1"):
        with parallel.workers(bad):
            pass
    if bad is not None:  # None means "the process-wide setting" for ordered_map
        with pytest.raises(InvalidInputError, match="workers must be an integer ≥ 1"):
            list(parallel.ordered_map(_pid_and_square, range(2), workers=bad))
    assert parallel.current() == 1


def test_available_is_a_positive_count() -> None:
    assert parallel.available() >= 1


@needs_fork
def test_heldout_report_is_the_same_in_two_processes() -> None:
    rob = ikkt.robots.panda()
    pb = ikkt.MotionProblem(rob, T=10, tau=0.1, order=2, name="reach")
    pb.add_cost(ikkt.features.JointAcceleration(rob), "all", param="transition", weight=1e-2)
    pb.add_cost(
        ikkt.features.FramePosition(rob, "panda_hand", target="goal"), 10, param="goal", weight=1e3
    )
    pb.add_ineq(ikkt.features.JointLimits(rob), "all")
    theta = {"transition": 1.0, "goal": 1.0}
    demos = []
    for name, goal in {"a": (0.5, 0.2, 0.5), "b": (0.4, -0.3, 0.6)}.items():
        y = {"goal": np.array(goal)}
        sol = ikkt.optimize(pb, theta, y)
        demos.append(ikkt.Demonstration.from_solution(pb, sol, y, name=name))
    thetas = {"uniform": uniform_theta(pb), "random": dirichlet_thetas(pb, 3, seed=2)}
    one = ikkt.evaluate_generalisation(pb, [], demos, frame="panda_hand", thetas=thetas)
    two = ikkt.evaluate_generalisation(pb, [], demos, frame="panda_hand", thetas=thetas, workers=2)
    assert one.rows == two.rows
    for method, motions in one.motions.items():
        for scene, x in motions.items():
            assert np.array_equal(x, two.motions[method][scene])  # bit for bit
    with pytest.raises(InvalidInputError, match="workers must be an integer ≥ 1"):
        ikkt.evaluate_generalisation(pb, [], demos, frame="panda_hand", thetas=thetas, workers=0)
