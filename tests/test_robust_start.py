"""The robust fit's start and Newton solves: the fixed point's vertex rule, the early
far-start verdict and Newton's convergence test on its last allowed step."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from ikkt.bench import robust as bench
from ikkt.demos import Demonstration, add_noise
from ikkt.errors import LearningError
from ikkt.learning import RobustOptions
from ikkt.learning import robust as rb
from ikkt.learning.robust import _adapter as radapter
from ikkt.learning.robust import demo as rdemo
from ikkt.learning.robust import fit as rfit
from ikkt.learning.robust import judge as rjudge
from ikkt.learning.robust import kkt as rkkt
from ikkt.learning.robust import multistart as rmulti
from ikkt.learning.robust import start as rstart
from ikkt.learning.robust import terms as rterms
from ikkt.learning.robust.demo import StepSettings, linearise
from ikkt.learning.robust.newton import DemoState, demo_reduction
from ikkt.learning.robust.state import FitSetup, FitState
from ikkt.problem import MotionProblem


@pytest.fixture(scope="module")
def noisy_box() -> tuple[MotionProblem, list[Demonstration]]:
    """Box-slide at T = 20 with 4 optimal demonstrations plus 1e-4 rad of noise."""
    pb, demos, _ = bench.hidden_feature_demos(T=20, D=4)
    return pb, add_noise(demos, 1e-4, np.random.default_rng(0))


def _count_calls(monkeypatch: pytest.MonkeyPatch, owner: object, name: str) -> list[int]:
    """Replace ``owner.name`` by a wrapper that appends 1 to the returned list at every call."""
    calls: list[int] = []
    orig = getattr(owner, name)

    @functools.wraps(orig)
    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        return orig(*args, **kwargs)

    monkeypatch.setattr(owner, name, counted)
    return calls


def _setup(pb: MotionProblem, demos: list[Demonstration]) -> tuple[FitSetup, list[DemoState]]:
    opt = RobustOptions(sigma=1e-4)
    _, noise, data = rb._inputs(pb, demos, opt)
    fit = np.array([nm != "pos C" for nm in pb.parameters])
    settings = StepSettings()
    states = []
    for d in data:
        lin = linearise(d.problem, d, d.x, None, settings)
        _, sol = rdemo.reduce_at(lin, d, fit / fit.sum(), pb.n, None, settings)
        states.append(DemoState(lin, sol))
    return FitSetup(pb, data, noise, opt, settings, fit), states


def test_vertex_rule_fires_only_on_a_jump_from_the_interior() -> None:
    uniform = np.full(8, 1 / 8)
    vertex = np.array([0.01, 0.0, 0.95, 0.01, 0.01, 0.01, 0.0, 0.01])
    interior = np.array([0.1, 0.0, 0.4, 0.1, 0.1, 0.1, 0.1, 0.1])
    assert rstart._jumps_to_vertex(uniform, vertex)
    assert not rstart._jumps_to_vertex(uniform, interior)
    assert not rstart._jumps_to_vertex(np.array([0.6, 0.4]), np.array([0.95, 0.05]))


def test_far_start_is_declared_without_solving_the_rest(noisy_box, monkeypatch) -> None:
    """With a misfit bound below the first demonstration's misfit, the first solve stops after
    that demonstration with a LearningError that says so; with no bound all are solved."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    calls = _count_calls(monkeypatch, rfit, "demo_reduction")
    theta = setup.fit / setup.fit.sum()
    reds, _ = rfit._solve_all(setup, theta, states, 1e-9, True)
    assert len(calls) == len(demos)
    calls.clear()
    with pytest.raises(LearningError, match=r"far from the demonstrations .*after 1 of 4"):
        rfit._solve_all(setup, theta, states, 1e-9, True, far=0.5 * reds[0].misfit)
    assert len(calls) == 1


