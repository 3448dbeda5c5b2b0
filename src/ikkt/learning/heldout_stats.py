"""The aggregate of held-out rows (:func:`aggregate_rows`), its text table
(:func:`format_aggregate`) and the random θ baselines (:func:`dirichlet_thetas`), for
:mod:`ikkt.learning.heldout`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..problem import MotionProblem


def format_aggregate(aggregate: Mapping[str, Mapping[str, Any]], success: str = "success") -> str:
    """A text table of :attr:`HeldoutReport.aggregate` (random draws: median / best;
    ``success``: the heading of the success count, e.g. ``"feasible"`` for the default
    criterion)."""
    head = (
        f"{'method':<14} {'scenes':>6} {'failed':>6} {'rms joint [rad]':>16} "
        f"{'rms task [mm]':>14} {success:>8} {'max violation':>14}"
    )
    lines = [head, "-" * len(head)]
    for method, a in aggregate.items():
        if "draws" in a:
            for which in ("median", "best"):
                lines.append(_aggregate_line(f"{method} {which}", a[which]))
            continue
        lines.append(_aggregate_line(method, a))
    if any(_failed(a) for a in aggregate.values()):
        lines.append(
            "failed: scenes where the method gave no motion (its learner or predictor failed: "
            "the rows' status says why); its means are over the scenes it ran"
        )
    return "\n".join(lines)


def _failed(a: Mapping[str, Any]) -> int:
    if "draws" in a:
        return max(int(a[w].get("failed", 0)) for w in ("median", "best"))
    return int(a.get("failed", 0))


def _aggregate_line(label: str, a: Mapping[str, Any]) -> str:
    def num(v: Any, scale: float = 1.0, fmt: str = ".2e") -> str:
        return "—" if v is None else format(float(v) * scale, fmt)

    return (
        f"{label:<14} {a['scenes']:>6} {a.get('failed', 0):>6} {num(a['rms_joint_mean']):>16} "
        f"{num(a['rms_task_mean'], 1e3, '.2f'):>14} "
        f"{a['success_count']:>4}/{a['scenes']:<3} {num(a['max_violation']):>14}"
    )


def _mean(v: Sequence[float]) -> float | None:
    return float(np.mean(v)) if v else None


def _summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["rms_joint"] is not None]
    viol = [r["max_violation"] for r in ok]
    return {
        "scenes": len(rows),
        "failed": len(rows) - len(ok),  # the method gave no motion (the means are without)
        "rms_joint_mean": _mean([r["rms_joint"] for r in ok]),
        "rms_joint_max": max((r["rms_joint"] for r in ok), default=None),
        "rms_task_mean": _mean([r["rms_task"] for r in ok]),
        "rms_task_max": max((r["rms_task"] for r in ok), default=None),
        "success_count": int(sum(bool(r["success"]) for r in rows)),
        "success_rate": float(np.mean([bool(r["success"]) for r in rows])) if rows else 0.0,
        "max_violation": max(viol, default=None),
        "converged_count": int(sum(bool(r.get("converged")) for r in rows)),
    }


def aggregate_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per method (in order of appearance) :func:`_summary` of its rows; for methods with
    ``draw`` rows: ``draws``, the ``median`` and ``best`` draw (ranked by mean ``rms_task``),
    the median over draws of each mean distance and success rate, and per scene the
    fraction of draws that succeed (``scene_success_rate``)."""
    out: dict[str, dict[str, Any]] = {}
    for method in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == method]
        if "draw" not in mine[0]:
            out[method] = _summary(mine)
            continue
        per = {}
        for j in dict.fromkeys(r["draw"] for r in mine):
            per[j] = _summary([r for r in mine if r["draw"] == j])
        ranked = sorted(per, key=lambda j: _rank(per[j]))
        scenes = list(dict.fromkeys(r["scene"] for r in mine))
        out[method] = {
            "draws": len(per),
            "median": {**per[ranked[len(ranked) // 2]], "draw": ranked[len(ranked) // 2]},
            "best": {**per[ranked[0]], "draw": ranked[0]},
            "rms_task_mean_median": _median([per[j]["rms_task_mean"] for j in per]),
            "rms_joint_mean_median": _median([per[j]["rms_joint_mean"] for j in per]),
            "success_rate_median": _median([per[j]["success_rate"] for j in per]),
            "scene_success_rate": {
                s: float(np.mean([bool(r["success"]) for r in mine if r["scene"] == s]))
                for s in scenes
            },
        }
    return out


def chosen_draws(aggregate: Mapping[str, Mapping[str, Any]], method: str) -> dict[str, int]:
    """``{"median": j, "best": k}``: the draws of θ sequence ``method`` that the table shows
    (:func:`aggregate_rows`); ``{}`` when ``method`` is not a θ sequence of ``aggregate``."""
    a = aggregate.get(method)
    if a is None or "draws" not in a:
        return {}
    return {which: int(a[which]["draw"]) for which in ("median", "best")}


def _rank(s: Mapping[str, Any]) -> float:
    v = s["rms_task_mean"]
    return math.inf if v is None else float(v)


def _median(v: Sequence[float | None]) -> float | None:
    vals = [float(x) for x in v if x is not None]
    return float(np.median(vals)) if vals else None


def dirichlet_thetas(
    problem: MotionProblem, n: int, seed: int = 0, names: Sequence[str] | None = None
) -> list[dict[str, float]]:
    """``n`` random θ drawn uniformly from the simplex (Dirichlet(1, …, 1)) over ``names``."""
    keys = list(problem.parameters if names is None else names)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(int(n)):
        w = rng.dirichlet(np.ones(len(keys)))
        d = dict.fromkeys(problem.parameters, 0.0)
        d.update(zip(keys, map(float, w), strict=True))
        out.append(d)
    return out
