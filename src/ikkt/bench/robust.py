"""Benchmark of learning from noisy demonstrations: plain inverse KKT, refine, robust.

Run ``ikkt bench robust [--quick] [--seeds S] --json PATH``. Writes ``{"rows": [...], ...}``
with one row per (task, method, σ)::

    task, method, sigma, seeds, median_max_rel_error, p90_max_rel_error, rms_error, crb_rms,
    efficiency, irrelevant_weight, seconds_median, forward_iterations_per_demo, ...

Tasks (:func:`tasks`): ``box-slide`` (the paper's §5.1 task, T = 50, 8 demonstrations),
``table-press`` (the learn benchmark's task, :func:`ikkt.bench.learn.bench_problem`, T = 20,
8 demonstrations) and ``box-slide+candidates`` (box-slide with 7 irrelevant candidate
features, θ* = 0 for them: :func:`candidate_problem`). The demonstrations are optimal for θ*
and get i.i.d. Gaussian noise σ [rad] on every joint value, σ ∈ {0, 1e-5, 1e-4, 1e-3, 1e-2},
``seeds`` draws per σ (the same draws for every method).

Methods: ``plain`` (:func:`ikkt.learn`, ``active_tol`` scaled with σ as in the tasks'
own code), ``refine`` (:func:`ikkt.refine_theta` from the mean of plain's θ and uniform,
as ``ikkt reproduce box-slide`` does) and ``robust`` (:func:`ikkt.learning.robust.learn_robust` with
default options: σ estimated from the data).

Errors: θ̂ and θ* are normalised to Σ = 1 over the task's identifiable parameters (``pos C``
of box-slide, which the contact equality fixes, is left out everywhere). ``max_rel_error`` is
``max_j |θ̂_j − θ*_j|/θ*_j`` over the true features (θ* > 0); ``rms_error`` is
``sqrt(mean over seeds and parameters of (θ̂_j − θ*_j)²)`` over every identifiable parameter
(candidates included); ``crb_rms`` is ``σ·sqrt(tr F₁⁻¹/q)``, ``F₁`` the Fisher information at θ*
and σ = 1 restricted to the simplex's tangent space (:func:`ikkt.cramer_rao`; for the
candidates task it ignores θ ≥ 0, i.e. it bounds an estimator that may make candidate weights
negative); ``efficiency = rms_error / crb_rms``; ``irrelevant_weight`` is the median over seeds
of the candidates' share of Σθ̂. ``seconds_median`` is the median wall time of one learning run
(all demonstrations); ``forward_iterations_per_demo`` divides it by the number of
demonstrations and by the median time of one Gauss–Newton iteration of :func:`ikkt.optimize`
on the same problem, measured in this run (the demonstrations' own solves and one forward
solve before and after every σ block, the median of all). Timings on a shared machine are
noisy: compare ratios from one run. Robust rows also give ``converged_fraction``,
``misfit_median``, ``explained_fraction``, ``sigma_too_large_fraction`` and
``smoothed_start_fraction`` (the share of fits whose θ came from the restart from smoothed
demonstrations, :attr:`RobustOptions.smoothed_start`).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import ikkt
from ikkt.cli.args import ArgumentParser, nonnegative_float, output_path, positive_int
from ikkt.demos import Demonstration, add_noise
from ikkt.errors import IkktError
from ikkt.experiments import box_slide as bs
from ikkt.features import (
    FrameLinearVelocity,
    FrameOrientation,
    FramePosition,
    JointPosition,
    JointVelocity,
)
from ikkt.files import read_text, write_json_atomic
from ikkt.learning import (
    LearnOptions,
    RefineOptions,
    RobustOptions,
    cramer_rao,
    learn,
    learn_robust,
    refine_theta,
)
from ikkt.problem import MotionProblem

from . import learn as bench_learn

log = logging.getLogger(__name__)
SIGMAS = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)
METHODS = ("plain", "refine", "robust")
#: forward tolerances of the table-press demonstrations (box-slide: its own DEMO_OPTIONS, 1e-10)
EXACT = ikkt.OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-10)
#: the Panda's elbow frame (candidate features)
ELBOW = "panda_link4"


# ============================================================================ tasks
@dataclass
class Task:
    """A learning task with known θ*.

    Attributes:
        name: label.
        problem: the motion problem learned on.
        demos: optimal (noise-free) demonstrations for θ*.
        theta_true: θ* by name (any scale).
        evaluated: identifiable parameters (errors are measured on them, θ normalised over them).
        true_features: evaluated parameters with θ* > 0 (relative errors).
        candidates: evaluated parameters with θ* = 0 (irrelevant candidates).
        forward_iteration_s: median seconds per Gauss–Newton iteration of the forward solves.
        plain_options: LearnOptions of plain inverse KKT at noise σ.
    """

    name: str
    problem: MotionProblem
    demos: list[Demonstration]
    theta_true: dict[str, float]
    evaluated: tuple[str, ...]
    true_features: tuple[str, ...]
    candidates: tuple[str, ...]
    forward_iteration_s: float
    plain_options: Callable[[float], LearnOptions] = field(repr=False)


def _iteration_seconds(solutions: Sequence[ikkt.Solution]) -> float:
    return float(np.median([s.seconds / max(s.iterations, 1) for s in solutions]))


def candidate_problem(T: int = 50) -> MotionProblem:
    """Box-slide with 7 irrelevant candidate costs (θ* = 0), all excited by the motion.

    ``cand vel`` (joint velocities, all steps), ``cand posture`` (joints − home, all steps),
    ``cand elbow C`` and ``cand elbow F`` (the elbow ``panda_link4`` − its home position at
    ``C`` and ``T``), ``cand hand mid`` (fingertip − contact point at ``C/2``), ``cand rot mid``
    (hand orientation − pushing orientation at ``C/2``) and ``cand vel mid`` (fingertip velocity
    halfway through the push). Scale factors make each comparable to the true features.
    """
    pb = bs.box_slide_problem(T=T)
    rob = pb.robot
    C = bs.contact_time(pb)
    elbow_home, _ = rob.frame_pose(rob.home, ELBOW)
    s = bs.FEATURE_SCALES
    pb.add_cost(JointVelocity(rob), "all", param="cand vel", weight=1.0)
    pb.add_cost(JointPosition(rob, target=rob.home), "all", param="cand posture", weight=1.0)
    pb.add_cost(
        FramePosition(rob, ELBOW, target=elbow_home), C, param="cand elbow C", weight=s["pos"]
    )
    pb.add_cost(
        FramePosition(rob, ELBOW, target=elbow_home), T, param="cand elbow F", weight=s["pos"]
    )
    pb.add_cost(
        FramePosition(rob, bs.TCP, target="contact_point"),
        C // 2,
        param="cand hand mid",
        weight=s["pos"],
    )
    pb.add_cost(
        FrameOrientation(rob, bs.TCP, target="hand_rotation"),
        C // 2,
        param="cand rot mid",
        weight=s["rot"],
    )
    pb.add_cost(
        FrameLinearVelocity(rob, bs.TCP), (C + T) // 2, param="cand vel mid", weight=s["vel"]
    )
    return pb


def hidden_feature_demos(
    T: int = 20, D: int = 4, weight: float = 1e-2
) -> tuple[MotionProblem, list[Demonstration], list[Demonstration]]:
    """Box-slide demonstrations made with a cost the box-slide problem does not have.

    The demonstrator also keeps its joints near ``home + 0.3 rad`` (a posture cost of
    ``weight/T`` per step, θ = 0.15 beside θ*): its motions are optimal for no θ of
    :func:`ikkt.experiments.box_slide.box_slide_problem`. Each is solved from the plain task's
    optimum, so both sets are in the same local minimum.

    Returns:
        The box-slide problem (without the hidden cost), its own optimal demonstrations for θ*
        and the demonstrations made with the hidden cost (same placements).
    """
    pb = bs.box_slide_problem(T=T)
    hidden = bs.box_slide_problem(T=T)
    rob = hidden.robot
    hidden.add_cost(
        JointPosition(rob, target=rob.home + 0.3), "all", param="hidden", weight=weight / T
    )
    theta = {**bs.THETA_TRUE, "hidden": 0.15}
    plain, sols = bs.generate_demos(pb, bs.default_placements()[:D])
    made = []
    for d, s in zip(plain, sols, strict=True):
        sol = ikkt.optimize(
            hidden, theta, d.y, init=s.x, options=bs.DEMO_OPTIONS, multipliers=s.multipliers
        )
        if not sol.converged:
            raise IkktError(f"hidden-feature demonstration {d.name!r}: {sol.reason}")
        made.append(d.copy(x=sol.x, metadata={**d.metadata, "hidden_feature": "posture"}))
    return pb, plain, made


def _box_demos(T: int, D: int) -> tuple[MotionProblem, list[Demonstration], float]:
    pb = bs.box_slide_problem(T=T)
    demos, sols = bs.generate_demos(pb, bs.default_placements()[:D])
    return pb, demos, _iteration_seconds(sols)


def _box_plain(sigma: float) -> LearnOptions:
    return bs.learn_options(noisy=sigma > 0)


def _press_plain(sigma: float) -> LearnOptions:
    return LearnOptions(
        active_tol=max(1e-4, 3 * sigma),
        zero_features="report",
        constraint_violations="report" if sigma > 0 else "error",
    )


def tasks(quick: bool = False, names: Sequence[str] | None = None) -> list[Task]:
    """The benchmark's tasks (``quick``: T = 20 and 3 demonstrations each)."""
    T_box, D = (20, 3) if quick else (50, 8)
    want = set(names or ("box-slide", "table-press", "box-slide+candidates"))
    out: list[Task] = []
    box_names = tuple(k for k in bs.PARAMETERS if k != "pos C")
    if want & {"box-slide", "box-slide+candidates"}:
        pb, demos, it_s = _box_demos(T_box, D)
        if "box-slide" in want:
            out.append(
                Task(
                    "box-slide",
                    pb,
                    demos,
                    dict(bs.THETA_TRUE),
                    box_names,
                    box_names,
                    (),
                    it_s,
                    _box_plain,
                )
            )
        if "box-slide+candidates" in want:
            cpb = candidate_problem(T_box)
            cands = tuple(p for p in cpb.parameters if p.startswith("cand "))
            theta = {**bs.THETA_TRUE, **{c: 0.0 for c in cands}}
            out.append(
                Task(
                    "box-slide+candidates",
                    cpb,
                    demos,
                    theta,
                    box_names + cands,
                    box_names,
                    cands,
                    it_s,
                    _box_plain,
                )
            )
    if "table-press" in want:
        pb = bench_learn.bench_problem(20)
        # exact to 1e-10 (one more iteration than the learn benchmark's 1e-9, whose
        # demonstrations limit the σ = 0 error to ≈ 1e-8)
        demos, sols = bench_learn.generate(pb, bench_learn.environments(D, seed=1), options=EXACT)
        names_ = tuple(pb.parameters)
        out.append(
            Task(
                "table-press",
                pb,
                demos,
                dict(bench_learn.THETA_STAR),
                names_,
                names_,
                (),
                _iteration_seconds(sols),
                _press_plain,
            )
        )
    return out


