"""Automatic normalisation of cost terms by a typical magnitude (``scaling="auto"``).

Raw costs ``θ · Σ_t ‖φ_t‖²`` depend on the feature's unit and on how many time steps a term
covers: a joint acceleration in rad/s² summed over 60 steps and a final tool position in metres
differ by orders of magnitude, so unit weights give a motion that stays put (or one that
ignores smoothness), and a learned θ mixes preference with units. With ``scaling="auto"`` every
cost term is

    ``θ_j · weight · (1 / (|times| · s²)) · Σ_t ‖φ_t‖²``,

the mean over its time steps of ``‖φ_t / s‖²``, where ``s`` is a typical magnitude of the
feature given by a rule of its family (:func:`typical_scale`, docs/tasks.md "Scaling"):

* **targets** (order-0 features that bring something to a value): a *precision*.
  Positions and distances (``FramePosition``, ``RelativePosition``, ``AxisCoordinates``,
  ``PlaneDistance``; as costs also ``HalfSpace``, ``SphereDistance``, ``BoxClearance``):
  :data:`POSITION_PRECISION` = 1 cm. Orientations (``FrameOrientation``, the vector form of
  ``FrameVectorAlignment``): :data:`ANGLE_PRECISION` = 0.05 rad; the scalar alignment
  ``1 − cos`` uses ``1 − cos(0.05)``. Joint postures (``JointPosition``) and ``JointLimits``:
  :data:`JOINT_PRECISION` = 0.05 rad. A unit weight reads "reach this within about ``s``".
* **motion** (derivatives): the root-mean-square value of a minimum-jerk motion over the
  problem's duration ``D = T·τ`` covering a reference distance: ``√(10/7)·Δ/D`` for velocities,
  ``√(120/7)·Δ/D²`` for accelerations, with ``Δ`` = :data:`JOINT_DISTANCE` (1 rad) for joint
  features and :data:`CARTESIAN_DISTANCE` (0.5 m) for ``FrameLinearVelocity``. A unit weight
  reads "about as smooth as a minimum-jerk motion of that size".
* **torques** (``JointTorques``): the norm of the gravity torques at ``x0`` (at least 1 N·m).
* anything else (``CustomFeature``): 1, i.e. only the mean over time steps; give ``scale=``.

So a cost term at its typical magnitude contributes about 1 whatever its unit or number of time
steps, unit weights give a sensible motion (targets are reached to about their precision, the
motion stays smooth), and θ compares preferences, not units. The raw convention
(``scaling="none"``, the default of :class:`~ikkt.MotionProblem`) stays available, and any term
can give its own ``scale``.

:func:`solution_notes` uses the same rules to tell when a solution ends far from a soft target
(an order-0 cost whose largest residual exceeds :data:`FAR_FACTOR` times its scale) and when one
cost term carries almost all of the cost while such a target is missed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .features import (
    AxisCoordinates,
    BoxClearance,
    Feature,
    FrameLinearVelocity,
    FrameOrientation,
    FramePosition,
    FrameVectorAlignment,
    HalfSpace,
    JointDerivative,
    JointLimits,
    JointTorques,
    PlaneDistance,
    RelativePosition,
    SphereDistance,
)

if TYPE_CHECKING:
    from .evaluation import Evaluation
    from .problem import Term

Scaling = Literal["auto", "none"]
SCALINGS: tuple[Scaling, ...] = ("auto", "none")

#: precision of positions and distances [m]
POSITION_PRECISION = 0.01
#: precision of orientations [rad]
ANGLE_PRECISION = 0.05
#: precision of joint postures [rad]
JOINT_PRECISION = 0.05
#: joint distance of the reference minimum-jerk motion [rad]
JOINT_DISTANCE = 1.0
#: Cartesian distance of the reference minimum-jerk motion [m]
CARTESIAN_DISTANCE = 0.5
#: RMS over the unit interval of the o-th derivative of the minimum-jerk profile
#: ``10u³ − 15u⁴ + 6u⁵``: ``∫(30u²(1−u)²)² = 10/7``, ``∫(60u(1−u)(1−2u))² = 120/7``
MIN_JERK_RMS = {1: math.sqrt(10.0 / 7.0), 2: math.sqrt(120.0 / 7.0)}
#: a soft target counts as missed when its largest residual exceeds this many scales
FAR_FACTOR = 5.0
#: a term with at least this share of the total cost dominates the result
DOMINANT_SHARE = 0.99
#: a missed target is held back by the other costs (raise its weight) when their gradient is at
#: least this fraction of the target term's pull (:func:`_held_back_by_costs`)
HELD_BACK = 0.1

_POSITION_TARGETS = (FramePosition, RelativePosition, AxisCoordinates, PlaneDistance)
_CLEARANCES = (HalfSpace, SphereDistance, BoxClearance)


@dataclass(frozen=True)
class TypicalScale:
    """A feature's typical magnitude and where it comes from.

    Attributes:
        scale: ``s`` [the feature's unit], > 0.
        unit: the unit of ``s`` (``"m"``, ``"rad"``, ``"rad/s²"``, ...; ``""``: none).
        rule: one line saying which rule gave it.
        target: True for order-0 features that bring something to a value (soft targets:
            :func:`solution_notes` reports when they are missed).
    """

    scale: float
    unit: str
    rule: str
    target: bool


def typical_scale(
    feature: Feature, duration: float, x0: NDArray[np.float64] | None = None
) -> TypicalScale:
    """The typical magnitude ``s`` of ``feature`` (rules: the module docstring).

    Args:
        feature: the feature.
        duration: the problem's duration ``T·τ`` [s] (> 0).
        x0: ``(n,)`` start configuration (for the gravity torques of ``JointTorques``).
    """
    if not duration > 0:
        raise InvalidInputError(f"duration must be > 0 s, got {duration}")
    if isinstance(feature, _POSITION_TARGETS):
        return TypicalScale(POSITION_PRECISION, "m", "position precision", True)
    if isinstance(feature, _CLEARANCES):
        return TypicalScale(POSITION_PRECISION, "m", "position precision", False)
    if isinstance(feature, FrameOrientation):
        return TypicalScale(ANGLE_PRECISION, "rad", "angle precision", True)
    if isinstance(feature, FrameVectorAlignment):
        if feature.scalar:
            s = 1.0 - math.cos(ANGLE_PRECISION)
            return TypicalScale(s, "", "1 − cos(angle precision)", True)
        s = 2.0 * math.sin(ANGLE_PRECISION / 2.0)
        return TypicalScale(s, "", "chord of the angle precision", True)
    if isinstance(feature, JointDerivative):
        return _motion_scale(feature.order, JOINT_DISTANCE, "rad", "joint", duration)
    if isinstance(feature, JointLimits):
        return TypicalScale(JOINT_PRECISION, "rad", "joint precision", False)
    if isinstance(feature, FrameLinearVelocity):
        return _motion_scale(feature.order, CARTESIAN_DISTANCE, "m", "Cartesian", duration)
    if isinstance(feature, JointTorques):
        return _torque_scale(feature, x0)
    return TypicalScale(1.0, "", "no rule for this feature: 1 (give scale=)", False)


def _motion_scale(order: int, distance: float, unit: str, what: str, D: float) -> TypicalScale:
    if order == 0:
        return TypicalScale(JOINT_PRECISION, unit, "joint precision", True)
    s = MIN_JERK_RMS[order] * distance / D**order
    suffix = {1: "/s", 2: "/s²"}[order]
    kind = {1: "velocity", 2: "acceleration"}[order]
    rule = f"RMS {kind} of a minimum-jerk {what} motion of {distance:g} {unit} in {D:g} s"
    return TypicalScale(s, unit + suffix, rule, False)


def _torque_scale(feature: JointTorques, x0: NDArray[np.float64] | None) -> TypicalScale:
    robot = feature.robot
    x = robot.home if x0 is None else x0
    zero = np.zeros(robot.n)
    g = robot.inverse_dynamics(x, zero, zero)[feature.idx]
    s = max(float(np.linalg.norm(g)), 1.0)
    return TypicalScale(s, "N·m", "gravity torques at x0 (at least 1 N·m)", False)


def check_scaling(scaling: object) -> Scaling:
    """``scaling`` if it is ``"auto"`` or ``"none"``, else :class:`InvalidInputError`."""
    if scaling not in SCALINGS:
        raise InvalidInputError(f"scaling must be 'auto' or 'none', got {scaling!r}")
    return scaling  # type: ignore[return-value]


def term_scale_normaliser(scale: float, steps: int) -> float:
    """The factor ``1 / (|times| · s²)`` that ``scaling="auto"`` puts on a term's weight."""
    return 1.0 / (steps * scale * scale)


def term_scale(term: Term, rule: TypicalScale) -> float:
    """A term's scale [its feature's unit]: its own (``scaling="auto"``, or given), else its
    feature's typical one ``rule`` (:func:`typical_scale`)."""
    return term.scale if term.scale is not None else rule.scale


def solution_notes(ev: Evaluation, theta: Mapping[str, float]) -> list[str]:
    """Warnings about a solution: soft targets missed, a cost dominated by one term.

    A cost term whose feature is a target (:attr:`TypicalScale.target`) is *missed* when its
    largest residual ``max_t ‖φ_t‖`` exceeds :data:`FAR_FACTOR` times its scale (the term's own
    scale under ``scaling="auto"``, else the rule's). When a target is missed and another term
    carries at least :data:`DOMINANT_SHARE` of the total cost, that term is named as dominating.
    """
    pb = ev.problem
    duration = pb.T * pb.tau
    costs = ev.cost_terms(theta)
    total = sum(costs.values())
    notes: list[str] = []
    missed: set[str] = set()
    for te in ev.of_kind("cost"):
        term = te.term
        rule = typical_scale(term.feature, duration, pb.x0)
        if not rule.target:
            continue
        s = term_scale(term, rule)
        norms = np.linalg.norm(te.value, axis=1)
        i = int(np.argmax(norms))
        if norms[i] > FAR_FACTOR * s:
            missed.add(term.name)
            u = f" {rule.unit}" if rule.unit else ""
            if not _held_back_by_costs(ev, theta, term.name):
                # not the other costs: more weight will not bring it closer
                fix = (
                    "the other costs barely hold it back, so the target may be out of reach or "
                    "blocked by a constraint (joint limits, obstacles): check the target and "
                    "the tool frame"
                )
            elif term.scale is not None:
                fix = "raise its weight"
            else:  # scaling="auto" reads the same as a Python argument and as a task-file key
                fix = 'raise its weight, or use scaling="auto"'

            times = term.times
            at = f"t={int(times[i])}"  # its last step: where it ends; else where in its window
            ends = i == times.size - 1
            at += "" if ends else f" (of t={int(times[0])}..{int(times[-1])})"
            notes.append(
                f"cost term {term.name!r} {'ends' if ends else 'is'} far from its target: "
                f"residual {norms[i]:.3g}{u} at {at}, {norms[i] / s:.0f}× its scale "
                f"{s:.3g}{u}; {fix}"
            )
    if missed and total > 0 and len(costs) > 1:
        name, c = max(costs.items(), key=lambda kv: kv[1])
        if c >= DOMINANT_SHARE * total and name not in missed:
            notes.insert(
                0,
                f"the result is dominated by cost term {name!r} ({100 * c / total:.1f} % of the "
                "cost): the other terms barely act",
            )
    return notes


def _held_back_by_costs(ev: Evaluation, theta: Mapping[str, float], name: str) -> bool:
    """Whether the other cost terms are what keeps cost term ``name`` from its target (more
    weight then helps), not the constraints or the robot's reach.

    At a minimum the term's pull ``∇f_name`` is balanced by the other costs' gradient and the
    constraint forces. The other costs hold it back when ``‖∇f_other‖`` is at least
    :data:`HELD_BACK` of the pull's scale ``Σ_rows 2w|φ|·‖J_row‖`` (an arm stretched towards a
    target out of reach: the pull's scale is large, ``∇f_other`` small). True when the
    evaluation has no Jacobians (the solver's final one has)."""
    if not ev.has_jacobians:
        return True
    pb = ev.problem
    size, first = pb.extended_size, pb.first_free
    other = np.zeros(size - first)
    pull = 0.0
    for te, w in zip(ev.of_kind("cost"), pb.cost_weights(dict(theta)), strict=True):
        rw = 2.0 * w * te.value
        if te.term.name == name:
            pull = float(np.sum(np.abs(rw) * np.linalg.norm(te.blocks.jac, axis=-1)))
        else:
            other += te.blocks.rmatvec(rw, size)[first:]
    return pull > 0.0 and float(np.linalg.norm(other)) >= HELD_BACK * pull
