"""Mismatched demonstrations: a demonstrator whose cost the learner's features cannot express.

The scene is the box slide (:mod:`ikkt.experiments.box_slide`). The demonstrator minimises a
*richer hidden cost*: the learner's eight features with θ* (:data:`box_slide.THETA_TRUE`)
plus a **posture** term the learner does not have, ``α · Σ_t ‖x_t − x_home‖²`` (a person who
keeps the arm near a comfortable posture), and its recordings carry white noise
(:data:`NOISE_SIGMA`). For each strength ``α`` of the hidden term (:data:`ALPHAS`; ``α = 0`` is
the matched case) the learners see the noisy demonstrations of the training placements; every
method re-plans the held-out placements with the learner's problem and is compared with the
demonstrator's own (noise-free) motions there.

What it shows: how gracefully the held-out distance grows with the mismatch, per method, and
that the misfit is *reported*: the plain learner's ``objective_relative`` (the share of the
cost gradient no θ explains) and per-demonstration KKT residuals, refinement's RMS residual
[rad] and the robust learner's own misfit (χ²/dof of its corrected trajectories) grow with ``α``.

``ikkt reproduce mismatch [--json PATH] [--plots DIR] [--noise S] [--seed S] [--quick]``.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ikkt import progress
from ikkt.demos import Demonstration, add_noise
from ikkt.features import JointPosition
from ikkt.learning import RefineOptions, kkt_learner, refine_learner, robust_learner
from ikkt.learning.heldout import Learner
from ikkt.problem import MotionProblem
from ikkt.solve import Solution

from . import box_slide as bs
from . import heldout_tables
from .runner import run_experiment

log = logging.getLogger(__name__)
#: strengths of the hidden posture term (θ of the hidden parameter, beside Σθ* = 1)
ALPHAS = (0.0, 0.002, 0.01, 0.05)
#: the strength shown as the experiment's main table
MAIN_ALPHA = 0.01
#: noise of the demonstrations [rad] (white, every joint value)
NOISE_SIGMA = 2e-4
#: fixed scale of the hidden posture term per rad²
POSTURE_SCALE = 1.0
HIDDEN = "posture (hidden)"


def hidden_problem(T: int) -> MotionProblem:
    """The demonstrator's problem: the box slide plus the hidden posture term."""
    pb = bs.box_slide_problem(T=T)
    rob = pb.robot
    pb.add_cost(JointPosition(rob, target=rob.home), "all", param=HIDDEN, weight=POSTURE_SCALE)
    return pb


def hidden_theta(alpha: float) -> dict[str, float]:
    """θ* of the learner's features and ``α`` on the hidden term."""
    return {**bs.THETA_TRUE, HIDDEN: float(alpha)}


def demonstrations(
    hidden: MotionProblem, placements: Sequence[bs.Placement], alpha: float
) -> list[Demonstration]:
    """The demonstrator's optimal motions (noise-free) at ``placements``."""
    demos, _ = bs.generate_demos(hidden, placements, theta=hidden_theta(alpha))
    return demos