def test_newton_converges_on_its_last_allowed_step(noisy_box) -> None:
    """A solve that needs k linearisations and is declared converged by the quadratic test
    (its last step above the tolerance) also converges when k is the limit, with the same
    result; one step fewer fails."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    d, st = setup.data[0], states[0]
    theta = setup.fit / setup.fit.sum()
    x_tol = 1e-10
    red, done = demo_reduction(pb, d, theta, st, setup.settings, x_tol, 30, globalise=True)
    k = done.lin.count - st.lin.count  # linearisations taken
    assert red.step > x_tol  # the quadratic test decided
    red_k, done_k = demo_reduction(pb, d, theta, st, setup.settings, x_tol, k, globalise=True)
    assert red_k.misfit == red.misfit
    np.testing.assert_array_equal(done_k.lin.x, done.lin.x)
    with pytest.raises(LearningError, match="did not converge"):
        demo_reduction(pb, d, theta, st, setup.settings, x_tol, k - 1, globalise=True)


@pytest.mark.parametrize("poor", [0.0, np.inf])
def test_poor_fixed_point_lets_every_one_step_start_compete(noisy_box, monkeypatch, poor) -> None:
    """Above ``POOR_START`` (here: always) every ranked start's Levenberg–Marquardt one-step
    is computed before any Newton solve and the lowest misfit goes first; below it (here:
    never) the fallbacks are computed only when reached, i.e. not at all when the fixed point's
    attempt succeeds. Both reach the same θ."""
    import ikkt.learning.robust as rpkg

    pb, demos = noisy_box
    calls: list[bool] = []
    orig = rmulti.fit_one_step

    def counted(setup, state, fixed_point=True):  # type: ignore[no-untyped-def]
        calls.append(fixed_point)
        return orig(setup, state, fixed_point)

    monkeypatch.setattr(rmulti, "fit_one_step", counted)
    monkeypatch.setattr(rmulti, "POOR_START", poor)
    res = rpkg.learn_robust(pb, demos, RobustOptions(sigma=1e-4))
    reference = rpkg.learn_robust(pb, demos, RobustOptions(sigma=1e-4, one_step_start=False))
    if poor == np.inf:
        assert calls == [True]
    else:
        assert calls[0] is True and len(calls) >= 2 and not any(calls[1:])
    np.testing.assert_allclose(res.theta_vector, reference.theta_vector, rtol=0, atol=1e-4)


def test_attempts_defer_poor_one_step_starts_and_are_made_lazily(monkeypatch) -> None:
    """``_attempts``: the fixed point from the best start first; then each fallback's
    Levenberg–Marquardt one-step in the given order, made only when reached; a start above
    ``POOR_START × samples`` waits until every start below it was tried, lowest misfit first;
    the last attempt is flagged."""
    import types

    from ikkt.learning.robust.state import FitState

    made: list[tuple[str, bool]] = []
    misfit = {("best", True): 50.0, ("a", False): 1.0, ("b", False): 30.0, ("c", False): 20.0}

    def fake(setup, state, fixed_point=True):  # type: ignore[no-untyped-def]
        name = state.lins[0]
        made.append((name, fixed_point))
        red = types.SimpleNamespace(misfit=misfit[name, fixed_point])
        return FitState(state.theta, state.lins, [red], [], exact=False)

    monkeypatch.setattr(rmulti, "fit_one_step", fake)
    monkeypatch.setattr(rmulti, "POOR_START", 1.0)  # bound: 10 samples
    opt = RobustOptions()
    setup = types.SimpleNamespace(
        opt=opt, data=[types.SimpleNamespace(x=np.zeros((5, 2)), compared=10)]
    )
    st = {k: FitState(np.ones(2) / 2, [k], [], []) for k in ("best", "a", "b", "c")}
    gen = rmulti._attempts(setup, st["best"], [st["a"], st["b"], st["c"]], [])  # type: ignore[arg-type]
    first = next(gen)
    assert made == [("best", True), ("a", False)]  # the poor fixed point waits; "a" is tried
    assert first[0].lins == ["a"] and first[1:] == (False, False)
    rest = list(gen)
    assert [a[0].lins[0] for a in rest] == ["c", "b", "best"]  # deferred by misfit
    assert [a[1] for a in rest] == [False, False, True]
    assert [a[2] for a in rest] == [False, False, True]
    # without the one-step start: the given states, the last flagged
    setup.opt = RobustOptions(one_step_start=False)
    plain = list(rmulti._attempts(setup, st["best"], [st["a"], st["b"]], []))  # type: ignore[arg-type]
    assert [(a[0].lins[0], a[1], a[2]) for a in plain] == [("a", False, False), ("b", False, True)]


def test_a_one_step_start_that_fails_is_skipped(monkeypatch) -> None:
    """A one-step start whose computation raises (a saddle at its θ: σ = 1e-2 on box-slide)
    is not an attempt: its error is recorded and the next start's one-step is made."""
    import types

    from ikkt.learning.robust.state import FitState

    def fake(setup, state, fixed_point=True):  # type: ignore[no-untyped-def]
        if state.lins[0] == "best":
            raise LearningError("the Lagrangian Hessian is far from positive definite")
        return FitState(state.theta, state.lins, [types.SimpleNamespace(misfit=1.0)], [])

    monkeypatch.setattr(rmulti, "fit_one_step", fake)
    setup = types.SimpleNamespace(
        opt=RobustOptions(), data=[types.SimpleNamespace(x=np.zeros((5, 2)), compared=10)]
    )
    st = {k: FitState(np.ones(2) / 2, [k], [], []) for k in ("best", "a")}
    failures: list[LearningError] = []
    got = list(rmulti._attempts(setup, st["best"], [st["a"]], failures))  # type: ignore[arg-type]
    assert [(a[0].lins[0], a[1], a[2]) for a in got] == [("a", False, True)]
    assert len(failures) == 1 and "positive definite" in str(failures[0])


