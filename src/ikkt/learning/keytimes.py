"""Key-time discovery: the contact step (or any named key time) of each demonstration.

A *key-time problem* is a factory ``build(t) → MotionProblem``: the problem with its key time
(e.g. box sliding's contact step ``C``) at ``t``. Every candidate problem has the same horizon,
time step, order, prefix and parameters, and its terms are the same features (same names) at
times that depend on ``t`` ("pos C" at ``t``, "contact" from ``t+1`` to ``T``, ...).

For each demonstration ``d`` and candidate ``t`` the inverse KKT loss (paper eq. 12)
``L_d(t; θ) = θᵀ Q_d(t) θ`` measures how well problem ``t`` explains the demonstration.
:func:`scan_key_times` minimises ``Σ_d L_d(t_d; θ)`` over θ ∈ Δ and one ``t_d`` per
demonstration by alternation: θ from the demonstrations at their current key times (a p×p QP),
then each ``t_d`` as the argmin of its loss profile at that θ, until nothing changes. The start
is the candidate each demonstration prefers on its own (its θ-minimised relative loss).

Structure reuse: per demonstration the features are evaluated **once**, in a *superset*
problem whose every term holds the union of its time steps over all candidates; a candidate
then takes its terms' rows from that evaluation and only re-assembles its KKT system
(``M``, the active rows, the banded projection and a p-column QR; no kinematics, no feature
Jacobians). The candidate problems themselves are built once per candidate, not per demo.

Noise: the loss is the plain inverse KKT loss (what the paper's formulation gives). Noise ε on
the joints adds ``H ε`` to every candidate's residual (H the Lagrangian Hessian, ∝ 1/τ⁴ for an
acceleration cost): it raises the whole profile roughly equally, so the gap between the true
key time and its neighbours shrinks as σ grows; :attr:`KeyTimeProfile.confidence` reports that
gap. The learner of the final θ is pluggable (``learner``), e.g. a robust learner; with one, key
times that the constraints leave open (a via point's step) are refined by the demonstrations'
likelihood (:mod:`.keylikelihood`), and a key time no criterion determines is reported
(:attr:`KeyTimeResult.warnings`, :mod:`.keyprofile`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..demos import Demonstration
from ..errors import InvalidInputError, LearningError
from ..problem import MotionProblem, Term
from ..scaling import term_scale_normaliser
from .identifiability import excitation_analysis
from .keylikelihood import Likelihood, refine_key_times, unexplained_warning
from .keyprofile import (
    Criterion,
    KeyTimeProfile,
    scan_profiles,
    undetermined_warning,
    with_key_time_note,
)
from .keyscan import (
    CandidatePlan,
    DemoScan,
    constraint_superset,
    feasible_mask,
    plan_candidate,
    superset_problem,
    violations,
)
from .keyspec import KeyTime
from .kkt import qr_r
from .multi import MultiLearner, multi_learner, theta_of
from .options import LearnOptions
from .qp import simplex_qp

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
#: ``t → MotionProblem`` with its key time at ``t``
ProblemFactory = Callable[[int], MotionProblem]


@dataclass(frozen=True)
class KeyTimeOptions:
    """Settings of :func:`scan_key_times`.

    Attributes:
        candidates: key times to try (each in ``1..T``); ``None``: every ``t`` in ``1..T`` the
            factory accepts (it raises :class:`ikkt.InvalidInputError` for the others).
        learn_options: inverse KKT settings (active set tolerance, projection, ...).
        rounds: largest number of alternations θ ↔ key times (≥ 1).
        violation_tol: a candidate whose constraints the demonstration violates by more than
            this [the features' units] is infeasible for it (the KKT conditions include primal
            feasibility; the loss is reported but the candidate is not chosen); ``None``: the
            learn options' ``constraint_tol``; ``inf``: no filter.
        profile: ``"feasible"`` (default): the loss is computed at the feasible candidates
            only (every candidate's constraints are checked first, values only, once per
            demonstration; the Jacobians are evaluated at the feasible candidates' steps), the
            others' loss is NaN; ``"all"``: the loss at every candidate (the full profile;
            the superset then holds every candidate's steps, which costs a few learnings).
        refine: ``"auto"`` (default): when the learner's result is a robust learner's (it
            has a noise model) and not exact, and some demonstration has more than one
            feasible candidate, the key times are refined by the demonstrations' likelihood
            (:mod:`ikkt.learning.keylikelihood`: the robust learner's criterion, one forward
            solve per demonstration and scored candidate); ``"likelihood"``: also with other
            learners (noise estimated from differences); ``"none"``: the inverse KKT loss
            decides.
        window: candidates either side of each key time re-scored in the likelihood
            refinement's later rounds (its first round scores every feasible candidate).
        min_confidence: with the inverse KKT loss, a key time whose runner-up is within
            ``1/(1 − min_confidence)`` of its loss (``confidence`` below this) is reported
            as not determined (the likelihood uses a χ² test instead).
    """

    candidates: tuple[int, ...] | None = None
    learn_options: LearnOptions | None = None
    rounds: int = 5
    violation_tol: float | None = None
    profile: Literal["feasible", "all"] = "feasible"
    refine: Literal["auto", "likelihood", "none"] = "auto"
    window: int = 3
    min_confidence: float = 0.5

    def __post_init__(self) -> None:
        if self.profile not in ("feasible", "all"):
            raise InvalidInputError(
                f"KeyTimeOptions.profile must be 'feasible' or 'all', got {self.profile!r}"
            )
        if self.refine not in ("auto", "likelihood", "none"):
            raise InvalidInputError(
                f"KeyTimeOptions.refine must be 'auto', 'likelihood' or 'none', got {self.refine!r}"
            )
        if not isinstance(self.window, int) or self.window < 1:
            raise InvalidInputError(
                f"KeyTimeOptions.window must be an integer ≥ 1, got {self.window}"
            )
        if not 0.0 < self.min_confidence < 1.0:
            raise InvalidInputError(
                f"KeyTimeOptions.min_confidence must be in (0, 1), got {self.min_confidence}"
            )


@dataclass
class KeyTimeResult:
    """What :func:`scan_key_times` finds.

    Attributes:
        found: the key time of each demonstration.
        profiles: each demonstration's loss profile.
        theta: the learned θ by name (from ``learner`` at the found key times).
        learned: the learner's result (a :class:`LearnResult` for the default learner).
        problems: each demonstration's problem at its found key time.
        rounds: alternations used.
        scan_seconds: time of the scan (evaluations, candidate systems, alternation).
        learn_seconds: time of the final learning at the found key times (with the
            likelihood refinement: every learning).
        criterion: what chose the key times: ``"kkt"`` (the inverse KKT loss) or
            ``"likelihood"`` (refined by the demonstrations' likelihood,
            ``KeyTimeOptions.refine``).
        kkt_found: the inverse KKT loss's key times (before the refinement).
        warnings: what the scan warns about (also logged): a key time some demonstrations
            do not determine, naming them and the candidates that fit as well; with a robust
            learner its result's verdict starts with it.
        refine_seconds: time of the likelihood refinement's forward solves and learnings.
        solves: forward solves of the likelihood refinement.
    """

    found: list[int]
    profiles: list[KeyTimeProfile]
    theta: dict[str, float]
    learned: object
    problems: list[MotionProblem]
    rounds: int
    scan_seconds: float
    learn_seconds: float
    criterion: Criterion = "kkt"
    kkt_found: list[int] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    refine_seconds: float = 0.0
    solves: int = 0


class KeyedProblem:
    """A problem whose key-time terms move: ``keyed(t)`` is the problem with the key at ``t``.

    Built from a problem with its key time at ``reference`` and a :class:`KeyTime` that names
    the moving terms. Candidates are re-assembled from the problem's own features (no feature is
    rebuilt); :meth:`terms_at` gives a candidate's terms without building a problem at all
    (what :func:`scan_key_times` uses). Terms not named in ``key`` keep their times.

    Args:
        problem: the problem with its key time at ``reference``.
        key: which terms move, and how.
        reference: the key time of ``problem``, in ``1..T``.

    Raises:
        InvalidInputError: ``reference`` outside the horizon, an unknown term name, or a term
            whose times do not have the declared form (one step; ``…..T``; ``1..…``).
            :meth:`terms_at` and calls raise it for a ``t`` that puts a term outside ``1..T``.
    """

    def __init__(self, problem: MotionProblem, key: KeyTime, reference: int) -> None:
        T = problem.T
        if not isinstance(reference, (int, np.integer)) or not 1 <= reference <= T:
            raise InvalidInputError(
                f"key time {key.name}={reference!r} is outside the horizon 1..{T}"
            )
        self.problem, self.key, self.reference = problem, key, int(reference)
        self.rules: dict[str, tuple[str, int]] = {}
        for form, names in (("at", key.at), ("after", key.after), ("before", key.before)):
            for name in names:
                self.rules[name] = (form, _offset(problem.term(name), form, self.reference, T))

    def _times(self, term: Term, t: int) -> NDArray[np.intp]:
        T = self.problem.T
        if term.name not in self.rules:
            return term.times
        form, off = self.rules[term.name]
        lo, hi = {"at": (t + off, t + off), "after": (t + off, T), "before": (1, t + off)}[form]
        if not 1 <= lo <= hi <= T:
            raise InvalidInputError(
                f"key time {self.key.name}={t} puts term {term.name!r} at steps {lo}..{hi}, "
                f"outside the horizon 1..{T}"
            )
        return np.arange(lo, hi + 1, dtype=np.intp)

    def _check(self, t: int) -> int:
        T = self.problem.T
        if not isinstance(t, (int, np.integer)) or isinstance(t, bool) or not 1 <= t <= T:
            raise InvalidInputError(f"key time {self.key.name}={t!r} is outside the horizon 1..{T}")
        return int(t)

    def terms_at(self, t: int) -> list[Term]:
        """The problem's terms with the key time at ``t`` (cheap copies; same features)."""
        t = self._check(t)
        out = []
        for term in self.problem.terms:
            ts = self._times(term, t)
            if ts is term.times:
                out.append(term)
                continue
            norm = (
                term.normaliser
                if term.scale is None
                else term_scale_normaliser(term.scale, ts.size)
            )
            if term.basis is not None:
                term.basis.check(ts, term.name)
            out.append(replace(term, times=ts, normaliser=norm, times_spec=None))
        return out

    def __call__(self, t: int) -> MotionProblem:
        """The problem with the key time at ``t`` (a new :class:`MotionProblem`)."""
        t = self._check(t)
        src = self.problem
        pb = MotionProblem(src.robot, src.T, src.tau, src.order, prefix=src.prefix, name=src.name)
        for term in src.terms:
            ts = self._times(term, t).tolist()
            if term.kind == "cost":
                pb.add_cost(
                    term.feature,
                    ts,
                    param=term.param,
                    weight=term.weight,
                    name=term.name,
                    scaling="none",
                    scale=term.scale,
                    basis=term.basis,
                )
            elif term.kind == "eq":
                pb.add_eq(term.feature, ts, name=term.name)
            else:
                pb.add_ineq(term.feature, ts, name=term.name)
        return pb