def reproduce(
    quick: bool = False,
    plots_dir: str | Path | None = None,
    noise_sigma: float = NOISE_SIGMA,
    seed: int = 0,
    robust: Learner | None = None,
    draws: int | None = None,
) -> dict[str, Any]:
    """The held-out table for every strength of the hidden term.

    Args:
        quick: reduced version (T = 20, 4 + 2 placements, α ∈ {0, 0.01}, 3 draws) for tests.
        plots_dir: folder for the PNG figures (``None``: no plots).
        noise_sigma: noise [rad] on the training demonstrations.
        seed: seed of the noise and of the random draws.
        robust: the ``robust`` rows' learner (default :func:`ikkt.learning.robust_learner`).
        draws: random θ draws (default 50, quick 3).

    Returns:
        ``heldout`` rows (every α, with ``"alpha"``), ``heldout_aggregate`` at
        :data:`MAIN_ALPHA`, ``sweep`` (per α: aggregate and fits), ``degradation``.
    """
    T = 20 if quick else 50
    problem = bs.box_slide_problem(T=T)
    hidden = hidden_problem(T)
    train_pl = bs.default_placements()[:4] if quick else bs.default_placements()
    held_pl = bs.heldout_placements()[::2] if quick else bs.heldout_placements()
    alphas = (0.0, MAIN_ALPHA) if quick else ALPHAS
    n_draws = (3 if quick else heldout_tables.RANDOM_DRAWS) if draws is None else draws
    refine_opts = RefineOptions(max_iterations=2) if quick else None
    learners = {
        "learned": kkt_learner(bs.learn_options(noisy=True)),
        "plain": kkt_learner(bs.learn_options(noisy=True)),
        "refine": refine_learner(bs.learn_options(noisy=True), refine_opts),
    }
    setup = bs.heldout_setup(problem)
    cache: dict[Any, Solution] = {}
    reports, rows, sweep = _sweep(
        problem,
        (hidden, train_pl, held_pl),
        alphas,
        learners,
        setup,
        cache,
        noise_sigma=noise_sigma,
        seed=seed,
        robust=robust_learner() if robust is None else robust,
        draws=n_draws,
    )
    main_rep, main_held = reports[MAIN_ALPHA]
    out: dict[str, Any] = {
        "experiment": "mismatch",
        "quick": quick,
        "robot": problem.robot.name,
        "T": T,
        "noise_sigma": noise_sigma,
        "alphas": list(alphas),
        "main_alpha": MAIN_ALPHA,
        "hidden_term": f"{HIDDEN}: α·{POSTURE_SCALE:g}·Σ_t ‖x_t − x_home‖² [rad²]",
        "train_placements": [p.name for p in train_pl],
        "heldout_placements": [p.name for p in held_pl],
        **heldout_tables.table_json(main_rep),
        "heldout": rows,
        "sweep": sweep,
        "degradation": degradation(sweep),
    }
    with progress.stage("figure data"):
        motions = heldout_tables.figure_motions(main_rep)
    out["figure_data"] = {"frame": bs.TCP, "tau": problem.tau, "x0": problem.x0,
                          "heldout": [{"name": d.name, "demo": d.x} for d in main_held],
                          "heldout_motions": motions}  # fmt: skip
    if plots_dir is not None:
        from .figures import plot_result

        out["plots"] = plot_result(out, plots_dir)
    return out


def _sweep(
    problem: MotionProblem,
    scenes: tuple[MotionProblem, Sequence[bs.Placement], Sequence[bs.Placement]],
    alphas: Sequence[float],
    learners: Mapping[str, Learner],
    setup: heldout_tables.HeldoutSetup,
    cache: dict[Any, Solution],
    *,
    noise_sigma: float,
    seed: int,
    robust: Learner | None,
    draws: int,
) -> tuple[dict[float, Any], list[dict[str, Any]], list[dict[str, Any]]]:
    """The held-out table per α: (reports with their held-out demos, all rows, the sweep)."""
    hidden, train_pl, held_pl = scenes
    rows: list[dict[str, Any]] = []
    sweep: list[dict[str, Any]] = []
    reports = {}
    for alpha in alphas:
        with progress.stage(f"hidden term α = {alpha:g}"):
            rng = np.random.default_rng(seed)
            train = add_noise(demonstrations(hidden, train_pl, alpha), noise_sigma, rng)
            held = demonstrations(hidden, held_pl, alpha)
            rep = heldout_tables.heldout_table(
                problem,
                train,
                held,
                setup,
                learners,
                robust=robust,
                theta_star=bs.THETA_TRUE,
                draws=draws,
                seed=seed,
                cache=cache,
            )
        reports[alpha] = (rep, held)
        rows += [{**r, "alpha": alpha} for r in rep.rows]
        sweep.append({"alpha": alpha, "heldout_aggregate": rep.aggregate, "fits": rep.fits})
    return reports, rows, sweep


