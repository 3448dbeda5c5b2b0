"""``ikkt learn`` and ``ikkt plan``: θ from demonstrations, and new motions from a model."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

import ikkt
from ikkt import (
    Demonstration,
    LearnedModel,
    LearnOptions,
    LearnResult,
    MotionProblem,
    RefineOptions,
    RobustOptions,
    RobustResult,
    optimize,
    refine_theta,
)
from ikkt.errors import InvalidInputError, LearningError
from ikkt.files import names_a_folder, refuse_overwriting_inputs
from ikkt.learning import RefineResult, violations_warned_once
from ikkt.learning.heldout import Learner, fit_info
from ikkt.learning.learner import learn_quietly
from ikkt.learning.multi import learn_multi, learn_multi_quietly
from ikkt.learning.options import options_in_task_file
from ikkt.learning.refine import checked_starts
from ikkt.learning.robust.options import SIGMA_RANGE
from ikkt.learning.task_fit import target_distance
from ikkt.task import Scene, Task, load_scenes, load_task

from .args import finite_float, nonnegative_float, output_path, positive_float
from .simulated import scene_start
from .workflow import (
    Outcome,
    add_json,
    all_or_nothing,
    command,
    fmt_vec,
    note_size,
    parse_theta,
    split_list,
    theta_for,
)

# ----------------------------------------------------------------------------- learn
#: the estimators of ``ikkt learn``; the default is robust (docs/learning.md, "The default")
ESTIMATORS = ("robust", "plain")
#: what ``ikkt learn`` adds when the robust fit found no optimal motion of the family near the
#: recordings (measured: tests/test_cli_learn_far.py, docs/learning.md)
FAR_NOTE = (
    "the robust fit found no optimal motion of this feature family near the recordings: its "
    "joint-space θ can trade the task for what the features do not model, or be the better "
    "θ; so the θ whose plans of the demonstrations' scenes reproduce their target features "
    "best is kept (ikkt.learning.task_fit.target_distance, in units of each term's scale): "
)


@dataclass
class Learned:
    """What ``ikkt learn`` learned.

    Attributes:
        plain: plain inverse KKT (:func:`ikkt.learn`): identifiability, per-demonstration KKT
            residuals and the model file's provenance.
        robust: the maximum-likelihood fit (:func:`ikkt.learn_robust`), ``None`` with the
            plain estimator or when it failed.
        robust_error: why the robust fit failed (θ is then plain inverse KKT's).

    When the robust fit found no optimal motion of the family near the recordings
    (:attr:`far`) neither θ is the better one in general: ``distances`` holds
    :func:`~ikkt.learning.task_fit.target_distance` of both, and θ is the closer one's.
    ``refinement``: ``--refine``'s trajectory matching from that θ (:func:`refine_learned`);
    when it is kept, θ is its.
    """

    plain: LearnResult
    robust: RobustResult | None = None
    robust_error: str | None = None
    distances: dict[str, float] | None = None
    refinement: Refinement | None = None

    @property
    def far(self) -> bool:
        """The robust fit found no optimal motion of the family near the recordings: not
        explained by noise, and started from the forward solver's motions
        (:attr:`RobustResult.from_forward`) or with a misfit far above the noise (χ²/dof above
        :attr:`RobustOptions.restart_misfit_max`, where the family misses part of the cost)."""
        rob = self.robust
        if rob is None or rob.explained:
            return False
        return rob.from_forward or rob.misfit > RobustOptions().restart_misfit_max

    @property
    def fit(self) -> LearnResult | RobustResult:
        """The fit θ is from: the robust one, else (or when :attr:`plain_closer`) plain
        inverse KKT; its :meth:`~ikkt.RobustResult.model` is the model file ``ikkt learn``
        writes (what ``ikkt evaluate`` judges it by: its ``planning_theta()``)."""
        return self.plain if self.robust is None or self.plain_closer else self.robust

    @property
    def theta(self) -> dict[str, float]:
        """The learned θ (Σθ = 1): :attr:`fit`'s, or the :attr:`refinement`'s when it is kept
        (the model file's θ)."""
        ref = self.refinement
        return dict(ref.result.theta if ref is not None and ref.kept else self.fit.theta)

    @property
    def plain_closer(self) -> bool:
        """When :attr:`far`: plain inverse KKT's plans reproduce the demonstrations' target
        features better than robust's (:attr:`distances`)."""
        d = self.distances
        return self.far and d is not None and not d["robust"] <= d["plain"]

    @property
    def estimator(self) -> str:
        """Which estimator θ is from, and why when it is not the one asked for."""
        if self.plain_closer:
            return "plain (closer to the demonstrations' targets than robust)"
        if self.robust is not None:
            return "robust"
        return "plain" if self.robust_error is None else "plain (robust failed)"

    def planning_theta(self) -> dict[str, float]:
        """The θ the model file ``ikkt learn`` writes plans with (:attr:`fit`'s
        ``planning_theta()``, as ``model.theta_for(problem)``; refined: :meth:`model`'s):
        the held-out tables plan with it (:func:`ikkt.learning.heldout.planning_theta`)."""
        if self.refinement is not None and self.refinement.kept:
            return self.model().planning_theta()
        return dict(self.fit.planning_theta())

    def model(self, name: str | None = None) -> LearnedModel:
        """The model ``ikkt learn`` writes: :attr:`fit`'s (its identifiability and inert
        parameters, its provenance) with :attr:`estimator`, the robust fit's start and the
        :attr:`refinement` (its θ when kept)."""
        model = self.fit.model(name)
        model.provenance["estimator"] = self.estimator
        if self.fit is not self.plain:  # the robust fit's start
            model.provenance["inverse_kkt"] = {
                "method": self.plain.method,
                "theta": self.plain.theta,
            }
        if self.refinement is not None:
            if self.refinement.kept:
                model.theta = dict(self.refinement.result.theta)
            model.provenance["refined"] = self.refinement.record()
        return model

    def fit_info(self) -> dict[str, Any]:
        """What ``ikkt evaluate``'s report says of this fold's fit (its ``fits``):
        :func:`ikkt.learning.heldout.fit_info` of :attr:`fit`, with :attr:`estimator`, why
        the robust fit failed (``robust_error``), when it was :attr:`far` both θ's
        ``target_distance``, and the :attr:`refinement` (``refined``, as ``ikkt learn
        --json``)."""
        out = {**fit_info(self.fit), "estimator": self.estimator}
        if self.robust_error is not None:
            out["robust_error"] = self.robust_error
        if self.distances is not None:
            out["target_distance"] = _finite_values(self.distances)
        if self.refinement is not None:
            out["refined"] = self.refinement.record()
        return out


def _finite_values(values: dict[str, float]) -> dict[str, float | None]:
    """``values`` with ``None`` for what is not finite (JSON has no NaN)."""
    return {k: (v if np.isfinite(v) else None) for k, v in values.items()}


def robust_options(
    options: LearnOptions, sigma: float | None = None, timing: str = "fit"
) -> RobustOptions:
    """The robust fit's options of ``ikkt learn`` from its inverse KKT ``options`` (the task's
    ``[learn]`` table with the command line's overrides): the parameters it holds at 0, the
    noise level ``sigma`` [rad] (``None``: estimated) and ``timing`` (:func:`learn_theta`'s,
    which ``ikkt evaluate`` judges too)."""
    return RobustOptions(sigma=sigma, exclude=tuple(options.exclude), timing=timing)


def learn_theta(
    problem: MotionProblem | Sequence[MotionProblem],
    demos: Sequence[Demonstration],
    options: LearnOptions,
    estimator: str = "robust",
    sigma: float | None = None,
    timing: str = "fit",
) -> Learned:
    """THE learner of ``ikkt learn``: the one place that chooses the default estimator.

    ``"robust"`` (default): plain inverse KKT, then maximum likelihood from it
    (:func:`ikkt.learn_robust`, σ estimated unless ``sigma`` [rad] is given). On exact
    demonstrations it returns plain inverse KKT's θ (the σ = 0 rows of
    docs/benchmarks-robust.json: the same error); at 1e-4…1e-3 rad of noise its median error
    is 2–14× smaller on table-press and 100–1000× on box-slide. Constraint violations of the
    recordings are reported, not refused: the robust fit corrects them. ``"plain"``: plain
    inverse KKT only. ``timing``: :attr:`RobustOptions.timing`.

    ``problem`` may be one problem per demonstration (demonstrations on their own horizons,
    ``ikkt import --duration keep``): inverse KKT sums their KKT systems
    (:func:`~ikkt.learning.multi.learn_multi`), the robust fit takes them as they are.
    """
    pbs = [problem] * len(demos) if isinstance(problem, MotionProblem) else list(problem)
    shared = all(p is pbs[0] for p in pbs)
    if estimator == "plain":
        if shared:
            return Learned(ikkt.learn(pbs[0], demos, options))
        return Learned(learn_multi(pbs, demos, options))
    # the robust fit judges the demonstrations' fit itself (and warns about repeats): plain
    # inverse KKT's warnings would point to the estimator that runs next
    quiet = replace(options, constraint_violations="report")
    if shared:
        result = learn_quietly(pbs[0], demos, quiet)
    else:
        result = learn_multi_quietly(pbs, demos, quiet)
    try:
        robust = ikkt.learn_robust(
            pbs[0] if shared else pbs,
            demos,
            robust_options(options, sigma, timing),
        )
    except LearningError as exc:
        return Learned(result, None, str(exc))
    learned = Learned(result, robust)
    if learned.far:  # neither θ is the better one in general: compare their plans
        learned.distances = {
            k: target_distance(pbs, fit.theta, demos)
            for k, fit in (("plain", result), ("robust", robust))
        }
    return learned


def learner(
    options: LearnOptions,
    estimator: str = "robust",
    sigma: float | None = None,
    timing: str = "fit",
    refine_tol: float | None = None,
) -> Learner:
    """:func:`learn_theta` as a learner ``(problem, train) → Learned`` of the held-out tables
    (:func:`ikkt.learning.crossval.cross_validate`): from ``train`` the θ the model file of
    ``ikkt learn`` with these options would hold, planned with as that file plans
    (:meth:`Learned.planning_theta`), its fit said with its estimator (:meth:`Learned.fit_info`).
    With ``refine_tol`` (``--refine``'s ``--refine-tol``) refined as ``ikkt learn --refine``
    refines it (:func:`refine_learned`). ``ikkt evaluate``'s row of ``ikkt learn``'s θ."""

    def run(problem: MotionProblem, train: Sequence[Demonstration]) -> Learned:
        learned = learn_theta(problem, list(train), options, estimator, sigma, timing)
        if refine_tol is None:
            return learned
        return refine_learned(problem, list(train), learned, refine_tol)

    return run


def learning_options(task: Task, problem: MotionProblem, args: argparse.Namespace) -> LearnOptions:
    """The task's ``[learn]`` options with the command line's overrides
    (:func:`add_learning_arguments`: ``--method``, ``--ridge``, ``--active-tol``,
    ``--exclude``), checked against ``problem`` before anything is learned (an ``--exclude``
    name the task has not: :class:`~ikkt.errors.UnknownParameterError`); ``ikkt learn``'s
    and ``ikkt evaluate``'s."""
    options = task.learn_options(
        method=args.method,
        ridge=args.ridge,
        active_tol=args.active_tol,
        exclude=tuple(split_list(args.exclude) or ()) or None,
    )
    options.validate(problem)
    if set(problem.parameters) <= set(options.exclude):
        raise InvalidInputError(
            f"every parameter is held at 0 ({', '.join(problem.parameters)}: --exclude with the "
            "task's [learn] exclude): nothing is left to learn; exclude fewer"
        )
    return options


def noise_sigma(text: str) -> float:
    """``--sigma``: a noise level > 0 [rad] (exact recordings are ``--estimator plain``'s)."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(
            f"{text!r} must be > 0 [rad]; for exact demonstrations use --estimator plain"
        )
    lo, hi = SIGMA_RANGE
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(
            f"{text!r} must be in [{lo:g}, {hi:g}] rad: σ² and 1/σ² (the noise covariance and "
            "its inverse) must stay far from double precision's overflow and underflow"
        )
    return value


def _robust_payload(learned: Learned) -> dict[str, Any] | None:
    rob = learned.robust
    if rob is None:
        return None if learned.robust_error is None else {"error": learned.robust_error}
    return {
        "sigma": [float(v) for v in rob.noise.sigma],
        "sigma_source": rob.noise.source,
        "theta": dict(rob.theta),
        "target_distance": None if learned.distances is None else _finite_values(learned.distances),
        "misfit": rob.misfit,
        "resolution_misfit": rob.resolution_misfit,  # against the recordings' resolution
        "explained": rob.explained,
        "verdict": rob.verdict,
        "sigma_too_large": rob.sigma_too_large,
        "from_forward": rob.from_forward,
        "smoothed_start": rob.smoothed_start,
        "noise_ar": None if rob.noise.ar is None else [float(v) for v in rob.noise.ar],
        "noise_through_filter": None  # per joint the white share, None: not through it
        if rob.noise.floor is None
        else [float(v) if np.isfinite(v) else None for v in rob.noise.floor],
        "residual_correlation": rob.residual_correlation,
        "correlated": rob.correlated,
        "std": _finite_values(rob.std),
        "unsupported": list(rob.unsupported),
        "theta_kkt": dict(learned.plain.theta),
        "timing": [  # recordings whose timing was fitted (and their samples left out as glitches)
            {
                "name": d.name,
                "onset_s": d.onset_s,
                "duration_s": d.duration_s,
                "dropped": d.dropped,
                "at_bound": d.timing_at_bound,
                "reading_filter": d.reading_filter,
            }
            for d in rob.demos
            if d.onset_s is not None
        ],
        "seconds": rob.seconds,  # the whole robust learning's, a restart included
        "restart_seconds": rob.restart_seconds,
    }


#: ``--refine``'s θ is kept when its RMS distance to the grid values is at most this times the
#: robust fit's (explained by noise) at the recorded samples: on recordings padded with rest
#: the grid values carry the import's timing (0.9 mm·rad) and matching them took θ to one
#: term (end = 0.99997 on the tutorial's wipe task with 0.5 s of rest)
REFINE_KEEP = 1.5


def _robust_rms(learned: Learned) -> float | None:
    """The explained robust fit's pooled RMS distance to the recordings [rad], or ``None``."""
    rob = learned.robust
    if rob is None or not rob.explained or not rob.demos:
        return None
    count = sum(max(d.samples, 1) for d in rob.demos)
    return float(np.sqrt(sum(d.rms**2 * max(d.samples, 1) for d in rob.demos) / count))


def refine(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
    result: LearnResult,
    tol: float,
    theta: dict[str, float] | None = None,
) -> RefineResult:
    """Trajectory matching from ``theta`` (default ``result``'s θ; :func:`ikkt.refine_theta`):
    θ whose optimal motions are closest to the demonstrations."""
    start = {k: max(v, 1e-6) for k, v in (theta or result.theta).items()}
    free = [k for k in problem.parameters if result.identifiable.get(k, True)]
    try:
        return refine_theta(problem, demos, start, free, RefineOptions(tol=tol))
    except InvalidInputError as exc:
        raise _refine_error(exc) from None


def _refine_error(exc: InvalidInputError) -> InvalidInputError:
    """``--refine``'s error for demonstrations trajectory matching cannot start from."""
    return InvalidInputError(
        f"--refine: {exc}; import recordings that start at the task's x0 with --start-tol"
    )


def refuse_refine(
    problem: MotionProblem, demos: Sequence[Demonstration], pbs: Sequence[MotionProblem]
) -> None:
    """``--refine``'s refusals, before anything is learned (``ikkt learn``'s and ``ikkt
    evaluate``'s): demonstrations on their own horizons (``pbs``: each one's problem,
    :func:`demos_on_horizons`), or that start elsewhere than the task's ``x0``
    (:func:`ikkt.learning.refine.checked_starts`, as trajectory matching checks them).

    Raises:
        InvalidInputError: naming the demonstrations.
    """
    own = sorted({d.name for d, p in zip(demos, pbs, strict=True) if p is not problem})
    if own:
        raise InvalidInputError(
            f"--refine matches motions on the task's horizon; {', '.join(own)} have their "
            "own (import them with --duration scale, or learn without --refine)"
        )
    try:
        checked_starts(problem, demos)
    except InvalidInputError as exc:
        raise _refine_error(exc) from None


@dataclass
class Refinement:
    """``--refine``'s trajectory matching from a learned θ (:func:`refine_learned`).

    Attributes:
        result: trajectory matching's result (:func:`refine`).
        start: the θ it started from (the learned θ) and ``estimator``, which estimator's.
        floor: the explained robust fit's RMS distance to the recordings [rad], or ``None``.
    """

    result: RefineResult
    start: dict[str, float]
    estimator: str
    floor: float | None

    @property
    def kept(self) -> bool:
        """The model takes the refined θ: unless it ended farther from the recordings than
        :data:`REFINE_KEEP` times the robust fit (:attr:`floor`)."""
        return self.floor is None or self.result.rms <= REFINE_KEEP * self.floor

    def record(self) -> dict[str, Any]:
        """The JSON record (``ikkt learn --json``'s and the model's provenance ``refined``)."""
        rr = self.result
        return {
            "theta_start": dict(self.start),
            "start": self.estimator,
            "rms_start": rr.rms_start,
            "rms": rr.rms,
            "iterations": rr.iterations,
            "converged": rr.converged,
            "seconds": rr.seconds,
            "kept": self.kept,
        }


def refine_learned(
    problem: MotionProblem, demos: Sequence[Demonstration], learned: Learned, tol: float
) -> Learned:
    """``--refine`` (``ikkt learn``'s, and ``ikkt evaluate``'s of every fold): trajectory
    matching from the learned θ (:func:`refine`, step tolerance ``tol``), its
    :class:`Refinement` set on ``learned`` (returned), whose θ is then the refined one unless
    it ended farther from the recordings than the robust fit (:attr:`Refinement.kept`)."""
    start, estimator = learned.theta, learned.estimator  # the robust fit's, or plain's
    rr = refine(problem, demos, learned.plain, tol, start)
    learned.refinement = Refinement(rr, start, estimator, _robust_rms(learned))
    return learned


def demos_on_horizons(
    task: Task, problem: MotionProblem, paths: Sequence[str]
) -> tuple[list[Demonstration], list[MotionProblem]]:
    """The demonstrations and the problem of each: ``problem`` (the task's), or for one
    imported with ``ikkt import --duration keep`` on another horizon the task built for its
    own (:meth:`Task.with_horizon`). Each is checked against its problem (any other
    demonstration of another ``T`` or time step: refused as before, a truncated file is no
    demonstration of another duration)."""
    demos, pbs = [], []
    built: dict[tuple[int, float], MotionProblem] = {}
    for path in paths:
        demo = Demonstration.load(path)
        tau = demo.tau
        same = demo.T == problem.T and (tau is None or abs(tau - problem.tau) <= 1e-9 * tau)
        kept = demo.metadata.get("recording", {}).get("duration_mode") == "keep"
        pb = problem
        if not same and tau is not None and kept:
            key = (demo.T, float(tau))
            if key not in built:
                built[key] = task.with_horizon(*key).problem()
            pb = built[key]
        demo.check(pb)
        demos.append(demo)
        pbs.append(pb)
    return demos, pbs


def _refined_text(ref: Refinement) -> str:
    """What ``ikkt learn --refine`` adds to its text."""
    rr = ref.result
    text = f"\nrefined by trajectory matching ({rr.iterations} iterations, {rr.seconds:.1f} s):"
    text += f" RMS distance to the demonstrations {rr.rms_start:.3g} -> {rr.rms:.3g} rad"
    text += "".join(f"\n  {k:>20s} = {v:.6g}" for k, v in rr.theta.items())
    if not ref.kept:
        text += (
            f"\n  not kept: the robust fit is {ref.floor:.3g} rad from the recordings at their "
            "samples with their timing fitted, while trajectory matching compares the grid "
            "values as imported (their timing is the import's): θ is robust's"
        )
    return text


def _learn(args: argparse.Namespace) -> Outcome:
    inputs = [("the task file", args.task), *(("demonstration", d) for d in args.demos)]
    refuse_overwriting_inputs([("-o", args.output)], inputs)
    task = load_task(args.task)
    pb = task.problem()
    note_size(f"T = {pb.T} steps, {len(args.demos)} demonstrations")
    demos, pbs = demos_on_horizons(task, pb, args.demos)
    own = sorted({d.name for d, p in zip(demos, pbs, strict=True) if p is not pb})
    if args.refine:  # before learning: refused either way
        refuse_refine(pb, demos, pbs)
    options = learning_options(task, pb, args)
    # plain inverse KKT and the robust fit's start read them; the messages name the task file
    with violations_warned_once(), options_in_task_file():
        learned = learn_theta(pbs, demos, options, args.estimator, args.sigma, args.timing)
    if args.refine:
        refine_learned(pb, demos, learned, args.refine_tol)
    result = learned.plain
    # the model of the fit θ is from: its identifiability and inert parameters, its provenance
    model = learned.model(args.name or task.name)
    model.task, model.task_dir = task.to_dict(), None  # the task as written, absolute paths
    text = result.summary()
    if learned.robust is not None:
        # plain inverse KKT is the robust fit's start: its warning that no θ makes noisy
        # recordings optimal (and its advice to fit them robustly) would only mislead here
        text = "plain inverse KKT (the robust fit's start):\n" + result.summary(note=False)
        if result.inconsistent:
            text += (
                "\n  (it reads the recordings as exact optimal motions, so noise leaves KKT "
                "residuals; the robust fit below models the noise and says whether it "
                "explains them)"
            )
        text += "\n" + learned.robust.summary()
        if learned.far and learned.distances is not None:
            d = learned.distances
            kept = "plain inverse KKT's" if learned.plain_closer else "robust's"
            text += f"\n{FAR_NOTE}plain {d['plain']:.3g}, robust {d['robust']:.3g}: θ is {kept}"
    elif learned.robust_error is not None:
        text += f"\nrobust fit failed, θ is plain inverse KKT's: {learned.robust_error}"
    if own:
        text = f"on their own horizons (imported with --duration keep): {', '.join(own)}\n" + text
    ref = learned.refinement
    text += "" if ref is None else _refined_text(ref)
    dest = model.save(args.output)
    payload = {
        "model": str(dest),
        "theta": model.theta,
        "estimator": learned.estimator,
        "robust": _robust_payload(learned),
        "refined": None if ref is None else ref.record(),
        "own_horizons": own,  # imported with --duration keep on another horizon
        "method": model.provenance["method"],
        **_identifiability(model),
        "objective_relative": result.objective_relative,
        "demos": [
            {"name": d.name, "kkt_relative": d.kkt_relative_after, "active_rows": d.n_active}
            for d in result.demos
        ],
    }
    return 0, payload, text + f"\nwrote {dest}"


def _identifiability(model: LearnedModel) -> dict[str, Any]:
    """What ``ikkt learn --json`` says of the saved model's parameters: θ renormalised over
    the identifiable ones, which are, and the inert ones (planned at the mean weight)."""
    known = [k for k in model.parameters if model.identifiable.get(k, False)]
    total = sum(model.theta[k] for k in known)
    return {
        "theta_identifiable": {k: model.theta[k] / total if total > 0 else 0.0 for k in known},
        "identifiable": dict(model.identifiable),
        "unidentifiable": [k for k in model.parameters if k not in known],
        "inert": list(model.inert),
    }


# ----------------------------------------------------------------------------- plan
def _source(args: argparse.Namespace) -> tuple[Task, dict[str, float], str]:
    """The task and θ to plan with: from a model file, or a task file and ``--theta``."""
    path = Path(args.source)
    if path.suffix.lower() == ".json":
        if args.theta:
            raise InvalidInputError("--theta is for task files; a model file has its θ")
        model = LearnedModel.load(path)
        task = model.get_task()
        return task, model.theta_for(task.problem()), f"model {path}"
    task = load_task(path)
    return task, theta_for(task.problem(), parse_theta(args.theta)), f"task {path}"


def _scene(args: argparse.Namespace) -> Scene | None:
    if not args.env:
        return None
    scenes = load_scenes(args.env)
    if args.scene is None:
        if len(scenes) > 1:
            names = ", ".join(s.name for s in scenes)
            raise InvalidInputError(f"{args.env} holds several scenes ({names}); pick one: --scene")
        return scenes[0]
    for s in scenes:
        if s.name == args.scene:
            return s
    raise InvalidInputError(f"{args.env} has no scene {args.scene!r}")


def _targets(pb: MotionProblem, sol: Any, y: dict[str, Any]) -> dict[str, float]:
    """Largest residual norm of each cost term (how far from its target it ended)."""
    ev = pb.evaluate(sol.x, y, prefix=sol.prefix)
    return {
        te.term.name: float(np.linalg.norm(te.value, axis=1).max()) for te in ev.of_kind("cost")
    }


def _plan_files(output: str) -> tuple[Path, Path]:
    """The files ``ikkt plan -o PLAN`` writes: ``PLAN.npz`` and ``PLAN.csv``."""
    base = Path(output)
    base = base.with_suffix("") if base.suffix in (".npz", ".csv") else base
    return base.with_name(base.name + ".npz"), base.with_name(base.name + ".csv")


def _plan_output(text: str) -> str:
    """``ikkt plan -o``: both of its files can be written."""
    if not text.strip() or "\0" in text or names_a_folder(text) is not None:
        return output_path(text)  # its error
    for f in _plan_files(text):
        output_path(str(f))
    return text


def _init(path: str, pb: MotionProblem, y: dict[str, Any]) -> np.ndarray:
    """``ikkt plan --init``: the trajectory of a demonstration or plan file (only ``x``: a
    CSV holds no environment, the plan's ``y`` stands in). A CSV's rows are ``x_t`` at time
    ``t·τ``: a first row at time 0 is the start ``x0`` (a plan's CSV), its rows after it are
    read; a CSV from time τ (``Demonstration.to_csv``) or without a time column is read as
    it is — told by its time column, not by its number of rows."""
    demo = Demonstration.load(path).copy(y=y)
    first = demo.metadata.get("csv", {}).get("first_time_s")
    if first is not None and demo.tau is not None and abs(first) < 0.25 * demo.tau:
        if demo.T - 1 != pb.T:
            raise InvalidInputError(
                f"--init {path}: its first row, at time 0, is the start x0 (as ikkt plan "
                f"writes it), then {demo.T - 1} rows x_1.. where the task has T = {pb.T}: "
                "give a plan or demonstration of this task's horizon"
            )
        demo = demo.copy(x=demo.x[1:])
    return demo.check(pb)[0]  # in the robot's joint order


def _plan(args: argparse.Namespace) -> Outcome:
    refuse_overwriting_inputs(
        [("the plan file", f) for f in _plan_files(args.output)],
        [("the source", args.source), ("the scene file", args.env), ("--init", args.init)],
    )
    task, theta, origin = _source(args)
    scene = _scene(args)
    pb = task.problem()
    note_size(f"T = {pb.T} steps")
    scene_start(task, scene, pb)
    y = task.environment(scene)
    sol = optimize(pb, theta, y, init=None if args.init is None else _init(args.init, pb, y))
    name = Path(args.output).stem
    demo = Demonstration.from_solution(pb, sol, y, name=name)
    demo.metadata["plan"] = {
        "from": origin,
        "scene": None if scene is None else scene.name,
        "theta": theta,
        "converged": sol.converged,
        "reason": sol.reason,
        "max_violation": sol.max_violation,
        "cost": sol.cost,
        "notes": sol.notes,
        "start_violations": [asdict(v) for v in sol.start_violations],
    }
    npz_path, csv_path = _plan_files(args.output)
    # the task the plan solved (paths relative to the plan): ikkt show draws its scene
    demo.metadata["task"] = task.to_dict(npz_path.resolve().parent)
    with all_or_nothing():
        npz = demo.save(npz_path)
        csv = demo.to_csv(csv_path, start=pb.order > 0)  # a whole motion: from x0 at t = 0
    residuals = _targets(pb, sol, y)
    payload = {"plan": str(npz), "csv": str(csv), **demo.metadata["plan"], "residuals": residuals}
    lines = [f"planned {task.name!r} from {origin} in scene {payload['scene'] or '(defaults)'}"]
    lines += [sol.summary(), f"  final x {fmt_vec(sol.x[-1])}"]
    lines += [f"  cost term {k}: largest residual {v:.3g}" for k, v in residuals.items()]
    first = " (its first row, time 0, is the start x0)" if pb.order > 0 else ""
    lines.append(f"wrote {npz} and {csv}{first}")
    if not sol.converged:
        print(
            f"error: the solve did not converge ({sol.reason}); the plan was written to {npz} "
            "for inspection",
            file=sys.stderr,
        )
        return 1, payload, "\n".join(lines)
    return 0, payload, "\n".join(lines)


def add_learning_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``ikkt learn``'s learning: plain inverse KKT's overrides of the task's
    ``[learn]`` table (:func:`learning_options`), the estimator with its noise level and
    timing (:func:`learn_theta`) and ``--refine`` with its tolerance (:func:`refine_learned`);
    ``ikkt evaluate`` takes the same, to judge the θ ``ikkt learn`` writes with them."""
    p.add_argument(
        "--method",
        choices=["simplex", "sphere", "joint"],
        help="plain inverse KKT's QP variant (with the robust estimator: of its θ, the robust "
        "fit's start and the θ kept where ikkt learn falls back to it, and of ikkt evaluate's "
        "plain row; the robust fit itself does not use it)",
    )
    p.add_argument("--ridge", type=nonnegative_float, help="ridge regularisation (≥ 0)")
    p.add_argument("--active-tol", type=nonnegative_float, help="inequality activity tolerance")
    p.add_argument("--exclude", help="parameters held at 0 (comma separated)")
    p.add_argument(
        "--estimator",
        choices=ESTIMATORS,
        default="robust",
        help="robust (default): maximum likelihood on noisy recordings, plain inverse KKT's θ on "
        "exact ones; plain: inverse KKT only",
    )
    p.add_argument(
        "--sigma", type=noise_sigma, help="the recordings' noise [rad] (robust; default: estimated)"
    )
    p.add_argument(
        "--timing",
        choices=["fit", "onset", "import"],
        default="fit",
        help="robust: fit each recording's onset and duration at its samples (fit, default), "
        "the onset only, or keep the import's timing and grid values (import)",
    )
    p.add_argument(
        "--refine",
        action="store_true",
        help="then match the optimal motions to the demonstrations (accurate on noisy data; "
        "needs demonstrations that start at the task's x0)",
    )
    p.add_argument(
        "--refine-tol", type=positive_float, default=1e-4, help="refinement step tolerance"
    )


def register(sub: Any) -> None:
    p = sub.add_parser("learn", help="learn θ from demonstrations; write a model file")
    p.add_argument("task", metavar="TASK", help="the task file (TOML) the demonstrations are of")
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration files (.npz)")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        type=output_path,
        metavar="MODEL",
        help="model file (.json)",
    )
    p.add_argument("--name", help="the model's name (default: the task's)")
    add_learning_arguments(p)
    add_json(p)
    p.set_defaults(func=command(_learn))

    p = sub.add_parser("plan", help="plan a new scene with a model (or a task and --theta)")
    p.add_argument("source", metavar="MODEL|TASK", help="a model file (.json) or a task file")
    p.add_argument("--env", metavar="SCENE", help="scene file (TOML or JSON)")
    p.add_argument("--scene", help="the scene's name, when the file holds several")
    p.add_argument("--theta", help="with a task file: θ as name=value,... (default: all 1)")
    p.add_argument("--init", metavar="DEMO", help="start the solver from this trajectory")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        type=_plan_output,
        metavar="PLAN",
        help="writes PLAN.npz, PLAN.csv",
    )
    add_json(p)
    p.set_defaults(func=command(_plan))
