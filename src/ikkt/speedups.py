"""Switches for the forward solver's speed-ups, so that each can be measured on its own.

All are on by default, and none changes a result beyond floating-point rounding (the
constrained endgame, which does change the iterates, is an option instead:
:class:`ikkt.solve.options.Endgame`). ``ikkt bench forward --ablation`` times the solver with
each one switched off in turn::

    with ikkt.speedups.switched_off("values_first"):
        ikkt.optimize(problem, y=y)

The switches are process-wide (for benchmarks and tests; not thread-safe).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields, replace

from .errors import InvalidInputError


@dataclass(frozen=True)
class Speedups:
    """Which speed-ups are on.

    Attributes:
        cached_bands: the Jacobians of linear features (:attr:`Feature.linear`) are computed
            once per problem and environment, and their ``JᵀWJ`` band is reused while the
            weights are unchanged (the transition cost of every motion problem).
        active_rows: rows with zero weight (inactive inequalities in the PHR merit, zero
            multipliers) are skipped when the Gauss–Newton matrix and gradients are assembled.
        lean_kinematics: frame kinematics are computed on demand (positions always; rotations,
            linear and angular Jacobians only when a feature reads them), with a fused chain
            recursion, instead of all quantities for all frames.
        active_jacobians: an accepted point's Jacobians are computed only at the time steps
            whose rows have a weight in the inner objective (inactive inequality rows have
            none: the obstacle rows away from the obstacle), those of all rows once per inner
            solve, at its end.
        values_first: line-search trial points are evaluated without Jacobians; the Jacobians
            are computed only for the accepted point.
        skip_halvings: after a rejected full step the backtracking starts at the step length
            a model of ``F`` along the step predicts instead of halving from 1 (the parabola
            through ``F(0)``, ``F'(0)``, ``F(1)`` plus the penalty of the rows the full step
            newly violates, each growing from where it becomes active), then walks to the
            longest passing length: the same accepted length whenever the lengths that pass
            the Armijo test form an interval (the usual case).
    """

    cached_bands: bool = True
    active_rows: bool = True
    lean_kinematics: bool = True
    active_jacobians: bool = True
    values_first: bool = True
    skip_halvings: bool = True


NAMES: tuple[str, ...] = tuple(f.name for f in fields(Speedups))
_state = {"current": Speedups()}


def current() -> Speedups:
    """The switches in effect."""
    return _state["current"]


@contextmanager
def switched_off(*names: str) -> Iterator[Speedups]:
    """Switch the named speed-ups off inside a ``with`` block (restored afterwards).

    Raises:
        InvalidInputError: an unknown name.
    """
    unknown = [n for n in names if n not in NAMES]
    if unknown:
        raise InvalidInputError(f"unknown speed-up(s) {unknown}; known: {', '.join(NAMES)}")
    before = _state["current"]
    _state["current"] = replace(before, **{n: False for n in names})
    try:
        yield _state["current"]
    finally:
        _state["current"] = before