def _offset(term: Term, form: str, ref: int, T: int) -> int:
    ts = [int(t) for t in term.times]
    contiguous = ts == list(range(ts[0], ts[-1] + 1))
    if form == "at" and len(ts) == 1:
        return ts[0] - ref
    if form == "after" and contiguous and ts[-1] == T:
        return ts[0] - ref
    if form == "before" and contiguous and ts[0] == 1:
        return ts[-1] - ref
    want = {"at": "one time step", "after": "steps from some t to T", "before": "steps 1..t"}
    raise InvalidInputError(
        f"term {term.name!r} is declared '{form}' the key time but its times are "
        f"{ts[0]}..{ts[-1]} ({len(ts)} steps); '{form}' needs {want[form]}"
    )


def scan_key_times(
    build: ProblemFactory | KeyedProblem,
    demos: Sequence[Demonstration],
    options: KeyTimeOptions | None = None,
    learner: MultiLearner | None = None,
) -> KeyTimeResult:
    """Find each demonstration's key time, then learn θ with the found times (module doc).

    Args:
        build: a :class:`KeyedProblem` (fast: candidates without building problems), or any
            ``t → MotionProblem`` with the key time at ``t`` (a problem per candidate).
        demos: the demonstrations (each fits the candidate problems' horizon and environment).
        options: candidates and settings (:class:`KeyTimeOptions`).
        learner: ``(problems, demos) → LearnResult or θ`` for the final θ (default: plain
            inverse KKT, :func:`ikkt.learning.multi.learn_multi`).

    Raises:
        InvalidInputError: a candidate outside ``1..T``, the factory rejecting a given
            candidate, candidate problems of different horizon/parameters, or ``rounds < 1``.
        LearningError: no demonstrations, or no candidate explains a demonstration.
    """
    opt = options or KeyTimeOptions()
    lopt = opt.learn_options or LearnOptions()
    if not isinstance(opt.rounds, int) or opt.rounds < 1:
        raise InvalidInputError(f"KeyTimeOptions.rounds must be an integer ≥ 1, got {opt.rounds}")
    ds = list(demos)
    if not ds:
        raise LearningError("scan_key_times: no demonstrations given")
    t0 = time.perf_counter()
    cands, cand_terms, ref = candidate_terms(build, opt.candidates)
    tol = lopt.constraint_tol if opt.violation_tol is None else opt.violation_tol
    names = ref.parameters
    R, gram, feasible = _demo_systems(ref, cand_terms, ds, lopt, tol, opt.profile)
    idx, theta, rounds = _alternate(names, R, gram, feasible, lopt, opt.rounds)
    lik = Likelihood(build, cands, ds, feasible)
    kkt_found = [int(cands[j]) for j in idx]
    scan_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    learn_at = _learner_at(learner or multi_learner(lopt), lik, ds)
    learned = learn_at(idx)
    learn_s = time.perf_counter() - t1
    refined = refine_key_times(opt.refine, lik, learn_at, ref, idx, learned, opt.rounds, opt.window)
    if refined is not None:
        idx, learned = refined.idx, refined.learned
        theta = theta_of(learned, ref)
    refine_s = time.perf_counter() - t1 - learn_s
    profiles = scan_profiles(
        [d.name for d in ds],
        cands,
        R,
        feasible,
        theta,
        opt.min_confidence,
        None if refined is None else (refined.chi2, idx, [lik.values(i) for i in range(len(ds))]),
    )
    key = build.key.name if isinstance(build, KeyedProblem) else "t"
    found = [int(cands[j]) for j in idx]
    warned = undetermined_warning(key, profiles) or unexplained_warning(key, refined, lik, found)
    if warned is not None:
        log.warning("%s", warned)
        learned = with_key_time_note(learned, warned)
    th = theta_of(learned, ref)
    return KeyTimeResult(
        found=found,
        profiles=profiles,
        theta=dict(zip(names, map(float, th), strict=True)),
        learned=learned,
        problems=[lik.problem(int(j)) for j in idx],
        rounds=rounds,
        scan_seconds=scan_s,
        learn_seconds=learn_s + (0.0 if refined is None else refine_s),
        criterion="kkt" if refined is None else "likelihood",
        kkt_found=kkt_found,
        warnings=[] if warned is None else [warned],
        refine_seconds=0.0 if refined is None else refine_s,
        solves=0 if refined is None else refined.solves,
    )


