"""Key times that move only a cost (a via point at C) from noisy demonstrations: the inverse
KKT loss cannot tell them (and the scan says so); the likelihood refinement finds them."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.errors import InvalidInputError
from ikkt.learning import (
    KeyedProblem,
    KeyTime,
    KeyTimeOptions,
    max_relative_error,
    robust_learner,
    scan_key_times,
)
from ikkt.learning.keylikelihood import Likelihood
from ikkt.learning.keyprofile import kkt_profile, likelihood_profile, spans
from ikkt.robots import panda

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_keytimes_via as via_bench  # noqa: E402  (the benchmark's problem and demonstrations)

CONTACTS = [10, 15, 19]
THETA = via_bench.THETA
CANDIDATES = range(5, 25)


@pytest.fixture(scope="module")
def via():
    """Three σ = 1e-4 rad demonstrations with the via point at C = 10, 15, 19 (seed 1)."""
    robot = panda()
    demos = via_bench.demos(robot, CONTACTS)
    keyed = KeyedProblem(via_bench.problem(robot, 15), KeyTime("C", at=("via",)), reference=15)
    return keyed, ikkt.add_noise(demos, 1e-4, 1)


def test_the_inverse_kkt_loss_does_not_determine_it_and_says_so(via, caplog) -> None:
    keyed, noisy = via
    opt = KeyTimeOptions(candidates=CANDIDATES, refine="none")
    with caplog.at_level(logging.WARNING, logger="ikkt.learning.keytimes"):
        res = scan_key_times(keyed, noisy, opt, learner=robust_learner())
    assert res.criterion == "kkt" and res.found != CONTACTS and res.solves == 0
    assert all(not p.determined and p.confidence < 0.5 for p in res.profiles)
    assert all(p.found in p.plausible and len(p.plausible) > 1 for p in res.profiles)
    (warned,) = res.warnings
    assert warned.startswith("key time C is not determined for 3 of 3 demonstration(s)")
    assert "C15: found" in warned and "fit as well" in warned and "refine='auto'" in warned
    assert warned in caplog.text
    # the robust verdict blames the key times first, not the recordings or missing features
    assert res.learned.verdict.startswith(warned + "; at these key times: ")
    assert max_relative_error(res.theta, THETA) > 0.5  # θ at the wrong key times
    plain = scan_key_times(keyed, noisy, KeyTimeOptions(candidates=CANDIDATES))
    assert plain.criterion == "kkt" and "by the inverse KKT loss" in plain.warnings[0]


def test_the_likelihood_finds_it_with_the_robust_learner(via) -> None:
    keyed, noisy = via
    res = scan_key_times(
        keyed, noisy, KeyTimeOptions(candidates=CANDIDATES), learner=robust_learner()
    )
    assert res.criterion == "likelihood" and res.kkt_found != CONTACTS
    assert res.found == CONTACTS and not res.warnings
    assert res.learned.explained and res.learned.verdict.startswith("noise explains")
    assert max_relative_error(res.theta, THETA) < 0.02
    assert res.solves >= len(noisy) * len(CANDIDATES) and res.refine_seconds > 0
    for p, c in zip(res.profiles, CONTACTS, strict=True):
        assert p.determined and p.plausible == (c,) and p.confidence > 0.99
        assert p.misfit is not None and np.nanargmin(p.misfit) == list(p.candidates).index(c)


def test_the_likelihood_profiles_are_the_same_in_worker_processes(via, monkeypatch) -> None:
    keyed, noisy = via
    forked_items: list[int] = []
    ordered_map = ikkt.parallel.ordered_map

    def recording(fn, items, workers=None):
        items = list(items)
        forked_items.append(len(items) if ikkt.parallel.current() > 1 else 0)
        return ordered_map(fn, items, workers)

    monkeypatch.setattr(ikkt.parallel, "ordered_map", recording)
    cands = np.arange(13, 18, dtype=np.intp)
    feasible = [np.ones(cands.size, dtype=bool), cands != 15]
    theta = np.array([1.0, 0.5, 2.0]) / 3.5
    serial = Likelihood(keyed, cands, noisy[:2], feasible)
    serial.set_noise(np.eye(7) * 1e-8)
    one = serial.profiles(theta, np.array([1, 3]), 1)
    assert serial.solves == 3 + 2  # candidates 13..15, and 16..17 (15 infeasible for the 2nd)
    forked = Likelihood(keyed, cands, noisy[:2], feasible)
    forked.set_noise(np.eye(7) * 1e-8)
    with ikkt.parallel.workers(2):
        two = forked.profiles(theta, np.array([1, 3]), 1)
    assert forked.solves == serial.solves and forked_items == [0, 5]  # one map, 5 solves
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)  # the same numbers, NaN where not scored
    assert np.isnan(one[0][3:]).all() and np.isnan(one[1][:3]).all()
    assert np.isfinite(one[0][:3]).all() and np.isfinite(one[1][3:]).all()


def test_profile_determinacy_and_option_errors() -> None:
    cands = np.arange(4, 9, dtype=np.intp)
    R = [np.array([[v]]) for v in (1.4, 1.0, 1.1, 3.0, 0.5)]
    feas = np.array([True, True, True, True, False])
    kkt = kkt_profile("d", cands, R, feas, np.array([1.0]), 0.5)
    assert kkt.found == 5 and kkt.second == 6 and not kkt.determined
    assert kkt.plausible == (4, 5, 6) and kkt.loss_rank == 1  # 1.4² ≤ 2·1², infeasible 8 lower
    chi2 = np.array([400.0, 300.0, 302.0, np.nan, np.nan])  # N = 300: s = 1
    lik = likelihood_profile(kkt, chi2, 1, 300)
    assert lik.criterion == "likelihood" and lik.found == 5 and lik.plausible == (5, 6)
    assert lik.confidence == pytest.approx(1 - np.exp(-1.0)) and not lik.determined
    far = likelihood_profile(kkt, np.array([400.0, 300.0, 310.0, np.nan, np.nan]), 1, 300)
    assert far.determined and far.plausible == (5,)
    assert spans([14, 6, 7, 8, 40]) == "6..8, 14, 40" and spans([]) == ""
    for bad, match in (
        ({"refine": "all"}, "refine must be"),
        ({"window": 0}, "window must be"),
        ({"min_confidence": 1.0}, "min_confidence must be"),
    ):
        with pytest.raises(InvalidInputError, match=match):
            KeyTimeOptions(**bad)  # type: ignore[arg-type]