# ============================================================================ methods
def _normalised(theta: dict[str, float], names: Sequence[str]) -> dict[str, float]:
    total = sum(max(float(theta[k]), 0.0) for k in names)
    return {k: (max(float(theta[k]), 0.0) / total if total > 0 else 0.0) for k in names}


def run_method(
    method: str,
    task: Task,
    demos: Sequence[Demonstration],
    sigma: float,
    quick: bool,
    refine_iterations: int | None = None,
) -> dict[str, Any]:
    """One learning run; returns θ by name, seconds and method-specific facts."""
    pb = task.problem
    t0 = time.perf_counter()
    info: dict[str, Any] = {}
    if method == "plain":
        res = learn(pb, demos, task.plain_options(sigma))
        theta = dict(res.theta)
    elif method == "refine":
        try:
            kkt = _normalised(learn(pb, demos, task.plain_options(sigma)).theta, task.evaluated)
        except IkktError:
            kkt = {k: 1.0 / len(task.evaluated) for k in task.evaluated}
        uni = 1.0 / len(task.evaluated)
        start = {
            k: (0.5 * kkt[k] + 0.5 * uni) if k in task.evaluated else uni for k in pb.parameters
        }
        its = refine_iterations or (1 if quick else RefineOptions().max_iterations)
        opt = RefineOptions(max_iterations=its)
        ref = refine_theta(pb, demos, start, free=list(task.evaluated), options=opt)
        theta = dict(ref.theta)
        info = {"iterations": ref.iterations, "converged": ref.converged}
    elif method == "robust":
        rob = learn_robust(pb, demos, RobustOptions())
        theta = dict(rob.theta)
        sig_true = sigma if sigma > 0 else float("nan")
        info = {
            "iterations": rob.iterations,
            "converged": rob.converged,
            "misfit": rob.misfit,
            "explained": rob.explained,
            "sigma_too_large": rob.sigma_too_large,
            "smoothed_start": rob.smoothed_start,
            "sigma_ratio": float(np.median(rob.noise.sigma)) / sig_true,
            "evaluations_per_demo": rob.evaluations,
            "unsupported": list(rob.unsupported),
        }
    else:  # pragma: no cover - argparse restricts the names
        raise ValueError(method)
    return {"theta": theta, "seconds": time.perf_counter() - t0, **info}


