"""Key-time discovery, per-demonstration problems and time alignment (issue 15)."""

from __future__ import annotations

import numpy as np
import pytest

from ikkt.demos import Demonstration, add_noise
from ikkt.errors import DemonstrationError, InvalidInputError
from ikkt.experiments import box_slide, drawer
from ikkt.experiments import keytimes as ek
from ikkt.learning import (
    KeyedProblem,
    KeyTime,
    KeyTimeOptions,
    LearnOptions,
    align_demos,
    kkt_system,
    learn,
    learn_multi,
    learn_timed,
    max_relative_error,
    scan_key_times,
    single_problem_learner,
)
from ikkt.learning.keyscan import DemoScan, plan_candidate, superset_problem
from ikkt.learning.keytimes import candidate_terms
from ikkt.robots import panda, pr2_right_arm

T = 50
CONTACTS = (20, 27, 30)  # C = 25 − 5, + 2, + 5
IDS = [k for k in box_slide.PARAMETERS if k != "pos C"]  # pos C: fixed by the touch equality


@pytest.fixture(scope="module")
def slide():
    robot = panda()
    demos = ek.box_slide_demos(CONTACTS, T, robot)
    return robot, demos, ek.keyed_box_slide(T, robot)


def test_contact_steps_found_exactly_and_theta_as_with_known_C(slide) -> None:
    robot, demos, keyed = slide
    opt = KeyTimeOptions(learn_options=box_slide.learn_options(False), profile="all")
    res = scan_key_times(keyed, demos, opt)
    fast = scan_key_times(keyed, demos, KeyTimeOptions(learn_options=opt.learn_options))
    assert res.found == fast.found == list(CONTACTS)
    assert all(np.isnan(p.loss[~p.feasible]).all() for p in fast.profiles)
    assert [int(pb.term("touch").times[0]) for pb in res.problems] == list(CONTACTS)
    known = learn_multi(
        [box_slide.box_slide_problem(T, C=c, robot=robot) for c in CONTACTS],
        demos,
        box_slide.learn_options(False),
    )
    assert max_relative_error(res.theta, box_slide.THETA_TRUE, IDS) <= 1e-6
    assert max_relative_error(known.theta, box_slide.THETA_TRUE, IDS) <= 1e-6
    for prof, c in zip(res.profiles, CONTACTS, strict=True):
        assert prof.candidates.size == 48 and prof.found == c  # every C in 2..49
        assert prof.loss_rank == 0  # noise-free: the stationarity loss alone picks it
        assert prof.loss[list(prof.candidates).index(c)] < 1e-12 * np.median(prof.loss)
        assert 0.0 <= prof.confidence <= 1.0
    with pytest.raises(InvalidInputError, match="profile must be"):
        KeyTimeOptions(profile="some")  # type: ignore[arg-type]


def test_contact_steps_within_one_step_at_noise(slide) -> None:
    _, demos, keyed = slide
    noisy = add_noise(demos, 1e-4, np.random.default_rng(3))
    res = scan_key_times(keyed, noisy, KeyTimeOptions(learn_options=box_slide.learn_options(True)))
    assert all(abs(f - c) <= 1 for f, c in zip(res.found, CONTACTS, strict=True))
    assert res.scan_seconds > 0 and res.learn_seconds > 0


def test_factory_and_keyed_problem_agree_and_reuse_is_exact(slide) -> None:
    robot, demos, keyed = slide
    cands = (19, 20, 21, 26, 27)
    opt = KeyTimeOptions(
        candidates=cands, learn_options=box_slide.learn_options(False), profile="all"
    )

    def build(t: int):
        return box_slide.box_slide_problem(T, C=t, robot=robot)

    a = scan_key_times(keyed, demos[:2], opt)
    b = scan_key_times(build, demos[:2], opt)
    assert a.found == b.found == [20, 27]
    np.testing.assert_allclose(a.profiles[0].loss[1:], b.profiles[0].loss[1:], rtol=1e-6)
    # a candidate's Q from the superset evaluation equals the KKT system of its own problem
    ts, terms, ref = candidate_terms(keyed, cands)
    sup = superset_problem(ref, terms)
    scan = DemoScan(sup, ref, demos[1], LearnOptions())
    R, _, _ = scan.candidate(plan_candidate(sup, terms[3], ref.parameters))
    Q = kkt_system(build(26), demos[1], LearnOptions(constraint_violations="report")).Q
    np.testing.assert_allclose(R.T @ R, Q, atol=1e-8 * np.abs(Q).max())


def test_key_time_errors(slide) -> None:
    robot, demos, keyed = slide
    pb = box_slide.box_slide_problem(T, robot=robot)
    with pytest.raises(InvalidInputError, match="outside the horizon 1..50"):
        KeyedProblem(pb, ek.BOX_KEY, 60)
    with pytest.raises(InvalidInputError, match="outside the horizon 1..50"):
        keyed(0)
    with pytest.raises(InvalidInputError, match="puts term 'contact' at steps 51..50"):
        keyed(50)
    with pytest.raises(InvalidInputError, match="candidate 70 is outside the horizon"):
        scan_key_times(keyed, demos, KeyTimeOptions(candidates=(20, 70)))
    with pytest.raises(InvalidInputError, match="declared 'at' the key time"):
        KeyedProblem(pb, KeyTime("C", at=("contact",)), 25)
    with pytest.raises(InvalidInputError, match="no term 'nope'"):
        KeyedProblem(pb, KeyTime("C", after=("nope",)), 25)
    with pytest.raises(InvalidInputError, match="rounds must be"):
        scan_key_times(keyed, demos, KeyTimeOptions(rounds=0))


