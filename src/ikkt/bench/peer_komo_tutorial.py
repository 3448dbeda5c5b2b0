"""KOMO configured the way rai's own tutorials configure it, beside the aligned translation.

The aligned translation (:func:`ikkt.bench.peers.komo_reach`) hands KOMO ikkt's raw objective
(rows ∝ T²) with constraints at scale 1. rai's tutorials (``rai-tutorials/komo_1_intro``,
the path examples) and its shipped helper (``robotic.manipulation.KOMO_ManipulationHelper``)
build a path problem as

* ``komo.addControlObjective([], 2, 1e0)``: acceleration rows ``√τ_K · Δ²x / τ_K²``
  (KOMO-NOTES.md: the extra ``√τ_K`` makes the total control cost independent of the number
  of slices), with KOMO's step ``τ_K = 1/T`` (one phase of ``T`` slices);
* task constraints with ``scale=[1e1]`` (``FS.position`` ``OT.eq`` and ``FS.negDistance``
  ``OT.ineq`` here); joint limits stay KOMO's box bounds;
* ``NLP_Solver`` with ``damping=0.1`` (as ``KOMO_ManipulationHelper.solve``) and
  ``stepMax=1``; ``muInit``, ``muInc`` and every other option at its default.

That is the same problem up to a positive factor on the cost: KOMO's objective is
``c · f_ikkt`` with ``c = (√τ_K · (τ/τ_K)²)² = 16/T`` for the reach task (τ = 2/T), and each
constraint row is 10× ikkt's (same feasible set). The minimisers coincide; KOMO's duals
``λ_K`` are ikkt's multipliers times ``c/10``. :func:`forward_komo_configs` verifies all of it
row by row and times ikkt, aligned KOMO and tutorial KOMO (at ``stopTolerance`` 1e-8 and
1e-4) alternately in one process.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import peers
from .peer_kkt import kkt_ls

#: ``addControlObjective([], 2, TUTORIAL_CONTROL_SCALE)`` as in rai's path tutorials
TUTORIAL_CONTROL_SCALE = 1.0
#: task constraints ``scale=[1e1]`` as in rai's tutorials
TUTORIAL_CONSTRAINT_SCALE = 10.0
#: ``NLP_Solver.setOptions`` besides ``stopTolerance`` (all others at their defaults)
TUTORIAL_OPTIONS: dict[str, float] = {"damping": 0.1, "stepMax": 1.0}
#: the tight tolerance (equal accuracy with ikkt) and a practical one
TUTORIAL_TOLERANCES = (1e-8, 1e-4)
#: ``NLP_Solver``'s default ``stopEvals``: a run that reaches it has not converged
KOMO_STOP_EVALS = 1000
#: a "feasible" KOMO result violating a row by more than this [m] is not a solution
KOMO_MAX_VIOLATION = 1e-4


def komo_tutorial(pb: Any, y: Mapping[str, Any], config: Any = None) -> peers.KomoProblem:
    """The reach problem in rai's tutorial form (see the module docstring)."""
    return peers.komo_reach(
        pb,
        y,
        config=config,
        control_scale=TUTORIAL_CONTROL_SCALE,
        constraint_scale=TUTORIAL_CONSTRAINT_SCALE,
    )


def cost_factor(pb: Any, kp: peers.KomoProblem) -> float:
    """``c`` with ``f_komo = c · f_ikkt`` (one uniformly weighted cost term, θ = 1).

    Raises:
        NotImplementedError: the problem has several cost terms or non-uniform weights.
    """
    costs = [t for t in pb.terms if t.kind == "cost"]
    w = pb.weights(None)
    if len(costs) != 1 or not np.allclose(w, w[0]):
        raise NotImplementedError("the cost factor needs one uniformly weighted cost term")
    return float(kp.cost_scale[costs[0].name] ** 2 / w[0])


def solve_komo_configured(
    kp: peers.KomoProblem,
    init: Any,
    tol: float,
    options: Mapping[str, float] | None = None,
    dual_factor: float = 1.0,
) -> peers.KomoResult:
    """``ry.NLP_Solver`` from ``init`` with ``stopTolerance=tol`` and ``options``.

    Multipliers are returned in ikkt's scaling: KOMO's duals times ``dual_factor``
    (``constraint_scale / c`` for the tutorial form, 1 for the aligned one).
    """
    ry = peers._import_robotic()
    t0 = time.perf_counter()
    solver = ry.NLP_Solver(kp.komo.nlp(), verbose=0)
    solver.setOptions(stopTolerance=tol, **dict(options or {}))
    solver.setInitialization(np.ascontiguousarray(init, dtype=float).ravel())
    ret = solver.solve()
    dt = time.perf_counter() - t0
    x = np.asarray(ret.x, dtype=float).reshape(np.shape(init))
    dual = np.asarray(solver.dual, dtype=float)
    mult = {
        name: dual[idx] * dual_factor
        for name, idx in kp.rows.items()
        if kp.types[idx.flat[0]] != "sos"
    }
    return peers.KomoResult(x, mult, dt, int(ret.evals), bool(ret.feasible))