def test_learn_robust_survives_a_failing_one_step_start(noisy_box, monkeypatch) -> None:
    """The fixed point's one-step start raising does not end learn_robust (it did): the
    ranked starts' one-steps follow and reach the θ of the fit without one-step starts."""
    import ikkt.learning.robust as rpkg

    pb, demos = noisy_box
    orig = rmulti.fit_one_step

    def failing_first(setup, state, fixed_point=True):  # type: ignore[no-untyped-def]
        if fixed_point:
            raise LearningError("the Lagrangian Hessian is far from positive definite")
        return orig(setup, state, fixed_point)

    monkeypatch.setattr(rmulti, "fit_one_step", failing_first)
    res = rpkg.learn_robust(pb, demos, RobustOptions(sigma=1e-4))
    reference = rpkg.learn_robust(pb, demos, RobustOptions(sigma=1e-4, one_step_start=False))
    np.testing.assert_allclose(res.theta_vector, reference.theta_vector, rtol=0, atol=1e-4)


def test_snap_zeros_removes_rounding_at_the_simplex_bound() -> None:
    """Entries below 1e-12 of the largest are 0 in the result (renormalised); others keep
    their ratios; an all-zero θ is returned as it is."""
    theta = np.array([2e-14, 0.6, 0.0, 0.4 - 2e-14, 3e-13])
    out = rjudge.snap_zeros(theta)
    assert out[0] == 0.0 and out[2] == 0.0 and out[4] == 0.0
    assert out.sum() == pytest.approx(1.0, abs=1e-15)
    assert out[1] / out[3] == pytest.approx(theta[1] / theta[3], rel=1e-14)
    np.testing.assert_array_equal(rjudge.snap_zeros(np.zeros(3)), np.zeros(3))
    keep = np.array([1e-11, 1.0 - 1e-11])
    np.testing.assert_array_equal(rjudge.snap_zeros(keep), keep / keep.sum())


