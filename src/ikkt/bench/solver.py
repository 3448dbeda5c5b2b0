"""Solver honesty benchmark: does :func:`ikkt.optimize` say the truth about its answers?

``ikkt bench solver [--quick] [--scenes N] [--seed S] --json PATH`` solves random Panda reaching
scenes (:func:`ikkt.experiments.reach.reach_problem`, T = 30, 1.5 s) of three classes:

* ``reachable``: the target is the hand position of a random configuration inside the joint
  limits (so it is reachable); the obstacle is far away;
* ``obstacle``: a reachable target and an obstacle centred near the straight hand path from
  the start to the target, so the obstacle constraint is active along the motion;
* ``infeasible``: the target is out of the arm's reach (1.3–1.6 m from the base) or at the
  obstacle's centre (the reach equality and the obstacle inequality contradict each other).

Every scene is solved at every cost scale ``s`` in 1e-4 … 1e4 (θ = s) with tolerances 1e-9
(:data:`OPTIONS`): the default relative stationarity tolerance 1e-7 bounds ``x`` only to about
1e-5 rad on the ill-conditioned scenes (an obstacle right on the path), which is more than the
1e-6 rad the cost scales are compared at. A row per scene and scale records the class,
``converged``, ``reason``, iterations, and:

* ``verified`` (converged rows): an independent check at the returned ``x`` through a fresh
  :class:`ikkt.Evaluation`: every constraint row within the feasibility tolerance, and
  stationarity with multipliers computed here (least squares over the equality rows and the
  inequality rows within ``1e-5`` of active, not the solver's multipliers): relative KKT
  residual ≤ ``acceptable_stationarity`` and inequality multipliers ≥ 0 (to ``1e-6`` of the
  largest);
* ``reason_true`` (non-converged rows): the terms the reason names as violated are violated
  at ``x`` (and the most violated term is among them), or, when the reason says "feasible",
  ``x`` is feasible and not verifiably stationary;
* ``dx_ref``: ``max |x − x_ref|`` [rad] against the same scene's solution at ``s = 1``.

The summary gives per class the converged rate, the verified rate of converged solutions,
the true-reason rate of the others and the largest ``dx_ref`` of converged solutions, and the
acceptance checks: every feasible scene converges at every scale, to the same ``x``
(``≤ 1e-6`` rad), every converged solution verifies, every non-converged reason is true.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

import ikkt
from ikkt import progress
from ikkt.cli.args import ArgumentParser, nonnegative_int, output_path, positive_int
from ikkt.experiments.reach import HAND, OBSTACLE_RADIUS, reach_problem
from ikkt.files import write_json_atomic

Array = NDArray[np.float64]
SCALES = (1e-4, 1e-2, 1.0, 1e2, 1e4)
QUICK_SCALES = (1e-4, 1.0, 1e4)
CLASSES = ("reachable", "obstacle", "infeasible")
#: share of each class among the scenes
CLASS_SHARE = (0.4, 0.4, 0.2)
#: inequality rows within this of active get a multiplier in the verification [m, rad]
VERIFY_ACTIVE_TOL = 1e-5
#: largest x difference between cost scales of one scene [rad]
SAME_X_TOL = 1e-6
#: solver settings of the benchmark (tight enough that converged x is accurate to ≪ 1e-6 rad)
OPTIONS = ikkt.OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-9)


@dataclass(frozen=True)
class Scene:
    """One random scene: its class and environment ``y`` (target, obstacle) [m]."""

    index: int
    kind: str
    target: tuple[float, float, float]
    obstacle: tuple[float, float, float]

    @property
    def y(self) -> dict[str, Array]:
        return {"target": np.array(self.target), "obstacle": np.array(self.obstacle)}


def make_scenes(problem: ikkt.MotionProblem, count: int, seed: int) -> list[Scene]:
    """``count`` random scenes, the classes in the proportions of :data:`CLASS_SHARE`."""
    rng = np.random.default_rng(seed)
    robot = problem.robot
    start = robot.frame_pose(problem.x0, HAND)[0]
    n_reach = int(round(CLASS_SHARE[0] * count))
    n_obst = int(round(CLASS_SHARE[1] * count))
    kinds = ["reachable"] * n_reach + ["obstacle"] * n_obst
    kinds += ["infeasible"] * (count - len(kinds))
    scenes = []
    for i, kind in enumerate(kinds):
        if kind == "infeasible":
            target, obstacle = _infeasible(rng, i)
        else:
            target = _reachable_target(robot, rng, start)
            far = np.array([0.0, -1.5, 2.0])
            obstacle = _obstacle(rng, start, target) if kind == "obstacle" else far
        scenes.append(Scene(i, kind, _tuple(target), _tuple(obstacle)))
    return scenes


def _tuple(v: Sequence[float] | Array) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _reachable_target(robot: ikkt.Robot, rng: np.random.Generator, start: Array) -> Array:
    """The hand position of a random configuration: in front, above the table, 0.4–0.7 m from
    the start (so an obstacle in the middle of the path clears both ends)."""
    while True:
        q = robot.random_configuration(rng, margin=0.15)
        p = robot.frame_pose(q, HAND)[0]
        if p[0] > 0.25 and 0.15 < p[2] < 0.8 and 0.4 < np.linalg.norm(p - start) < 0.7:
            return p


def _obstacle(rng: np.random.Generator, start: Array, target: Array) -> Array:
    """A centre near the middle of the straight hand path, clear of the start and target."""
    mid = 0.5 * (start + target)
    jitter = rng.normal(scale=0.02, size=3)
    return mid + jitter


def _infeasible(rng: np.random.Generator, i: int) -> tuple[Array, Array]:
    if i % 2 == 0:  # out of reach: 1.3-1.6 m from the base
        d = rng.normal(size=3)
        d[2] = abs(d[2])
        d /= np.linalg.norm(d)
        target = d * rng.uniform(1.3, 1.6) + np.array([0.0, 0.0, 0.33])
        return target, np.array([0.0, -1.5, 2.0])
    target = np.array([rng.uniform(0.35, 0.55), rng.uniform(-0.3, 0.3), rng.uniform(0.2, 0.5)])
    return target, target.copy()  # the target at the obstacle's centre


# ------------------------------------------------------------------------------ verification
def verify(
    problem: ikkt.MotionProblem,
    solution: ikkt.Solution,
    y: Mapping[str, Any],
    options: ikkt.OptimizerOptions | None = None,
) -> dict[str, Any]:
    """Independent feasibility and stationarity check of ``solution.x`` (see the module doc).

    Returns:
        ``{"feasible", "stationary", "violation", "kkt_relative", "min_ineq_multiplier",
        "violations"}``; ``stationary`` uses multipliers computed here by least squares.
    """
    opt = options or ikkt.OptimizerOptions()
    term = opt.termination
    ev = problem.evaluate(solution.x, y)
    violation = ev.max_violation()
    lam, min_ineq = _least_squares_multipliers(problem, ev, solution.theta)
    st = ev.stationarity(solution.theta, lam)
    stationary = st.relative <= term.acceptable_stationarity and min_ineq >= 0.0
    return {
        "feasible": bool(violation <= term.tol_violation * (1 + 1e-9)),
        "stationary": bool(stationary),
        "violation": violation,
        "kkt_relative": st.relative,
        "min_ineq_multiplier": min_ineq,
        "violations": ev.violations(),
    }


def _least_squares_multipliers(
    problem: ikkt.MotionProblem, ev: ikkt.Evaluation, theta: Mapping[str, float]
) -> tuple[dict[str, Array], float]:
    """Multipliers minimising ``‖∇f + J_cᵀλ‖₂`` over the (nearly) active rows, by term, and
    the smallest inequality multiplier relative to the largest (0 when there are none)."""
    rows = ev.active_rows(VERIFY_ACTIVE_TOL)
    lam_by_term = {
        t.name: np.zeros((t.times.size, t.feature.dim)) for t in problem.terms if t.kind != "cost"
    }
    if rows.size == 0:
        return lam_by_term, 0.0
    grad = ev.cost_gradient(theta)
    jct = rows.jacobian.T.toarray()  # (N, a): a benchmark check, not a solver path
    lam = np.linalg.lstsq(jct, -grad, rcond=None)[0]
    for k in range(rows.size):
        name = problem.terms[int(rows.term[k])].name
        lam_by_term[name][rows.step[k], rows.row[k]] = lam[k]
    big = float(np.max(np.abs(lam), initial=0.0))
    ineq = lam[rows.inequality]
    smallest = float(np.min(ineq, initial=0.0))
    tol = 1e-6 * big
    return lam_by_term, 0.0 if smallest >= -tol else smallest


def reason_is_true(solution: ikkt.Solution, check: Mapping[str, Any], tol_violation: float) -> bool:
    """Whether a non-converged solution's ``reason`` describes ``x`` truly (see the module doc).

    Args:
        solution: the solution.
        check: :func:`verify` of it.
        tol_violation: the feasibility tolerance the solver used.
    """
    reason = solution.reason
    tol = tol_violation
    violations: Mapping[str, float] = check["violations"]
    named = [t for t in violations if f"{t} (violation" in reason]
    if named:
        worst = max(violations, key=lambda t: violations[t])
        return all(violations[t] > tol for t in named) and worst in named
    if "feasible" in reason:
        return bool(check["feasible"] and not check["stationary"])
    return False


# ------------------------------------------------------------------------------ the run
def solve_scene(
    problem: ikkt.MotionProblem, scene: Scene, scales: Sequence[float]
) -> list[dict[str, Any]]:
    """One row per cost scale (the reference ``x`` is the solution at scale 1)."""
    rows, xs = [], {}
    for s in scales:
        t0 = time.perf_counter()
        sol = ikkt.optimize(problem, {"transition": s}, scene.y, options=OPTIONS)
        seconds = time.perf_counter() - t0
        check = verify(problem, sol, scene.y, OPTIONS)
        xs[s] = sol.x
        rows.append(
            {
                "scene": scene.index,
                "class": scene.kind,
                "scale": s,
                "converged": sol.converged,
                "reason": sol.reason,
                "iterations": sol.iterations,
                "outer_iterations": sol.outer_iterations,
                "seconds": seconds,
                "max_violation": sol.max_violation,
                "kkt_residual_rel": sol.kkt_residual_rel,
                "active_obstacle_rows": int(sol.active["obstacle"].sum()),
                "verified": bool(check["feasible"] and check["stationary"])
                if sol.converged
                else None,
                "verify": {k: v for k, v in check.items() if k != "violations"},
                "reason_true": None
                if sol.converged
                else reason_is_true(sol, check, OPTIONS.termination.tol_violation),
            }
        )
    ref = xs.get(1.0, xs[scales[0]])
    for row, s in zip(rows, scales, strict=True):
        row["dx_ref"] = float(np.max(np.abs(xs[s] - ref)))
    return rows


def summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Per class rates and the acceptance checks (see the module docstring)."""
    per: dict[str, Any] = {}
    for kind in CLASSES:
        sel = [r for r in rows if r["class"] == kind]
        conv = [r for r in sel if r["converged"]]
        nonc = [r for r in sel if not r["converged"]]
        per[kind] = {
            "scenes": len({r["scene"] for r in sel}),
            "solves": len(sel),
            "converged_rate": len(conv) / len(sel) if sel else None,
            "verified_rate": sum(bool(r["verified"]) for r in conv) / len(conv) if conv else None,
            "reason_true_rate": sum(bool(r["reason_true"]) for r in nonc) / len(nonc)
            if nonc
            else None,
            "max_dx_ref": max((r["dx_ref"] for r in conv), default=None),
            "median_iterations": float(np.median([r["iterations"] for r in sel])) if sel else None,
            "obstacle_active_rate": sum(r["active_obstacle_rows"] > 0 for r in sel) / len(sel)
            if sel
            else None,
        }
    feasible = [r for r in rows if r["class"] != "infeasible"]
    conv = [r for r in rows if r["converged"]]
    nonc = [r for r in rows if not r["converged"]]
    checks = {
        "feasible_all_converged": all(r["converged"] for r in feasible),
        "feasible_same_x": all(r["dx_ref"] <= SAME_X_TOL for r in feasible if r["converged"]),
        "converged_all_verified": all(r["verified"] for r in conv),
        "nonconverged_reasons_true": all(r["reason_true"] for r in nonc),
        "infeasible_never_converged": not any(
            r["converged"] for r in rows if r["class"] == "infeasible"
        ),
    }
    return {"classes": per, "checks": checks, "accepted": all(checks.values())}