def _demo_systems(
    ref: MotionProblem,
    cand_terms: list[list[Term]],
    ds: list[Demonstration],
    lopt: LearnOptions,
    tol: float,
    profile: str,
) -> tuple[list[list[Array]], list[list[Array]], list[NDArray[np.bool_]]]:
    """Per demonstration and candidate: ``R``, ``4MᵀM`` (NaN where not computed) and the
    feasibility mask. Constraints are screened first (values only); the superset of the
    candidates to compute is evaluated once per demonstration (and built once per set)."""
    names = ref.parameters
    p = len(names)
    con_sup = constraint_superset(ref, cand_terms)
    cache: dict[tuple[int, ...], tuple[MotionProblem, list[CandidatePlan]]] = {}
    R: list[list[Array]] = []
    gram: list[list[Array]] = []
    feasible = []
    for d in ds:
        ok = feasible_mask(violations(ref, cand_terms, d, con_sup), tol, d.name)
        every = range(len(cand_terms))
        todo = tuple(int(i) for i in (every if profile == "all" else np.flatnonzero(ok)))
        if todo not in cache:
            sup = superset_problem(ref, [cand_terms[i] for i in todo])
            cache[todo] = (sup, [plan_candidate(sup, cand_terms[i], names) for i in todo])
        sup, plans = cache[todo]
        r_d, g_d = DemoScan(sup, ref, d, lopt).systems(plans)
        R.append([np.full((p, p), np.nan) for _ in every])
        gram.append([np.full((p, p), np.nan) for _ in every])
        for k, i in enumerate(todo):
            R[-1][i], gram[-1][i] = r_d[k], g_d[k]
        feasible.append(ok)
    return R, gram, feasible