def _errors(task: Task, theta: dict[str, float]) -> tuple[float, Any, float]:
    """(max relative error over true features, squared errors over evaluated, irrelevant share)."""
    est = _normalised(theta, task.evaluated)
    tru = _normalised(task.theta_true, task.evaluated)
    sq = np.array([(est[k] - tru[k]) ** 2 for k in task.evaluated])
    e_t = _normalised(theta, task.true_features)
    t_t = _normalised(task.theta_true, task.true_features)
    rel = max(abs(e_t[k] - t_t[k]) / t_t[k] for k in task.true_features)
    irr = sum(est[k] for k in task.candidates)
    return float(rel), sq, float(irr)


def _scored(task: Task, run: dict[str, Any]) -> tuple[float, Any, float]:
    """:func:`_errors` of a successful run's θ, computed once and kept in the run (the rows,
    the per-draw lists and the paired comparison all read it)."""
    if "score" not in run:
        run["score"] = _errors(task, run["theta"])
    return run["score"]  # type: ignore[no-any-return]


def _add_noise(demos: Sequence[Demonstration], sigma: float, seed: int) -> list[Demonstration]:
    return add_noise(demos, sigma, np.random.default_rng(seed))


# ============================================================================ the benchmark
def _forward_iteration_s(task: Task, k: int) -> float:
    """Seconds per Gauss–Newton iteration of one forward solve (demonstration ``k mod D``'s
    scene, θ*, from the default start), measured between the learning runs."""
    d = task.demos[k % len(task.demos)]
    sol = ikkt.optimize(task.problem, task.theta_true, d.y, options=bench_learn.FORWARD)
    return float(sol.seconds / max(sol.iterations, 1))