def test_trials_are_rejected_once_the_partial_misfit_reaches_the_current_one(
    noisy_box, monkeypatch
) -> None:
    """A trial θ stops at the first demonstration whose running misfit reaches the bound (the
    decision the full sum would give), in the main loop's Newton solves and in the one-step
    start's reductions alike; a bound above the total changes nothing."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    theta = setup.fit / setup.fit.sum()
    calls = _count_calls(monkeypatch, rfit, "demo_reduction")
    reds, _ = rfit._solve_all(setup, theta, states, 1e-9)
    total = sum(r.misfit for r in reds)
    calls.clear()
    bound = reds[0].misfit + 0.5 * reds[1].misfit
    with pytest.raises(rstart.TrialRejected, match=r"after 2 of 4 demonstrations"):
        rfit._solve_all(setup, theta, states, 1e-9, reject_above=bound)
    assert len(calls) == 2
    again, _ = rfit._solve_all(setup, theta, states, 1e-9, reject_above=1.0001 * total)
    assert [r.misfit for r in again] == [r.misfit for r in reds]

    lins = [s.lin for s in states]
    one, _ = rstart.reduce_all(pb, lins, setup.data, theta, None, setup.settings)
    with pytest.raises(rstart.TrialRejected, match=r"after 1 of 4"):
        rstart.reduce_all(
            pb, lins, setup.data, theta, None, setup.settings, reject_above=one[0].misfit
        )


def test_line_search_trials_are_judged_without_jacobians(noisy_box) -> None:
    """The values-only merit of a trial point equals the merit of the full linearisation there,
    bit for bit, and the accepted point's linearisation (completed from the trial's values)
    matches a fresh one."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    d, st = setup.data[0], states[0]
    x = st.lin.x + 0.5 * st.sol.dx
    full = linearise(pb, d, x, (st.lin, st.sol), setup.settings)
    ev = radapter.evaluate(pb, x, d.env, d.prefix, jacobians=False)
    costs, violation = rterms.merit_parts(pb, ev)
    assert np.array_equal(costs, full.param_costs)
    assert violation == full.violation_l1
    done = linearise(pb, d, x, (st.lin, st.sol), setup.settings, trial=ev)
    assert np.allclose(done.M, full.M, rtol=0, atol=1e-12 * np.max(np.abs(full.M)))
    assert np.allclose(done.Hj, full.Hj, rtol=0, atol=1e-10 * np.max(np.abs(full.Hj)))
    assert np.array_equal(done.cand, full.cand)


class _Cycled(Exception):
    pass


def _reference_active_set(lin, H, theta, act, verified, n, st, check_minimum=True):  # type: ignore[no-untyped-def]
    """The active-set loop without the cycle shortcut: every allowed iteration is run."""
    N = H.shape[1]
    grad = 2.0 * (lin.M @ theta)
    act = act.copy()
    for it in range(st.max_active_set):
        if verified is None or np.any(act & ~verified):
            act = rdemo._independent(lin.jc, act, st.rank_tol)
        idx = np.flatnonzero(act)
        kkt = rdemo.SaddleFactor(H, lin.jc.take(idx), n, check_minimum)
        z = kkt.solve(np.concatenate([-grad, -lin.c[idx]])[:, None])[:, 0]
        dx, lam = z[:N], np.zeros(lin.c.size)
        lam[idx] = z[N:]
        lin_c = lin.c + lin.jc.matvec(dx)
        scale = max(float(np.max(np.abs(lam), initial=0.0)), 1e-300)
        drop = act & lin.inequality & (lam < -st.multiplier_tol * scale)
        add = ~act & lin.inequality & (lin_c > st.feasibility_tol)
        if not (np.any(drop) or np.any(add)) or it == st.max_active_set - 1:
            break
        if np.any(drop):
            act[np.flatnonzero(drop)[np.argmin(lam[drop])]] = False
        act |= add
    return kkt, dx, lam, act


def test_a_cycling_active_set_returns_what_the_iteration_limit_would(monkeypatch, caplog) -> None:
    """Box-slide with the 7 candidates (T = 20, σ = 1e-3, draw 2) has QP steps whose active
    set cycles; the loop stops at the first repeated set and returns the outcome of the last
    allowed iteration, as running all of them does (bit for bit), after fewer factorisations."""
    task = bench.tasks(True, ["box-slide+candidates"])[0]
    noisy = add_noise(task.demos, 1e-3, np.random.default_rng(2))
    orig = rdemo._active_set_step
    factored = _count_calls(monkeypatch, rdemo.SaddleFactor, "__init__")

    def watched(*args, **kwargs):  # type: ignore[no-untyped-def]
        caplog.clear()
        factored.clear()
        out = orig(*args, **kwargs)
        if any("cycles" in r.getMessage() for r in caplog.records):
            raise _Cycled(args, out, len(factored))
        return out

    monkeypatch.setattr(rdemo, "_active_set_step", watched)
    with caplog.at_level("DEBUG", logger="ikkt.learning.robust.demo"):
        with pytest.raises(_Cycled) as found:
            rb.learn_robust(task.problem, noisy, RobustOptions())
    args, (_, dx, lam, act), shortcut = found.value.args
    factored.clear()
    _, dx_ref, lam_ref, act_ref = _reference_active_set(*args)
    assert np.array_equal(dx, dx_ref) and np.array_equal(lam, lam_ref)
    assert np.array_equal(act, act_ref)
    assert shortcut < len(factored) == args[6].max_active_set