def degradation(sweep: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per method: mean held-out ``rms_joint`` [rad] and ``rms_task`` [m] per α (random: the
    median draw), and the misfit measures per α (plain: ``objective_relative``; refine:
    ``rms_rad``)."""
    out: dict[str, Any] = {}
    task: dict[str, Any] = {}
    for entry in sweep:
        for m, a in entry["heldout_aggregate"].items():
            v = a["rms_joint_mean_median"] if "draws" in a else a["rms_joint_mean"]
            w = a["rms_task_mean_median"] if "draws" in a else a["rms_task_mean"]
            out.setdefault(m, {})[str(entry["alpha"])] = v
            task.setdefault(m, {})[str(entry["alpha"])] = w
    misfit: dict[str, Any] = {}
    for entry in sweep:
        fits = entry["fits"]
        misfit[str(entry["alpha"])] = {
            "plain_objective_relative": fits.get("plain", {}).get("objective_relative"),
            "plain_kkt_relative": fits.get("plain", {}).get("kkt_relative"),
            "refine_rms_rad": fits.get("refine", {}).get("rms_rad"),
            "robust_misfit": fits.get("robust", {}).get("misfit"),
        }
    return {"rms_joint_mean": out, "rms_task_mean": task, "misfit": misfit}


def format_table(result: Mapping[str, Any]) -> str:
    """The main α's held-out table, then the degradation and misfit per α."""
    lines = [
        f"Mismatched demonstrations: box slide, {result['robot']}, T={result['T']}, hidden term "
        f"{result['hidden_term']}, noise σ = {result['noise_sigma']:g} rad, "
        f"{len(result['train_placements'])} training / {len(result['heldout_placements'])} "
        "held-out placements",
        f"held-out table at α = {result['main_alpha']:g} (distance to the demonstrator's motions):",
        heldout_tables.format_table(result),
        "",
        "mean held-out rms joint distance [rad] per α (random: median draw):",
    ]
    alphas = [str(a) for a in result["alphas"]]
    for key, unit, scale, fmt in (
        ("rms_joint_mean", "rad", 1.0, ".2e"),
        ("rms_task_mean", "mm", 1e3, ".2f"),
    ):
        if key != "rms_joint_mean":
            lines.append(f"mean held-out rms task distance [{unit}] per α (random: median draw):")
        lines.append(f"{'method':<12} " + " ".join(f"{'α=' + a:>10}" for a in alphas))
        for m, per in result["degradation"][key].items():
            cells = [per.get(a) for a in alphas]
            lines.append(
                f"{m:<12} "
                + " ".join(f"{'—' if v is None else format(v * scale, fmt):>10}" for v in cells)
            )
    lines += ["", "misfit reported by the learners per α:"]
    for a, mis in result["degradation"]["misfit"].items():
        obj = mis["plain_objective_relative"]
        kkt = mis["plain_kkt_relative"] or {}
        worst = max((v for v in kkt.values() if v is not None), default=None)
        ref = mis["refine_rms_rad"]
        lines.append(
            f"  α={a}: plain objective_relative {_f(obj)}, worst per-demo KKT residual "
            f"{_f(worst)}, refine rms {_f(ref)} rad, robust {mis['robust_misfit'] or '—'}"
        )
    return "\n".join(lines)


def _f(v: float | None) -> str:
    return "—" if v is None else f"{v:.3g}"


def _accepted(result: Mapping[str, Any]) -> bool:
    """0 when every table was produced (the experiment measures; it has no pass mark)."""
    return bool(result["heldout"]) and all(e["heldout_aggregate"] for e in result["sweep"])


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt reproduce mismatch [--json PATH] [--plots DIR] [--noise S] [--quick]``."""
    return run_experiment(
        argv,
        prog="ikkt reproduce mismatch",
        description="Mismatched demonstrations: a box-slide demonstrator with a hidden posture "
        "term the learner lacks, with noise; held-out tables per strength of the hidden term.",
        reproduce=reproduce,
        format_table=format_table,
        accepted=_accepted,
        noise_default=NOISE_SIGMA,
        noise_help=f"noise [rad] on the training demonstrations (default {NOISE_SIGMA:g})",
        quick_help="reduced version (T=20, 4+2 placements, α ∈ {0, 0.01}, 3 draws)",
    )