def test_a_single_term_name_is_one_name_not_its_characters(slide) -> None:
    """KeyTime(at="touch") was iterated by character ("no term 't'")."""
    robot, _, keyed = slide
    pb = box_slide.box_slide_problem(T, robot=robot)
    one = KeyTime("C", at="touch", after="contact")
    assert one == KeyTime("C", at=("touch",), after=("contact",))
    moved = KeyedProblem(pb, one, 25)(27)
    assert list(moved.term("touch").times) == list(keyed(27).term("touch").times)
    assert KeyTime("C", before=["contact"]).before == ("contact",)


def test_learners_plug_in_and_check_their_problems(slide) -> None:
    robot, demos, keyed = slide
    calls = []

    def plain(problem, ds):
        calls.append(len(ds))
        return learn(problem, ds, box_slide.learn_options(False))

    one = single_problem_learner(plain)
    pb = box_slide.box_slide_problem(T, C=CONTACTS[0], robot=robot)
    res = scan_key_times(keyed, demos[:1], KeyTimeOptions(candidates=(19, 20, 21)), learner=one)
    assert res.found == [20] and calls == [1]
    with pytest.raises(InvalidInputError, match="their problems differ"):
        one([pb, box_slide.box_slide_problem(T, C=30, robot=robot)], demos[:2])
    with pytest.raises(InvalidInputError, match="one problem per demonstration"):
        learn_multi([pb], demos[:2])


# ---------------------------------------------------------------- speeds and alignment
@pytest.fixture(scope="module")
def drawers():
    robot = pr2_right_arm()
    drs = drawer.default_drawers()
    slow = ek.drawer_demos(30, drs, robot)
    fast = ek.drawer_demos(20, drs[1::2], robot)
    return robot, slow, fast


def test_two_speeds_learn_the_same_theta_as_equal_speed(drawers) -> None:
    robot, slow, fast = drawers

    def build(d: Demonstration):
        return ek.timed_drawer_problem(d.T, d.tau, robot)

    opt = LearnOptions()
    equal, _ = learn_timed(build, slow, opt)
    two, pbs = learn_timed(build, [slow[0], fast[0], slow[2], fast[1]], opt)
    assert [pb.T for pb in pbs] == [30, 20, 30, 20]
    assert max_relative_error(two.theta, equal.theta) <= 1e-6  # type: ignore[attr-defined]
    assert max_relative_error(two.theta, ek.drawer_theta(pbs[0])) <= 1e-6  # type: ignore[attr-defined]


def test_time_warp_puts_key_times_on_the_problem_grid(drawers) -> None:
    robot, slow, fast = drawers
    pb30 = ek.timed_drawer_problem(30, 0.1, robot)
    keys30 = [drawer.approach_time(pb30), ek.contact_time(pb30)]  # A = 9, C = 18
    pb20 = ek.timed_drawer_problem(20, 0.1, robot)
    keys20 = [drawer.approach_time(pb20), ek.contact_time(pb20)]  # A = 6, C = 12
    (w,) = align_demos(pb30, fast[:1], [keys20], keys30)
    assert w.T == 30 and w.tau == pytest.approx(0.1)
    for k20, k30 in zip(keys20, keys30, strict=True):
        np.testing.assert_allclose(w.x[k30 - 1], fast[0].x[k20 - 1])
    np.testing.assert_allclose(w.x[-1], fast[0].x[-1])
    (same,) = align_demos(pb30, slow[:1], [keys30], keys30)
    np.testing.assert_allclose(same.x, slow[0].x)  # identity warp
    learn(pb30, [slow[0], w, slow[2]], LearnOptions(constraint_violations="report"))


def test_alignment_errors(drawers) -> None:
    robot, slow, fast = drawers
    pb30 = ek.timed_drawer_problem(30, 0.1, robot)
    with pytest.raises(InvalidInputError, match="key time 31 is outside the horizon 1..30"):
        align_demos(pb30, slow[:1], [[9, 18]], [9, 31])
    with pytest.raises(InvalidInputError, match="key time 25 is outside the horizon 1..20"):
        align_demos(pb30, fast[:1], [[6, 25]], [9, 18])
    with pytest.raises(InvalidInputError, match="must increase strictly"):
        align_demos(pb30, slow[:1], [[18, 9]], [9, 18])
    with pytest.raises(InvalidInputError, match="2 key times, the problem 1"):
        align_demos(pb30, slow[:1], [[9, 18]], [18])
    short = fast[0].copy(x=fast[0].x[:2])
    with pytest.raises(DemonstrationError, match="too short for its phases"):
        align_demos(pb30, [short], [[1, 2]], [9, 18])