def run(scenes: int, scales: Sequence[float], seed: int = 0) -> dict[str, Any]:
    """Make the scenes, solve each at every scale, summarise."""
    t0 = time.perf_counter()
    problem, _ = reach_problem(T=30, duration=1.5)
    rows: list[dict[str, Any]] = []
    for scene in progress.track(make_scenes(problem, scenes, seed), "solver honesty: scenes",
                                total=scenes, unit="scene"):  # fmt: skip
        rows += solve_scene(problem, scene, scales)
    return {
        "benchmark": "solver honesty",
        "problem": {"T": problem.T, "tau": problem.tau, "obstacle_radius": OBSTACLE_RADIUS},
        "tolerances": {
            "violation": OPTIONS.termination.tol_violation,
            "stationarity": OPTIONS.termination.tol_stationarity,
            "verify_stationarity": OPTIONS.termination.acceptable_stationarity,
            "same_x": SAME_X_TOL,
        },
        "scenes": scenes,
        "scales": list(scales),
        "seed": seed,
        "summary": summary(rows),
        "rows": rows,
        "seconds": time.perf_counter() - t0,
    }


def format_summary(result: Mapping[str, Any]) -> str:
    s = result["summary"]
    lines = [
        f"{result['scenes']} scenes x {len(result['scales'])} cost scales "
        f"({', '.join(f'{v:g}' for v in result['scales'])}), {result['seconds']:.1f} s",
        f"{'class':<11} {'scenes':>6} {'converged':>9} {'verified':>8} {'reason ok':>9} "
        f"{'max dx':>9} {'med it':>6}",
    ]

    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.0f}%"

    for kind, c in s["classes"].items():
        dx = "-" if c["max_dx_ref"] is None else f"{c['max_dx_ref']:.1e}"
        lines.append(
            f"{kind:<11} {c['scenes']:>6} {pct(c['converged_rate']):>9} "
            f"{pct(c['verified_rate']):>8} {pct(c['reason_true_rate']):>9} {dx:>9} "
            f"{c['median_iterations'] or 0:>6.0f}"
        )
    lines += [f"  {k}: {v}" for k, v in s["checks"].items()]
    lines.append("accepted" if s["accepted"] else "NOT accepted")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = ArgumentParser(prog="ikkt bench solver", description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the rows as JSON")
    ap.add_argument("--quick", action="store_true", help="12 scenes, 3 cost scales")
    ap.add_argument("--scenes", type=positive_int, help="number of scenes (default 100)")
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="random seed of the scenes")
    args = ap.parse_args(None if argv is None else list(argv))
    scenes = args.scenes or (12 if args.quick else 100)
    result = run(scenes, QUICK_SCALES if args.quick else SCALES, args.seed)
    print(format_summary(result))
    if args.json:
        print(f"wrote {write_json_atomic(args.json, result)}")
    return 0 if result["summary"]["accepted"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