def _row(
    task: Task,
    method: str,
    sigma: float,
    runs: list[dict[str, Any]],
    crb1: float,
    forward_s: float,
) -> dict[str, Any]:
    ok = [r for r in runs if "theta" in r]
    rel, sq, irr, secs = [], [], [], []
    for r in ok:
        e, s, i = _scored(task, r)
        rel.append(e)
        sq.append(s)
        irr.append(i)
        secs.append(r["seconds"])
    rms = float(np.sqrt(np.mean(np.concatenate(sq)))) if sq else None
    crb = crb1 * sigma
    sec = float(np.median(secs)) if secs else None
    row: dict[str, Any] = {
        "task": task.name,
        "method": method,
        "sigma": sigma,
        "seeds": len(runs),
        "failures": len(runs) - len(ok),
        "median_max_rel_error": float(np.median(rel)) if rel else None,
        "p90_max_rel_error": float(np.percentile(rel, 90)) if rel else None,
        "rms_error": rms,
        "crb_rms": crb,
        "efficiency": (rms / crb) if (rms is not None and crb > 0) else None,
        "irrelevant_weight": float(np.median(irr)) if (task.candidates and irr) else None,
        "seconds_median": sec,
        "forward_iterations_per_demo": (
            sec / len(task.demos) / forward_s if sec is not None else None
        ),
    }
    if method in ("refine", "robust") and ok:
        row["converged_fraction"] = float(np.mean([bool(r.get("converged")) for r in ok]))
    if method == "robust" and ok:
        row["misfit_median"] = float(np.median([r["misfit"] for r in ok]))
        row["explained_fraction"] = float(np.mean([bool(r["explained"]) for r in ok]))
        row["sigma_too_large_fraction"] = float(np.mean([bool(r["sigma_too_large"]) for r in ok]))
        row["smoothed_start_fraction"] = float(np.mean([bool(r["smoothed_start"]) for r in ok]))
        if sigma > 0:
            row["sigma_ratio_median"] = float(np.median([r["sigma_ratio"] for r in ok]))
        row["evaluations_per_demo"] = float(np.median([r["evaluations_per_demo"] for r in ok]))
    errs = [r["error"] for r in runs if "error" in r]
    if errs:
        row["errors"] = sorted(set(errs))[:3]
    # per noise draw, in draw order (None where the method failed): for paired comparisons
    row["max_rel_errors"] = [_scored(task, r)[0] if "theta" in r else None for r in runs]
    row["seconds"] = [r.get("seconds") for r in runs]
    return row