def _config_text(tol: float, tutorial: bool) -> str:
    if not tutorial:
        return (
            f"aligned: addObjective(qItself, sos, order=2, scale=τ_K²/τ²), constraints scale 1; "
            f"NLP_Solver stopTolerance={tol:g}, other options default"
        )
    opts = ", ".join(f"{k}={v:g}" for k, v in TUTORIAL_OPTIONS.items())
    return (
        f"tutorial: addControlObjective([], 2, {TUTORIAL_CONTROL_SCALE:g}), constraints "
        f"scale=[{TUTORIAL_CONSTRAINT_SCALE:g}], joint limits as box bounds; NLP_Solver "
        f"stopTolerance={tol:g}, {opts}, other options default"
    )


def forward_komo_configs(
    T: int, runs: int, tolerances: Sequence[float] = TUTORIAL_TOLERANCES
) -> list[dict[str, Any]]:
    """ikkt vs KOMO aligned (1e-8) vs KOMO tutorial (each of ``tolerances``) at horizon ``T``.

    All solves start from ikkt's default initial trajectory (x0 repeated) and are timed
    alternately (one warm-up each) in this process. Benchmark ``"forward-komo-configs"``.
    """
    from ikkt.experiments.reach import reach_problem
    from ikkt.solve import optimize

    pb, y = reach_problem(T=T)
    kp_a = peers.komo_reach(pb, y)
    kp_t = komo_tutorial(pb, y)
    c = cost_factor(pb, kp_t)
    rng = np.random.default_rng(0)
    x_test = pb.initial_trajectory() + 0.1 * rng.standard_normal((pb.T, pb.n))
    align_a = peers.komo_alignment(pb, y, kp_a, x_test)
    align_t = peers.komo_alignment(pb, y, kp_t, x_test)
    cost_test = pb.evaluate(x_test, y).cost()
    factor_measured = peers.komo_cost(kp_t, x_test) / cost_test
    x0 = pb.initial_trajectory()
    dual_t = TUTORIAL_CONSTRAINT_SCALE / c
    fns = [
        lambda: optimize(pb, None, y),
        lambda: solve_komo_configured(kp_a, x0, peers.KOMO_TOL),
        *[
            (lambda tol=tol: solve_komo_configured(kp_t, x0, tol, TUTORIAL_OPTIONS, dual_t))
            for tol in tolerances
        ],
    ]
    res = peers._alternate(fns, runs)
    (t_i, sol) = res[0]
    med_i = float(statistics.median(t_i))
    common = {"tau": pb.tau, "N": pb.N}
    bench, task = "forward-komo-configs", "panda_reach"
    rows = [
        peers._row(bench, task, T, "ikkt", t_i, med_i, 0.0, komo_config=None,
                   converged=sol.converged, iterations=sol.iterations,
                   options="OptimizerOptions() defaults (tol_stationarity 1e-7, "
                   "tol_violation 1e-6)", **kkt_ls(pb, y, sol.x),
                   kkt_rel_own=peers.kkt_measures(pb, y, sol.x, sol.multipliers)["kkt_rel"],
                   **common),
    ]  # fmt: skip
    specs = [("aligned", peers.KOMO_TOL, kp_a, align_a, 1.0, 1.0)]
    specs += [("tutorial", tol, kp_t, align_t, c, TUTORIAL_CONSTRAINT_SCALE) for tol in tolerances]
    for (cfg, tol, kp, align, fac, cscale), (t_k, kr) in zip(specs, res[1:], strict=True):
        rows.append(
            peers._row(bench, task, T, "komo", t_k, med_i, float(np.max(np.abs(kr.x - sol.x))),
                       komo_config=cfg, stop_tolerance=tol, converged=kr.feasible,
                       iterations=kr.evals, options=_config_text(tol, cfg == "tutorial"),
                       cost_factor=fac, cost_factor_measured=(
                           factor_measured if cfg == "tutorial" else
                           peers.komo_cost(kp, x_test) / cost_test),
                       constraint_scale=cscale, cost_komo=peers.komo_cost(kp, kr.x),
                       **kkt_ls(pb, y, kr.x),
                       kkt_rel_own=peers.kkt_measures(pb, y, kr.x, kr.multipliers)["kkt_rel"],
                       **align, **common)
        )  # fmt: skip
    from .peer_rows import set_status

    rows[0]["status"] = "ok"
    for r in rows[1:]:
        set_status(r, komo_converged(r["converged"], r["iterations"], r["max_violation"]),
                   r["solution_max_diff"])  # fmt: skip
    return rows


def komo_converged(feasible: bool, evals: int, max_violation: float) -> bool:
    """KOMO converged: ``feasible``, stopped before ``stopEvals`` and no row violated > 1e-4.

    KOMO's ``feasible`` flag has been seen with a 0.03 violation (KOMO-NOTES.md), and a run that
    hits :data:`KOMO_STOP_EVALS` stopped on its budget, not on its tolerance.
    """
    return bool(feasible) and evals < KOMO_STOP_EVALS and max_violation <= KOMO_MAX_VIOLATION
