"""The ``"learner": "robust"`` rows of ``ikkt bench keytimes`` (:mod:`ikkt.bench.keytimes`).

The same cases as the plain rows, learned with :func:`ikkt.learning.robust.learn_robust` over
per-demonstration problems (default options: σ estimated from the data). Besides the plain
rows' errors each row has ``rms_error`` (RMS of ``θ̂ − θ*`` over the compared parameters, both
normalised to Σ = 1 over them), ``crb_rms`` (:func:`ikkt.learning.robust.cramer_rao` at θ* from
the noise-free demonstrations, over the same parameters), ``efficiency = rms_error / crb_rms``,
``max_z`` (``max_j |θ̂_j − θ*_j| / √CRB_j``), ``seconds``, ``converged``, ``explained``,
``verdict`` and ``sigma_too_large``; a learning that raises gives ``"failed": message`` and
``None`` errors.

* box slide with per-demonstration contact: θ from :func:`scan_key_times` with the robust
  learner (at the found ``C``) and from ``learn_robust`` at the known ``C``;
* rbf: the 5-RBF via-point weight; ``std`` per parameter is kept for the w(t) figure;
* drawer at two speeds: robust θ from the two-speed demonstrations against the robust θ from
  the equal-speed ones, ``max_z_vs_equal_speed`` = ``max_j |θ_two − θ_equal| /
  √(std_two² + std_equal²)`` (their reported standard deviations), and the time-warp variant.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ikkt.demos import Demonstration
from ikkt.errors import IkktError
from ikkt.learning import max_relative_error
from ikkt.learning.keytimes import KeyedProblem, KeyTimeOptions, scan_key_times
from ikkt.learning.robust import CramerRao, RobustResult, cramer_rao, learn_robust, robust_learner
from ikkt.problem import MotionProblem

Row = dict[str, Any]


def _normalised(theta: Mapping[str, float], names: Sequence[str]) -> np.ndarray:
    v = np.array([float(theta[k]) for k in names])
    return v / v.sum()


def accuracy(
    theta: Mapping[str, float],
    truth: Mapping[str, float],
    crb: CramerRao,
    names: Sequence[str],
) -> Row:
    """``max_rel_error``, ``rms_error``, ``crb_rms``, ``efficiency``, ``max_z`` of θ over
    ``names`` (θ and θ* normalised over them; ``crb`` computed over the same names)."""
    err = _normalised(theta, names) - _normalised(truth, names)
    std = np.array([crb.std[k] for k in names])
    rms = float(np.sqrt(np.mean(err**2)))
    return {
        "max_rel_error": max_relative_error(theta, truth, names),
        "rms_error": rms,
        "crb_rms": crb.rms,
        "efficiency": rms / crb.rms if crb.rms > 0 else None,
        "max_z": float(np.max(np.abs(err) / np.where(std > 0, std, np.nan))),
    }


def _timed(fn: Callable[[], Any]) -> tuple[Any, float, str | None]:
    """``(result, seconds, None)``, or ``(None, seconds, message)`` when it raised."""
    t0 = time.perf_counter()
    try:
        return fn(), time.perf_counter() - t0, None
    except IkktError as exc:
        return None, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"


def _status(res: RobustResult | None, seconds: float, failed: str | None) -> Row:
    if res is None:
        return {
            "seconds": seconds,
            "failed": failed,
            "converged": None,
            "explained": None,
            "sigma_too_large": None,
        }
    return {
        "seconds": seconds,
        "failed": None,
        "converged": res.converged,
        "explained": res.explained,
        "verdict": res.verdict,
        "sigma_too_large": res.sigma_too_large,
        "misfit": res.misfit,
    }


def box_slide_rows(
    keyed: KeyedProblem,
    demos: Sequence[Demonstration],
    true_pbs: Sequence[MotionProblem],
    contacts: Sequence[int],
    kopt: KeyTimeOptions,
    truth: tuple[Mapping[str, float], CramerRao, Sequence[str]],
    sigma: float,
    seed: int,
) -> list[Row]:
    """Per demonstration: the found ``C`` and θ with the robust learner, at found and known C.

    ``truth``: θ*, the Cramér–Rao bound at σ and the identifiable parameter names."""
    theta_true, crb, ids = truth
    res, sec, failed = _timed(lambda: scan_key_times(keyed, demos, kopt, learner=robust_learner()))
    known, sec_known, failed_known = _timed(lambda: learn_robust(list(true_pbs), list(demos)))
    at_found = accuracy(res.theta, theta_true, crb, ids) if res is not None else {}
    at_known = accuracy(known.theta, theta_true, crb, ids) if known is not None else {}
    common: Row = {
        "case": "box_slide_per_demo_C",
        "sigma": sigma,
        "seed": seed,
        "learner": "robust",
        **_status(None if res is None else res.learned, sec, failed),
        "scan_seconds": None if res is None else res.scan_seconds,
        **at_found,
        **{f"known_C_{k}": v for k, v in at_known.items()},
        "known_C_seconds": sec_known,
        "known_C_failed": failed_known,
    }
    if res is None:
        return [
            {**common, "demo": d.name, "true_C": c} for d, c in zip(demos, contacts, strict=True)
        ]
    return [
        {**common, "demo": d.name, "true_C": c, "found_C": p.found, "confidence": p.confidence}
        for d, c, p in zip(demos, contacts, res.profiles, strict=True)
    ]


def rbf_row(
    pb: MotionProblem,
    demos: Sequence[Demonstration],
    theta: Mapping[str, float],
    crb: CramerRao,
    sigma: float,
    seed: int,
) -> tuple[Row, RobustResult | None]:
    """One robust learning of the time-basis case; the row and the result (for the figure)."""
    res, sec, failed = _timed(lambda: learn_robust(pb, list(demos)))
    row: Row = {"case": "rbf", "sigma": sigma, "seed": seed, "learner": "robust"}
    row.update(_status(res, sec, failed))
    if res is not None:
        row.update(accuracy(res.theta, theta, crb, pb.parameters))
        row["std"] = res.std
    else:
        row["max_rel_error"] = None
    return row, res


def drawer_rows(
    build: Callable[[Demonstration], MotionProblem],
    noisy: tuple[Sequence[Demonstration], Sequence[Demonstration], Sequence[Demonstration]],
    pb30: MotionProblem,
    truth: tuple[Mapping[str, float], Sequence[Demonstration], Sequence[Demonstration]],
    draw: tuple[float, int],
    min_compared: float,
) -> list[Row]:
    """Two-speed vs equal-speed robust θ (per-demonstration problems and the time warp).

    ``noisy``: the equal-speed, two-speed and time-warped (onto ``pb30``) demonstrations;
    ``truth``: θ* and the noise-free equal-speed and two-speed demonstrations (for the
    Cramér–Rao bounds at θ*: ``vs_true_*`` and ``equal_speed_vs_true_*`` accuracies);
    ``draw``: (σ, noise seed)."""
    theta_true, clean_eq, clean_two = truth
    equal, mixed, wdemos = noisy
    sigma, seed = draw
    pbs_eq = [build(d) for d in equal]
    eq, sec_eq, failed_eq = _timed(lambda: learn_robust(pbs_eq, list(equal)))
    pbs_two = [build(d) for d in mixed]
    two, sec_two, failed_two = _timed(lambda: learn_robust(pbs_two, list(mixed)))
    warp, sec_w, failed_w = _timed(lambda: learn_robust(pb30, list(wdemos)))
    names = pbs_eq[0].parameters
    crb_eq = scaled(crb_at(pbs_eq, clean_eq, theta_true, names), sigma)
    crb_two = scaled(crb_at(pbs_two, clean_two, theta_true, names), sigma)
    rows = []
    for method, res, sec, failed in (
        ("per_demo_problem", two, sec_two, failed_two),
        ("time_warp", warp, sec_w, failed_w),
    ):
        row: Row = {"case": "drawer_speeds", "sigma": sigma, "seed": seed, "method": method}
        row["learner"] = "robust"
        row.update(_status(res, sec, failed))
        row.update(equal_speed_seconds=sec_eq, equal_speed_failed=failed_eq)
        if res is None or eq is None:
            row["max_rel_error"] = None
            rows.append(row)
            continue
        big = [k for k, v in eq.theta.items() if v >= min_compared]
        s = np.sqrt(np.array([res.std[k] ** 2 + eq.std[k] ** 2 for k in big]))
        diff = np.array([abs(res.theta[k] - eq.theta[k]) for k in big])
        row.update(
            max_rel_error=max_relative_error(res.theta, eq.theta, big),
            compared_parameters=big,
            max_abs_diff=max(abs(res.theta[k] - eq.theta[k]) for k in eq.theta),
            max_z_vs_equal_speed=float(np.max(diff / np.where(s > 0, s, np.nan))),
            equal_speed_std_max=float(max(eq.std[k] for k in big)),
            **{
                f"vs_true_{k}": v
                for k, v in accuracy(res.theta, theta_true, crb_two, names).items()
            },
            **{
                f"equal_speed_vs_true_{k}": v
                for k, v in accuracy(eq.theta, theta_true, crb_eq, names).items()
            },
        )
        rows.append(row)
    return rows


def crb_at(
    problems: MotionProblem | Sequence[MotionProblem],
    clean: Sequence[Demonstration],
    theta: Mapping[str, float],
    names: Sequence[str],
) -> CramerRao:
    """The Cramér–Rao bound at σ = 1 (it scales with σ) over ``names``."""
    return cramer_rao(problems, list(clean), dict(theta), 1.0, list(names))


def scaled(crb: CramerRao, sigma: float) -> CramerRao:
    """``crb`` (at σ = 1) at noise level ``sigma``."""
    return CramerRao(
        parameters=crb.parameters,
        std={k: v * sigma for k, v in crb.std.items()},
        rms=crb.rms * sigma,
        fisher=crb.fisher / sigma**2,
        covariance=crb.covariance * sigma**2,
    )