def paired(task: Task, robust: list[dict[str, Any]], refine: list[dict[str, Any]]) -> dict:
    """Robust against refine on the draws both ran (refine runs on the first draws only):
    the median per-draw ratio of the max relative errors, the ratio of the RMS θ errors and
    of the median times (robust / refine)."""
    pairs = [(a, b) for a, b in zip(robust, refine, strict=False) if "theta" in a and "theta" in b]
    if not pairs:
        return {"draws": 0}
    rel = [(_scored(task, a)[0], _scored(task, b)[0]) for a, b in pairs]
    sq_a = np.concatenate([_scored(task, a)[1] for a, _ in pairs])
    sq_b = np.concatenate([_scored(task, b)[1] for _, b in pairs])
    return {
        "draws": len(pairs),
        "error_ratio_median": float(np.median([x / y for x, y in rel if y > 0] or [np.nan])),
        "error_ratio_max": float(max((x / y for x, y in rel if y > 0), default=np.nan)),
        "rms_ratio": float(np.sqrt(np.mean(sq_a) / np.mean(sq_b))) if np.mean(sq_b) > 0 else None,
        "time_ratio": float(
            np.median([a["seconds"] for a, _ in pairs])
            / np.median([b["seconds"] for _, b in pairs])
        ),
    }