def _learner_at(
    learn: Callable[..., object], lik: Likelihood, ds: list[Demonstration]
) -> Callable[[IntArray], object]:
    """``learn`` at key-time indices: the candidates' problems, one per demonstration."""
    return lambda ix: learn([lik.problem(int(j)) for j in ix], ds)


def candidate_terms(
    build: ProblemFactory | KeyedProblem, candidates: Sequence[int] | None
) -> tuple[IntArray, list[list[Term]], MotionProblem]:
    """The candidate key times, each one's terms, and a reference problem.

    Raises:
        InvalidInputError: a given candidate outside ``1..T`` or refused by the factory; no
            candidate at all; candidate problems that differ in horizon, time step, order,
            robot or parameters.
    """
    if isinstance(build, KeyedProblem):
        ref = build.problem
        at: Callable[[int], list[Term]] = build.terms_at
    else:
        ref = _reference(build, candidates)

        def at(t: int) -> list[Term]:
            pb = build(t)
            if not isinstance(pb, MotionProblem):
                raise InvalidInputError(
                    f"the key-time factory must return a MotionProblem, got {type(pb).__name__}"
                )
            _check_compatible(ref, pb)
            return pb.terms

    if candidates is None:
        out = []
        for t in range(1, ref.T + 1):
            try:
                out.append((t, at(t)))
            except InvalidInputError:
                continue
        if not out:
            raise InvalidInputError("the key-time factory accepts no time step in 1..T")
    else:
        given = sorted({int(t) for t in candidates})
        if not given:
            raise InvalidInputError("KeyTimeOptions.candidates is empty; give key times in 1..T")
        for t in given:
            if not 1 <= t <= ref.T:
                raise InvalidInputError(f"key time candidate {t} is outside the horizon 1..{ref.T}")
        out = [(t, at(t)) for t in given]
    return np.array([t for t, _ in out], dtype=np.intp), [ts for _, ts in out], ref


