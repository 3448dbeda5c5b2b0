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