def run(
    quick: bool = False,
    seeds: int | None = None,
    sigmas: Sequence[float] | None = None,
    methods: Sequence[str] = METHODS,
    task_names: Sequence[str] | None = None,
    refine_iterations: int | None = None,
    refine_seeds: int | None = None,
    checkpoint: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run the benchmark (``quick``: T = 20, 3 demonstrations, σ ∈ {0, 1e-4}, 1 seed, refine
    limited to 1 iteration).

    ``refine_seeds``: refine runs on the first that many noise draws only (its rows say how
    many); ``checkpoint`` receives the partial result (``"partial": True``) after every
    (task, σ) block, so that an interrupted run keeps what it measured.
    """
    t_start = time.perf_counter()
    n_seeds = seeds if seeds is not None else (1 if quick else 10)
    sig_list = tuple(sigmas if sigmas is not None else ((0.0, 1e-4) if quick else SIGMAS))
    settings = {
        "quick": quick,
        "seeds": n_seeds,
        "sigmas": list(sig_list),
        "methods": list(methods),
        "refine_max_iterations": refine_iterations
        or (1 if quick else RefineOptions().max_iterations),
        "refine_seeds": min(refine_seeds or n_seeds, n_seeds),
    }
    rows: list[dict[str, Any]] = []
    meta: dict[str, Any] = {}
    for task in tasks(quick, task_names):
        crb = cramer_rao(task.problem, task.demos, task.theta_true, 1.0, task.evaluated)
        meta[task.name] = {
            "T": task.problem.T,
            "demos": len(task.demos),
            "parameters": list(task.problem.parameters),
            "evaluated": list(task.evaluated),
            "candidates": list(task.candidates),
            "forward_iteration_s": task.forward_iteration_s,
            "crb_rms_at_sigma_1": crb.rms,
            "crb_std_at_sigma_1": crb.std,
        }
        forward = [task.forward_iteration_s]
        for sigma in sig_list:
            forward.append(_forward_iteration_s(task, len(forward)))
            runs = _sigma_block(task, sigma, methods, n_seeds, settings, refine_iterations)
            forward.append(_forward_iteration_s(task, len(forward)))
            for m in methods:
                rows.append(_row(task, m, sigma, runs[m], crb.rms, float(np.median(forward))))
                if m == "robust" and "refine" in runs:
                    rows[-1]["vs_refine"] = paired(task, runs["robust"], runs["refine"])
                log.info("%s", json.dumps(rows[-1]))
            meta[task.name]["forward_iteration_s"] = float(np.median(forward))
            meta[task.name]["forward_iteration_samples_s"] = list(forward)
            if checkpoint is not None:
                elapsed = time.perf_counter() - t_start
                checkpoint(
                    {"rows": rows, "tasks": meta, **settings, "total_s": elapsed, "partial": True}
                )
    return {"rows": rows, "tasks": meta, **settings, "total_s": time.perf_counter() - t_start}


def _sigma_block(
    task: Task,
    sigma: float,
    methods: Sequence[str],
    n_seeds: int,
    settings: dict[str, Any],
    refine_iterations: int | None,
) -> dict[str, list[dict[str, Any]]]:
    """Every method on the same ``n_seeds`` noise draws at ``sigma`` (refine on the first
    ``settings["refine_seeds"]``)."""
    runs: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for seed in range(n_seeds):
        noisy = _add_noise(task.demos, sigma, 1000 + seed)
        for m in methods:
            if m == "refine" and seed >= settings["refine_seeds"]:
                continue
            try:
                runs[m].append(
                    run_method(m, task, noisy, sigma, settings["quick"], refine_iterations)
                )
            except IkktError as exc:
                log.warning("%s/%s σ=%g seed %d failed: %s", task.name, m, sigma, seed, exc)
                runs[m].append({"error": f"{type(exc).__name__}: {exc}"[:200]})
    return runs


def format_table(result: dict[str, Any]) -> str:
    """The rows as a text table."""

    def f(v: Any, fmt: str = ".2e") -> str:
        return "—" if v is None else format(v, fmt)

    head = (
        f"{'task':<22}{'method':<8}{'σ':>8}{'med err':>10}{'p90 err':>10}{'rms':>10}"
        f"{'crb':>10}{'eff':>7}{'irrel':>8}{'s':>8}{'fwd it/demo':>12}"
    )
    lines = [head, "-" * len(head)]
    for r in result["rows"]:
        lines.append(
            f"{r['task']:<22}{r['method']:<8}{r['sigma']:>8.0e}{f(r['median_max_rel_error']):>10}"
            f"{f(r['p90_max_rel_error']):>10}{f(r['rms_error']):>10}{f(r['crb_rms']):>10}"
            f"{f(r['efficiency'], '.2f'):>7}{f(r['irrelevant_weight'], '.3f'):>8}"
            f"{f(r['seconds_median'], '.2f'):>8}{f(r['forward_iterations_per_demo'], '.0f'):>12}"
            + (f"  {r['failures']} failed" if r["failures"] else "")
        )
    for r in result["rows"]:
        v = r.get("vs_refine") or {}
        if v.get("draws"):
            lines.append(
                f"{r['task']} σ={r['sigma']:.0e}: robust/refine on the same {v['draws']} draws: "
                f"error ×{v['error_ratio_median']:.3f} (median; max ×{v['error_ratio_max']:.3f}), "
                f"RMS ×{f(v['rms_ratio'], '.3f')}, time ×{v['time_ratio']:.3f}"
            )
    return "\n".join(lines)


def plot_errors(result: dict[str, Any], path: str | Path) -> Path:
    """Error vs σ per method and task (log–log, σ > 0): top row the RMS error of θ (Σθ = 1)
    with the Cramér–Rao bound dashed, bottom row the median max relative error (bars: to the
    90th percentile). Written atomically as PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ikkt.experiments.plots import save_figure

    names = list(dict.fromkeys(r["task"] for r in result["rows"]))
    fig = Figure(figsize=(4.2 * len(names), 7.0), dpi=110)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(names), squeeze=False)
    colours = {"plain": "tab:red", "refine": "tab:blue", "robust": "tab:green"}
    for col, task in enumerate(names):
        rows = [r for r in result["rows"] if r["task"] == task and r["sigma"] > 0]
        top, bottom = axes[0][col], axes[1][col]
        for m in METHODS:
            mr = sorted((r for r in rows if r["method"] == m), key=lambda r: r["sigma"])
            mr = [r for r in mr if r["rms_error"] is not None]
            if not mr:
                continue
            sig = [r["sigma"] for r in mr]
            draws = sorted({r["seeds"] for r in mr})
            most = max((r["seeds"] for r in rows), default=0)
            label = m if draws == [most] else f"{m} ({'/'.join(map(str, draws))} draws)"
            top.plot(sig, [r["rms_error"] for r in mr], "o-", color=colours[m], label=label)
            med = np.array([r["median_max_rel_error"] for r in mr])
            p90 = np.array([r["p90_max_rel_error"] for r in mr])
            bottom.errorbar(
                sig,
                med,
                yerr=[np.zeros_like(med), p90 - med],
                fmt="o-",
                color=colours[m],
                capsize=3,
                label=label,
            )
        crb = sorted({(r["sigma"], r["crb_rms"]) for r in rows})
        if crb:
            top.plot([c[0] for c in crb], [c[1] for c in crb], "kx--", label="Cramér–Rao")
        for ax in (top, bottom):
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("joint noise σ [rad]")
            ax.grid(True, which="both", alpha=0.3)
        top.set_title(task)
        top.set_ylabel("RMS error of θ (Σθ = 1)")
        bottom.set_ylabel("max relative error (median, to p90)")
        top.legend(fontsize=8)
    return save_figure(fig, path)


