"""Fixtures shared by the learning tests (the cases themselves are in learning_cases.py), and
one quick box-slide run shared by the command-line and figure tests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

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


@pytest.fixture(scope="session")
def box_quick_run(tmp_path_factory: pytest.TempPathFactory):
    """``ikkt -v reproduce box-slide --quick --noise 0 --json J``, stdout and stderr piped
    (about 15 s): the finished process and ``J``."""
    tmp = tmp_path_factory.mktemp("box_quick")
    out = tmp / "box.json"
    box = ["reproduce", "box-slide", "--quick", "--noise", "0"]
    proc = subprocess.run(
        [sys.executable, "-m", "ikkt.cli", "-v", *box, "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "TERM": "xterm"},
    )
    return proc, Path(out)