def _reference(build: ProblemFactory, candidates: Sequence[int] | None) -> MotionProblem:
    """A first problem from the factory (a given candidate, else the first ``t`` it accepts)."""
    tries = list(candidates)[:1] if candidates else list(range(1, 6))
    for t in tries:
        try:
            pb = build(int(t))
        except InvalidInputError:
            if candidates:
                raise
            continue
        if isinstance(pb, MotionProblem):
            return pb
        raise InvalidInputError(
            f"the key-time factory must return a MotionProblem, got {type(pb).__name__}"
        )
    raise InvalidInputError(
        "the key-time factory accepts none of t = 1..5; give KeyTimeOptions.candidates"
    )


def _check_compatible(a: MotionProblem, b: MotionProblem) -> None:
    same = (
        a.T == b.T
        and a.tau == b.tau
        and a.order == b.order
        and a.n == b.n
        and np.array_equal(a.prefix, b.prefix)
        and a.robot.same_model(b.robot)
    )
    if not same:
        raise InvalidInputError(
            "the key-time candidates' problems differ in horizon, time step, order, prefix or "
            "robot: only the key time may change between them"
        )
    if a.parameters != b.parameters:
        raise InvalidInputError(
            f"the key-time candidates' parameters differ: {list(a.parameters)} vs "
            f"{list(b.parameters)}"
        )


