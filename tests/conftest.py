"""Fixtures shared by the learning tests (the cases themselves are in learning_cases.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ikkt.features import JointVelocity
from learning_cases import environments, make_demos, random_theta, synthetic_problem


@pytest.fixture(scope="module")
def basic():
    """A 7-parameter problem with the unidentifiable ``bogus`` term, and 4 exact demos."""
    pb = synthetic_problem(1, n_params=7, bogus=True)
    rng = np.random.default_rng(11)
    theta = random_theta(pb, rng)
    demos, sols = make_demos(pb, theta, environments(pb, rng, 4))
    return pb, theta, demos, sols


@pytest.fixture(scope="module")
def twins():
    """A problem with two parameters on the same feature, and demos for a random θ*."""
    pb = synthetic_problem(2, n_params=5)
    pb.add_cost(JointVelocity(pb.robot), "all", param="vel_twin_a", weight=0.1)
    pb.add_cost(JointVelocity(pb.robot), "all", param="vel_twin_b", weight=0.1)
    rng = np.random.default_rng(5)
    theta = random_theta(pb, rng)
    demos, _ = make_demos(pb, theta, environments(pb, rng, 4))
    return pb, theta, demos


# The slowest files first (seconds of one worker, measured on 2 busy cores; the list only orders
# the files, every test runs). With `--dist loadfile --no-loadscope-reorder` (pyproject.toml) the
# workers take whole files in collection order, so the long files start at once and the many
# short ones fill the ends; pytest-xdist's own order (most tests first) left the minute-long
# files with one or two tests for last, and one worker idle while the other finished them.
# Files not listed keep their order after these.
SLOW_FILES = (
    "test_box_slide_quick_run.py",  # 110: the quick box-slide run and its figures
    "test_experiments_mismatch.py",  # 65
    "test_experiments_drawer.py",  # 45
    "test_examples.py",  # 45
    # after the box-slide run, whose mesh figures render in Chromium too: the two browser
    # loads would otherwise share the two cores at the start
    "test_viewer.py",  # 70: headless Chromium
    "test_tutorial.py",  # 40
    "test_robust.py",  # 40
    "test_learning.py",  # 25
    "test_bench_peers.py",  # 20
    "test_robust_multi.py",  # 17
    "test_properties.py",  # 13
    "test_features.py",  # 11
    "test_robust_start.py",  # 10
    "test_experiments_box_slide.py",  # 9
    "test_figures.py",  # 9
    "test_hostile.py",  # 7
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """In a pytest-xdist worker: the files of :data:`SLOW_FILES` first, in its order (each
    file's tests in their order; a stable sort keeps the rest as collected)."""
    if not hasattr(config, "workerinput"):
        return
    rank = {name: i for i, name in enumerate(SLOW_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(SLOW_FILES)))