def test_newton_reduces_only_its_last_step(noisy_box, monkeypatch) -> None:
    """A Newton solve of several steps computes the sensitivities once, for its last step, and
    that reduction equals :func:`reduce_at` at the final linearisation."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    d, st = setup.data[0], states[0]
    theta = setup.fit / setup.fit.sum()
    calls = _count_calls(monkeypatch, rdemo, "_sensitivities")
    red, out = demo_reduction(pb, d, theta, st, setup.settings, 1e-12, 30, True, True)
    assert out.lin.count >= 3 and len(calls) == 1  # several linearisations, one reduction
    ref, sol = rdemo.reduce_at(out.lin, d, theta, pb.n, None, setup.settings, fisher=True)
    assert np.array_equal(red.R, ref.R) and red.misfit == ref.misfit
    assert np.array_equal(red.fisher, ref.fisher) and np.array_equal(out.sol.dlam, sol.dlam)


def test_banded_stack_matvec_equals_the_dense_products() -> None:
    """``H_j v`` from the column-stored stack equals the dense symmetric products."""
    rng = np.random.default_rng(3)
    p, b1, N = 4, 5, 23
    Hj = rng.standard_normal((p, b1, N))
    Hj[:, np.arange(b1)[:, None] + np.arange(N)[None, :] >= N] = 0.0  # outside the matrix
    v = rng.standard_normal(N)
    dense = np.zeros((p, N, N))
    for j in range(p):
        for d in range(b1):
            i = np.arange(N - d)
            dense[j, i + d, i] = dense[j, i, i + d] = Hj[j, d, : N - d]
    columns = np.ascontiguousarray(Hj.transpose(0, 2, 1))
    got = rkkt.banded_stack_matvec(columns, v)
    assert np.allclose(got, (dense @ v).T, rtol=0, atol=1e-12)


def test_fixed_point_stops_after_patience_iterations_without_a_new_lowest(
    noisy_box, monkeypatch
) -> None:
    """From a start of misfit 1e6, iterates of misfits 5e5, 4e5, 6e5, 7e5, 8e5 (and 1e5 if it
    went on) stop after the third without a new lowest (PATIENCE), with the θ of 4e5."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    theta = setup.fit / setup.fit.sum()
    reds = [
        rdemo.reduce_at(s.lin, d, theta, pb.n, s.sol, setup.settings)[0]
        for s, d in zip(states, setup.data, strict=True)
    ]
    reds = [dataclasses.replace(r, misfit=1e6 / len(reds)) for r in reds]
    start = FitState(theta, [s.lin for s in states], reds, [s.sol for s in states])
    misfits = iter([1e6, 5e5, 4e5, 6e5, 7e5, 8e5, 1e5, 1e5])  # the start's frozen model first
    thetas = []
    orig = rstart.reduce_all

    def scripted(*args, **kwargs):  # type: ignore[no-untyped-def]
        out, sols = orig(*args, **kwargs)
        f = next(misfits)
        thetas.append(args[3])
        return [dataclasses.replace(r, misfit=f / len(out)) for r in out], sols

    monkeypatch.setattr(rstart, "reduce_all", scripted)
    monkeypatch.setattr(rstart, "_jumps_to_vertex", lambda a, b: False)
    got = rstart._one_step_fixed_point(
        dataclasses.replace(setup, opt=RobustOptions(start_tol=1e-9)), start
    )
    assert len(thetas) == 3 + rstart.PATIENCE  # the start's frozen model, then 5 iterates
    assert np.array_equal(got.theta, thetas[2])


