"""Benchmark of time-dependent weights, key-time discovery and time alignment (issue 15).

Run ``ikkt bench keytimes [--quick] --json PATH``. The JSON is a list of rows:

* ``{"case": "box_slide_per_demo_C", "sigma", "seed", "demo", "true_C", "found_C",
  "confidence", "loss_rank", "full_profile_loss_rank", "loss_only_C", "feasible_candidates",
  "candidates", "scan_seconds",
  "learn_seconds", "scan_over_learn", "scan_seconds_full_profile",
  "full_profile_scan_over_learn", "scan_seconds_factory", "factory_scan_over_learn",
  "max_rel_error", "known_C_max_rel_error", "learner"}``: box sliding (T = 50, τ = 0.1 s) with each
  demonstration touching at its own ``C`` (25 + offsets within ±5), unknown to the learner;
  every candidate ``C`` the problem allows (2..49) is scanned. ``scan_seconds``: the default
  scan with :class:`~ikkt.learning.keytimes.KeyedProblem` (every candidate's constraints
  checked, the loss at the feasible ones; evaluations, candidate systems, alternation; without
  the final learning); ``scan_seconds_full_profile``: the loss at every candidate
  (``profile="all"``); ``scan_seconds_factory``: the full profile through a plain factory
  (``box_slide_problem(C=t)``, a problem per candidate); ``learn_seconds``: one
  learning (:func:`~ikkt.learning.multi.learn_multi`) of the same demonstrations at their
  true ``C``; medians of alternating runs in this process. ``loss_only_C``: the argmin of the
  full stationarity-loss profile at the final θ, ignoring feasibility, and
  ``full_profile_loss_rank`` the number of candidates with a lower loss than ``found_C``
  (what the plain loss alone would do). ``max_rel_error``: θ learned at the
  found ``C`` vs θ*, over the identifiable parameters (``pos C`` is fixed by the ``touch``
  equality and unidentifiable); ``known_C_max_rel_error``: the same with the true ``C``.
* ``{"case": "rbf", "sigma", "seed", "max_rel_error", "learner"}``: the via-point precision of
  :func:`ikkt.experiments.keytimes.rbf_problem` as 5 Gaussian RBFs.
* ``{"case": "drawer_speeds", "sigma", "method", "max_rel_error", "vs_true_max_rel_error"}``:
  drawer closing at T = 30 and T = 20 (τ = 0.1 s; two speeds); θ from half of the
  demonstrations at each speed vs θ from the equal-speed (T = 30) ones (relative error over
  the parameters whose equal-speed θ ≥ 1e-3, ``compared_parameters``; ``max_abs_diff`` over
  all; both θ normalised to Σθ = 1); ``method``
  ``"per_demo_problem"`` (exact) or ``"time_warp"`` (warped onto the T = 30 problem).

Every case has ``"learner": "plain"`` rows (plain inverse KKT) and, at σ > 0,
``"learner": "robust"`` rows (:mod:`ikkt.bench.keytimes_robust`: the robust learner over
per-demonstration problems, with its Cramér–Rao bound and efficiency). OpenBLAS is limited to one
thread unless ``OPENBLAS_NUM_THREADS`` is set (threaded small BLAS-3 calls are ~100× slower on
a loaded 2-core machine). Timings on a shared machine are noisy: compare the ratios.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ikkt.cli.args import ArgumentParser, output_path
from ikkt.demos import Demonstration, add_noise
from ikkt.experiments import box_slide, drawer
from ikkt.experiments import keytimes as ek
from ikkt.learning import LearnOptions, learn, max_relative_error
from ikkt.learning.alignment import align_demos, learn_timed
from ikkt.learning.keytimes import KeyTimeOptions, scan_key_times
from ikkt.learning.multi import learn_multi
from ikkt.robots import panda, pr2_right_arm

from . import keytimes_robust as kr

Row = dict[str, Any]
#: drawer rows: relative errors over the parameters whose equal-speed θ is at least this
MIN_COMPARED = 1e-3


def _median_alternating(fns: Sequence[Callable[[], float]], runs: int) -> list[float]:
    """Medians of ``runs`` alternating calls of each ``fn`` (each returns its seconds)."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(runs):
        for i, f in enumerate(fns):
            times[i].append(f())
    return [statistics.median(t) for t in times]