def _writer(path: Path) -> Callable[[dict[str, Any]], None]:
    def write(part: dict[str, Any]) -> None:
        write_json_atomic(path, part)

    return write


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt bench robust [--quick] [--seeds S] [--sigmas ...] [--methods ...] [--tasks ...]
    [--json PATH] [--plot PNG] [--from-json PATH]``."""
    ap = ArgumentParser(
        prog="ikkt bench robust",
        description="Learning from noisy demonstrations: plain inverse KKT, refine, robust",
    )
    ap.add_argument("--json", type=output_path, help="write the results to this file")
    ap.add_argument("--quick", action="store_true", help="reduced version (seconds)")
    ap.add_argument("--seeds", type=positive_int, help="noise draws per σ (default 10; quick 1)")
    ap.add_argument("--sigmas", type=nonnegative_float, nargs="+", help="noise levels [rad]")
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    ap.add_argument(
        "--tasks", nargs="+", choices=("box-slide", "table-press", "box-slide+candidates")
    )
    ap.add_argument(
        "--refine-max-iterations",
        type=positive_int,
        help="Levenberg–Marquardt iterations of refine (default RefineOptions' 30; quick 1)",
    )
    ap.add_argument(
        "--refine-seeds",
        type=positive_int,
        help="run refine on the first S noise draws only (default: all; its rows say how many)",
    )
    ap.add_argument("--plot", type=output_path, help="write the error-vs-σ figure (PNG) here")
    ap.add_argument("--from-json", type=Path, help="plot/print an earlier run's JSON instead")
    args = ap.parse_args(argv)
    if args.from_json:
        try:
            result = json.loads(read_text(args.from_json))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            what = f"--from-json {args.from_json}: not a readable JSON file"
            raise IkktError(f"{what} ({exc})") from None
    else:
        result = run(
            args.quick,
            args.seeds,
            args.sigmas,
            args.methods,
            args.tasks,
            args.refine_max_iterations,
            args.refine_seeds,
            checkpoint=_writer(args.json) if args.json else None,
        )
    if args.json:
        write_json_atomic(args.json, result)
    if args.plot:
        plot_errors(result, args.plot)
    print(format_table(result))
    print("".join(f"wrote {p}\n" for p in (args.json, args.plot) if p), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
