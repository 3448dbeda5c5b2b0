"""How well a θ's plans reproduce the demonstrations in the task's own terms.

A joint-space fit (the robust learner's likelihood, trajectory matching) of a feature family
that misses a term of the demonstrator's cost can trade the task for what the features do not
model: on a Panda reach whose teacher also kept a home posture, the θ closest in joint space
planned 0.1 m from the targets. :func:`target_distance` measures a θ where the task is stated:
each demonstration's scene is planned with θ as ``ikkt plan`` plans it (from the problem's
default start), and the plan's target-type cost features (positions, orientations, distances:
:attr:`ikkt.scaling.TypicalScale.target`) are compared with the demonstration's, each in units
of its term's scale (the term's own under ``scaling="auto"``, else its feature's typical one).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..demos import Demonstration
from ..scaling import term_scale, typical_scale
from ..solve import optimize
from .robust.problems import Problems, per_demo_problems, with_prefix

__all__ = ["target_distance"]


def target_distance(
    problem: Problems, theta: Mapping[str, float], demos: Sequence[Demonstration]
) -> float:
    """RMS over the demonstrations, target-type cost terms and their time steps of
    ``‖φ(plan) − φ(demonstration)‖ / scale`` (``inf`` when a plan does not converge, ``nan``
    when the problem has no target-type cost term). ``problem``: one for all demonstrations,
    or one per demonstration (e.g. each on its own horizon).

    Raises:
        DemonstrationError: a demonstration that does not fit its problem.
    """
    parts: list[np.ndarray] = []
    for d, problem_d in zip(demos, per_demo_problems(problem, len(demos)), strict=True):
        x, prefix, env = d.check(problem_d)
        duration = problem_d.T * problem_d.tau
        pb = with_prefix(problem_d, prefix)
        sol = optimize(pb, theta, y=env)
        if not sol.converged:
            return float("inf")
        planned = pb.evaluate(sol.x, env).of_kind("cost")
        shown = pb.evaluate(x, env).of_kind("cost")
        for tp, td in zip(planned, shown, strict=True):
            rule = typical_scale(tp.term.feature, duration, pb.x0)
            if rule.target:
                s = term_scale(tp.term, rule)
                parts.append(np.sum((tp.value - td.value) ** 2, axis=1) / s**2)
    if not parts:
        return float("nan")
    return float(np.sqrt(np.mean(np.concatenate(parts))))