def box_slide_rows(quick: bool) -> list[Row]:
    """The per-demonstration-contact box-slide rows (module docstring)."""
    T = 50
    offsets = (-5, -2, 3, 5) if quick else (-5, -3, -1, 2, 4, 5)
    contacts = [25 + o for o in offsets]
    robot = panda()
    clean = ek.box_slide_demos(contacts, T, robot)
    true_pbs = [box_slide.box_slide_problem(T, C=c, robot=robot) for c in contacts]
    ids = [k for k in box_slide.PARAMETERS if k != "pos C"]
    crb1 = kr.crb_at(true_pbs, clean, box_slide.THETA_TRUE, ids)
    keyed = ek.keyed_box_slide(T, robot)
    rows = []
    for sigma, seeds in ((0.0, (0,)), (1e-5, (1,)), (1e-4, (1,) if quick else (1, 2, 3, 4, 5))):
        for seed in seeds:
            demos = add_noise(clean, sigma, np.random.default_rng(seed))
            rows += _box_slide_run(demos, contacts, sigma, seed, 3 if quick else 5, T)
            if sigma > 0:
                kopt = KeyTimeOptions(learn_options=box_slide.learn_options(True))
                truth = (box_slide.THETA_TRUE, kr.scaled(crb1, sigma), ids)
                rows += kr.box_slide_rows(
                    keyed, demos, true_pbs, contacts, kopt, truth, sigma, seed
                )
    return rows


def _box_slide_run(
    demos: list[Demonstration], contacts: list[int], sigma: float, seed: int, runs: int, T: int
) -> list[Row]:
    """One noise draw: the scan, its timing against one learning at the true C, and θ."""
    robot = panda()
    keyed = ek.keyed_box_slide(T, robot)
    true_pbs = [box_slide.box_slide_problem(T, C=c, robot=robot) for c in contacts]
    lopt = box_slide.learn_options(sigma > 0)
    kopt = KeyTimeOptions(learn_options=lopt)
    ids = [k for k in box_slide.PARAMETERS if k != "pos C"]
    res = scan_key_times(keyed, demos, kopt)

    def build(t: int) -> Any:
        return box_slide.box_slide_problem(T, C=t, robot=robot)

    def learn_known() -> float:
        t0 = time.perf_counter()
        learn_multi(true_pbs, demos, lopt)
        return time.perf_counter() - t0

    full = replace(kopt, profile="all")
    s_keyed, s_full, s_fact, s_learn = _median_alternating(
        [
            lambda: scan_key_times(keyed, demos, kopt).scan_seconds,
            lambda: scan_key_times(keyed, demos, full).scan_seconds,
            lambda: scan_key_times(build, demos, full).scan_seconds,
            learn_known,
        ],
        runs,
    )
    known = learn_multi(true_pbs, demos, lopt)
    full_res = scan_key_times(keyed, demos, full)
    err = max_relative_error(res.theta, box_slide.THETA_TRUE, ids)
    err_known = max_relative_error(known.theta, box_slide.THETA_TRUE, ids)
    return [
        {
            "case": "box_slide_per_demo_C",
            "sigma": sigma,
            "seed": seed,
            "demo": d.name,
            "true_C": c,
            "found_C": prof.found,
            "confidence": prof.confidence,
            "loss_rank": prof.loss_rank,
            "full_profile_loss_rank": fp.loss_rank,
            "loss_only_C": int(fp.candidates[int(np.argmin(fp.loss))]),
            "feasible_candidates": int(prof.feasible.sum()),
            "candidates": int(prof.candidates.size),
            "scan_seconds": s_keyed,
            "learn_seconds": s_learn,
            "scan_over_learn": s_keyed / s_learn,
            "scan_seconds_full_profile": s_full,
            "full_profile_scan_over_learn": s_full / s_learn,
            "scan_seconds_factory": s_fact,
            "factory_scan_over_learn": s_fact / s_learn,
            "max_rel_error": err,
            "known_C_max_rel_error": err_known,
            "learner": "plain",
        }
        for d, c, prof, fp in zip(demos, contacts, res.profiles, full_res.profiles, strict=True)
    ]