def _alternate(
    names: Sequence[str],
    R: list[list[Array]],
    gram: list[list[Array]],
    feasible: list[NDArray[np.bool_]],
    opt: LearnOptions,
    rounds: int,
) -> tuple[IntArray, Array, int]:
    """Alternate θ (simplex QP) and per-demo argmins, from each demo's own preference."""
    idx = np.array(
        [_own_choice(names, R[i], gram[i], feasible[i], opt) for i in range(len(R))],
        dtype=np.intp,
    )
    theta = np.zeros(len(names))
    used = 0
    for r in range(1, rounds + 1):
        used = r
        theta = _theta_at(
            names,
            [R[i][j] for i, j in enumerate(idx)],
            [gram[i][j] for i, j in enumerate(idx)],
            opt,
        )
        new = np.array(
            [int(np.argmin(_losses(R[i], feasible[i], theta))) for i in range(len(R))],
            dtype=np.intp,
        )
        if np.array_equal(new, idx):
            break
        idx = new
    return idx, theta, used


def _theta_at(
    names: Sequence[str], Rs: list[Array], grams: list[Array], opt: LearnOptions
) -> Array:
    """θ ∈ Δ minimising ``Σ ‖R θ‖²`` over the excited parameters (others 0)."""
    p = len(names)
    R_all = qr_r(np.vstack(Rs))
    Q = R_all.T @ R_all
    g = sum(grams, np.zeros((p, p)))
    reasons, _ = excitation_analysis(names, Q, g, _reporting(opt))
    fit = np.array([j for j in range(p) if names[j] not in reasons], dtype=np.intp)
    theta = np.zeros(p)
    if fit.size == 0:
        return theta
    theta[fit] = np.maximum(simplex_qp(R_all[:, fit]), 0.0)
    return theta / theta.sum()


def _own_choice(
    names: Sequence[str],
    R: list[Array],
    gram: list[Array],
    feasible: NDArray[np.bool_],
    opt: LearnOptions,
) -> int:
    """The candidate a demonstration prefers alone: lowest θ-minimised relative loss."""
    best, best_c = np.inf, -1
    for c, (r, g) in enumerate(zip(R, gram, strict=True)):
        if not feasible[c]:
            continue
        th = _theta_at(names, [r], [g], opt)
        den = float(th @ g @ th)
        rel = float(np.sum((r @ th) ** 2)) / den if den > 0 else np.inf
        if rel < best:
            best, best_c = rel, c
    if best_c < 0:
        raise LearningError("no key-time candidate is feasible for a demonstration")
    return best_c


def _losses(R: list[Array], feasible: NDArray[np.bool_], theta: Array) -> Array:
    """``θᵀQ_d(t)θ`` per candidate, ∞ where infeasible (for the argmin)."""
    out = np.array([float(np.sum((r @ theta) ** 2)) for r in R])
    out[~feasible] = np.inf
    return out


def _reporting(opt: LearnOptions) -> LearnOptions:
    """``opt`` with zero features reported, not raised (a candidate may not excite some)."""
    from dataclasses import replace

    return replace(opt, zero_features="report")
