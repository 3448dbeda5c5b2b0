"""What the paper's two experiments share: feature scales and the contact step."""

from __future__ import annotations

from ikkt.problem import MotionProblem

#: fixed scale factors (``A`` entries) that make θ* of order 0.1 for every feature:
#: transition per (rad/s²)², position per cm², rotation per (0.1 rad)², velocity per (0.1 m/s)²
FEATURE_SCALES = {"transition": 1.0, "pos": 1e4, "rot": 1e2, "vel": 1e2, "contact": 1e4}


def contact_time(problem: MotionProblem, term: str = "touch") -> int:
    """The contact time step ``C``: the (first) time of the contact equality ``term``."""
    return int(problem.term(term).times[0])