def rbf_rows(quick: bool, figure: str | Path | None = None) -> list[Row]:
    """The time-basis rows (module docstring); with ``figure``, ``w(t)`` true vs learned (first
    seed of each σ) as a PNG there."""
    pb = ek.rbf_problem(30)
    theta = ek.rbf_theta()
    clean = ek.optimal_demos(pb, theta, ek.rbf_scenes(pb, 4 if quick else 8))
    rows = []
    learned: dict[str, dict[str, float]] = {}
    std: dict[str, dict[str, float]] = {}
    crb1 = kr.crb_at(pb, clean, theta, pb.parameters)
    for sigma, seeds in ((0.0, (0,)), (1e-5, (1,)), (1e-4, (1,) if quick else tuple(range(1, 11)))):
        for seed in seeds:
            demos = add_noise(clean, sigma, np.random.default_rng(seed))
            opt = LearnOptions(
                active_tol=max(1e-4, 3 * sigma),
                constraint_violations="report" if sigma else "error",
            )
            res = learn(pb, demos, opt)
            learned.setdefault(f"plain, σ = {sigma:g} rad", res.theta)
            rows.append(
                {
                    "case": "rbf",
                    "sigma": sigma,
                    "seed": seed,
                    "max_rel_error": max_relative_error(res.theta, theta),
                    "learner": "plain",
                }
            )
            if sigma > 0:
                row, robust = kr.rbf_row(pb, demos, theta, kr.scaled(crb1, sigma), sigma, seed)
                rows.append(row)
                label = f"robust, σ = {sigma:g} rad (±std)"
                if robust is not None and sigma == 1e-4 and label not in learned:
                    learned[label], std[label] = robust.theta, robust.std
    if figure is not None:
        ek.plot_weight_profile(
            pb, "via", theta, learned, figure, std=std, title="via-point weight w(t)"
        )
    return rows


def drawer_rows(quick: bool) -> list[Row]:
    """The two-speed drawer rows (module docstring)."""
    robot = pr2_right_arm()
    drs = drawer.default_drawers()
    slow = ek.drawer_demos(30, drs, robot)
    fast = ek.drawer_demos(20, drs, robot)

    def build(d: Demonstration) -> Any:
        return ek.timed_drawer_problem(d.T, d.tau or 0.1, robot)

    pb30 = ek.timed_drawer_problem(30, 0.1, robot)
    truth = ek.drawer_theta(pb30)
    rows = []
    draws = [(0.0, 7), (1e-5, 7), (1e-4, 7)] + ([] if quick else [(1e-4, s) for s in range(8, 12)])
    for sigma, seed in draws:
        rng = np.random.default_rng(seed)
        s_n = add_noise(slow, sigma, rng)
        f_n = add_noise(fast, sigma, rng)
        lopt = LearnOptions(
            active_tol=max(1e-4, 3 * sigma), constraint_violations="report" if sigma else "error"
        )
        equal, _ = learn_timed(build, s_n, lopt)
        mixed = [s_n[0], f_n[1], s_n[2], f_n[3]]
        two, _ = learn_timed(build, mixed, lopt)
        keys30 = [drawer.approach_time(pb30), ek.contact_time(pb30)]
        fast_keys = [
            [drawer.approach_time(build(d)), ek.contact_time(build(d))] for d in mixed[1::2]
        ]
        warped = align_demos(pb30, mixed[1::2], fast_keys, keys30)
        warp = learn(pb30, [mixed[0], warped[0], mixed[2], warped[1]], lopt)
        eq_th = equal.theta  # type: ignore[attr-defined]
        big = [k for k, v in eq_th.items() if v >= MIN_COMPARED]
        for method, th in (("per_demo_problem", two.theta), ("time_warp", warp.theta)):  # type: ignore[attr-defined]
            rows.append(
                {
                    "case": "drawer_speeds",
                    "sigma": sigma,
                    "seed": seed,
                    "method": method,
                    "max_rel_error": max_relative_error(th, eq_th, big),
                    "compared_parameters": big,
                    "max_abs_diff": max(abs(th[k] - eq_th[k]) for k in eq_th),
                    "vs_true_max_rel_error": max_relative_error(th, truth),
                    "equal_speed_vs_true_max_rel_error": max_relative_error(eq_th, truth),
                    "learner": "plain",
                }
            )
        if sigma > 0:
            wdemos = [mixed[0], warped[0], mixed[2], warped[1]]
            clean = (truth, slow, [slow[0], fast[1], slow[2], fast[3]])
            noisy = (s_n, mixed, wdemos)
            rows += kr.drawer_rows(build, noisy, pb30, clean, (sigma, seed), MIN_COMPARED)
    return rows