def test_ranking_evaluates_only_what_decides_the_best_start(noisy_box, monkeypatch) -> None:
    """A start whose running misfit reaches the best complete one is pending (not solved
    for the other demonstrations); asking for the full ranking evaluates it and gives the
    order, reductions and solutions that evaluating every start at once gives."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    lins = [s.lin for s in states]
    starts, _, _ = rstart.starting_points(
        [pb] * len(demos), demos, setup.opt, setup.noise, setup.fit
    )
    full = []
    for th in starts:  # every start at once, in full
        reds, _ = rstart.reduce_all(pb, lins, setup.data, th, None, setup.settings, fisher=True)
        full.append(sum(r.misfit for r in reds))
    assert full[0] < min(full[1:])  # plain's start is the best here
    calls = _count_calls(monkeypatch, rstart, "qp_step")
    ranking = rstart.reduce_start(pb, lins, setup.data, starts, setup.settings)
    assert ranking.best[2] is starts[0]
    assert len(ranking.pending) == 2 and len(calls) < 3 * len(demos)
    assert len(ranking.evaluated()) == 1
    order = ranking.ranked()
    assert not ranking.pending
    assert [r[2] for r in order] == [starts[i] for i in np.argsort(full, kind="stable")]
    for reds, _, th in order:
        ref, _ = rstart.reduce_all(pb, lins, setup.data, th, None, setup.settings, fisher=True)
        assert [r.misfit for r in reds] == [r.misfit for r in ref]


def test_levenberg_marquardt_does_not_repeat_a_rejected_step() -> None:
    """While the damping is far below its scale the step does not change: a trial that
    repeats the rejected one (to ``SAME_STEP`` of its length) is not evaluated, and the
    damping goes on rising in Nielsen's sequence until the step is a different one."""
    from ikkt.learning.robust import lm as rlm
    from ikkt.learning.robust.demo import DemoReduction

    rng = np.random.default_rng(1)
    R = np.triu(rng.normal(size=(3, 3))) + 3.0 * np.eye(3)
    red = DemoReduction(R, np.full((3, 3), np.nan), np.full(3, 1e6), 10.0, 0.0, 0)
    theta = np.ones(3) / 3
    tried: list[np.ndarray] = []

    def evaluate(th: np.ndarray, decrease: float) -> tuple[float, None]:
        tried.append(th)
        return (np.inf if len(tried) < 3 else 0.0), None

    step = rlm.lm_step([red], np.arange(3), theta, 1e3, 1e-12, 2.0, 0.0, evaluate)
    assert step.status == "accepted" and len(tried) == 3
    for a, b in zip(tried[:-1], tried[1:], strict=True):  # every evaluated step is new
        assert np.max(np.abs(b - a)) > rlm.SAME_STEP * np.max(np.abs(a - theta))
    assert step.mu_tried > 1e-12 * 2.0 ** (2 * 3)  # skipped trials raised the damping


def test_fallbacks_evaluate_pending_starts_only_when_reached(noisy_box) -> None:
    """The fit's fallbacks (plain's θ first, then the others in ranked order) give their first
    item without evaluating the pending starts; asking for the next one, or the length,
    evaluates them, and the order is plain's θ then the rest by misfit."""
    pb, demos = noisy_box
    setup, states = _setup(pb, demos)
    lins = [s.lin for s in states]
    starts, _, _ = rstart.starting_points(
        [pb] * len(demos), demos, setup.opt, setup.noise, setup.fit
    )
    ranking = rstart.reduce_start(pb, lins, setup.data, starts, setup.settings)
    assert len(ranking.pending) == 2
    fallbacks = rmulti._Fallbacks(setup, lins, ranking, starts[0])
    assert fallbacks[0].theta is starts[0] and len(ranking.pending) == 2
    assert rmulti._has(fallbacks, 1) and not ranking.pending
    misfit = {id(r[2]): sum(x.misfit for x in r[0]) for r in ranking.ranked()}
    rest = [fallbacks[k].theta for k in range(1, len(fallbacks))]
    assert len(fallbacks) == 3 and [misfit[id(th)] for th in rest] == sorted(
        misfit[id(th)] for th in rest
    )


def test_a_start_on_unfitted_parameters_only_becomes_uniform_over_the_fitted() -> None:
    """A start whose only weighted parameter is not fitted (unidentifiable) was divided by
    its zero sum: θ = NaN, and the fit ended in "x contains NaN"."""
    from types import SimpleNamespace

    setup = SimpleNamespace(fit=np.array([False, True, True]))
    state = rmulti._start_state(setup, [], ([], [], np.array([1.0, 0.0, 0.0])), exact=False)  # type: ignore[arg-type]
    np.testing.assert_array_equal(state.theta, [0.0, 0.5, 0.5])
    state = rmulti._start_state(setup, [], ([], [], np.array([0.5, 0.25, 0.25])), exact=False)  # type: ignore[arg-type]
    np.testing.assert_array_equal(state.theta, [0.0, 0.5, 0.5])