def run(
    quick: bool = False, json_path: str | Path | None = None, figure: str | Path | None = None
) -> list[Row]:
    """All rows (module docstring); written to ``json_path`` if given (``figure``: the rbf
    case's ``w(t)`` plot)."""
    rows = box_slide_rows(quick) + rbf_rows(quick, figure) + drawer_rows(quick)
    blas = os.environ.get("OPENBLAS_NUM_THREADS")
    for r in rows:
        r["openblas_num_threads_env"] = blas
    if json_path is not None:
        from ikkt.files import write_json_atomic

        write_json_atomic(Path(json_path), rows)
    return rows


def format_table(rows: Sequence[Row]) -> str:
    """A plain-text summary of the rows."""
    lines = []
    for r in rows:
        if r.get("learner") == "robust":
            lines.append(_robust_line(r))
        elif r["case"] == "box_slide_per_demo_C":
            lines.append(
                f"box_slide σ={r['sigma']:g} seed={r['seed']} {r['demo']:<16} C {r['true_C']:>2} "
                f"-> {r['found_C']:>2} (loss alone {r['loss_only_C']:>2}) "
                f"conf {r['confidence']:.2f} scan/learn "
                f"{r['scan_over_learn']:.2f} (full {r['full_profile_scan_over_learn']:.2f}, "
                f"factory {r['factory_scan_over_learn']:.2f}) "
                f"err {r['max_rel_error']:.2e} (known C {r['known_C_max_rel_error']:.2e})"
            )
        elif r["case"] == "rbf":
            lines.append(f"rbf σ={r['sigma']:g} seed={r['seed']} err {r['max_rel_error']:.2e}")
        else:
            lines.append(
                f"drawer_speeds σ={r['sigma']:g} seed={r.get('seed')} {r['method']:<17} "
                f"vs equal-speed {r['max_rel_error']:.2e} vs θ* {r['vs_true_max_rel_error']:.2e}"
            )
    return "\n".join(lines)


def _robust_line(r: Row) -> str:
    """One robust row as text."""

    def f(v: Any) -> str:
        return "—" if v is None else f"{v:.2e}"

    head = f"robust {r['case']} σ={r['sigma']:g}"
    if r.get("failed") and r["case"] == "drawer_speeds":
        head += f" seed={r['seed']} {r['method']}"
    if r.get("failed"):
        return f"{head} FAILED after {r['seconds']:.1f} s: {r['failed']}"
    if r["case"] == "box_slide_per_demo_C":
        return (
            f"{head} seed={r['seed']} {r['demo']:<16} C {r['true_C']:>2} -> {r['found_C']:>2} "
            f"err {f(r['max_rel_error'])} (known C {f(r.get('known_C_max_rel_error'))}) "
            f"eff {f(r['efficiency'])} ({r['seconds']:.1f} s)"
        )
    if r["case"] == "rbf":
        return (
            f"{head} seed={r['seed']} err {f(r['max_rel_error'])} eff {f(r['efficiency'])} "
            f"max z {r['max_z']:.2f} ({r['seconds']:.1f} s)"
        )
    return (
        f"{head} seed={r['seed']} {r['method']:<17} vs equal-speed {f(r['max_rel_error'])} "
        f"(max z {f(r.get('max_z_vs_equal_speed'))}) vs θ* {f(r.get('vs_true_max_rel_error'))}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt bench keytimes``: OpenBLAS limited to one thread unless OPENBLAS_NUM_THREADS is set
    (numpy is loaded before this runs, so the setting takes effect in a child process)."""
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        args_list = list(sys.argv[1:] if argv is None else argv)
        cmd = [sys.executable, "-m", "ikkt.cli", "bench", "keytimes", *args_list]
        return subprocess.call(cmd, env=env)
    ap = ArgumentParser(prog="ikkt bench keytimes", description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the rows as JSON")
    ap.add_argument("--quick", action="store_true", help="reduced version (about a minute)")
    ap.add_argument(
        "--figure", type=output_path, metavar="PNG", help="write the rbf case's w(t) plot"
    )
    args = ap.parse_args(argv)
    rows = run(quick=args.quick, json_path=args.json, figure=args.figure)
    print(format_table(rows))
    print("".join(f"wrote {p}\n" for p in (args.json, args.figure) if p), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
