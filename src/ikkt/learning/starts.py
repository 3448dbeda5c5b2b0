"""Demonstrations whose first step jumps: recorded from another start without their prefix.

A demonstration without a prefix starts at the problem's ``x0`` (:meth:`Demonstration.check`).
One recorded from another start and wrapped without its prefix (``Demonstration(x, y)``) then
jumps from ``x₀`` to ``x₁``. Learning cannot tell that from a cost: plain inverse KKT moves the
weight off the smoothness terms (the jump is their largest gradient), robust learning reports
a residual far above the noise level. :func:`start_jumps` finds such demonstrations and
:func:`start_jump_note` says so, naming each demonstration, the joint and the jump; the
learners add the note to their report (a warning and :attr:`LearnResult.notes` for
:func:`ikkt.learn`, the verdict for :func:`ikkt.learn_robust`). It is a note, not an error:
a demonstration may start with a jerk on purpose.

The test reads the k-th difference of ``[prefix; x]`` (``k`` the problem's order: the step for
k = 1, the change of step for k = 2): the one at ``t = 1``, which involves the prefix, against
the largest one that lies wholly inside ``x₁..x_T``. So a motion that continues a moving
prefix is not flagged, and one that starts from rest (whose first acceleration is about its
largest) is not either.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..demos import Demonstration
from ..errors import IkktError
from ..problem import MotionProblem

#: the k-th difference at ``t = 1`` is flagged above this many times the largest one inside
#: ``x₁..x_T``. Measured (order 2, T = 20 and 40): 0.3–1.35 for optimal motions from rest, with
#: or without noise of 1e-4 rad; 18–106 for motions wrapped 0.1–0.3 rad from their start.
JUMP_RATIO = 5.0
#: jumps below this [rad or m] are never flagged (a motion at rest: every step is rounding)
JUMP_FLOOR = 1e-6


@dataclass(frozen=True)
class StartJump:
    """A demonstration whose first step jumps (:func:`start_jumps`).

    Attributes:
        name: the demonstration's name.
        gap: ``|x₁ − x₀|`` [rad or m] at ``joint``.
        joint: the joint where the k-th difference at ``t = 1`` is largest.
        ratio: that difference over the largest one inside ``x₁..x_T`` (``inf`` when the
            motion is otherwise at rest).
        order: ``k``, the problem's order.
        own_prefix: the demonstration has its own prefix (else ``x₀`` is the problem's).
    """

    name: str
    gap: float
    joint: str
    ratio: float
    order: int
    own_prefix: bool


def start_jumps(
    problems: Sequence[MotionProblem], demos: Sequence[Demonstration]
) -> list[StartJump]:
    """The demonstrations (``demos[i]`` with ``problems[i]``) whose k-th difference at ``t = 1``
    is more than :data:`JUMP_RATIO` times the largest one inside ``x₁..x_T`` (module
    docstring). A demonstration that does not fit its problem is skipped (learning names it);
    so is one too short to have a difference inside it, and one of an order-0 problem (no
    prefix)."""
    out = []
    for pb, d in zip(problems, demos, strict=True):
        try:
            x, prefix, _ = d.check(pb)
        except IkktError:
            continue
        k = prefix.shape[0]
        if k == 0 or x.shape[0] <= k:
            continue
        diffs = np.abs(np.diff(np.vstack([prefix, x]), n=k, axis=0))  # row 0: at t = 1
        j = int(np.argmax(diffs[0]))
        first, inside = float(diffs[0, j]), float(diffs[k:].max())
        if first > JUMP_FLOOR and first > JUMP_RATIO * inside:
            ratio = first / inside if inside > 0 else float("inf")
            gap = float(abs(x[0, j] - prefix[-1, j]))
            joint = pb.robot.joint_names[j]
            out.append(StartJump(d.name, gap, joint, ratio, k, d.prefix is not None))
    return out


def start_jump_note(problems: Sequence[MotionProblem], demos: Sequence[Demonstration]) -> str:
    """One sentence naming the demonstrations of :func:`start_jumps` (``""`` when none)."""
    return start_jump_message(start_jumps(problems, demos))


def start_jump_message(jumps: Sequence[StartJump]) -> str:
    """One sentence naming ``jumps`` (``""`` when none): each demonstration, the joint and the
    jump (at most five, the rest counted), and how to give each its start; the learners' note
    (:func:`start_jump_note`) and :func:`ikkt.cross_validate`'s over its folds
    (:func:`~ikkt.learning.heldout_notes.learn_note_summary`)."""
    if not jumps:
        return ""
    what = {1: "step", 2: "change of step"}
    named = ", ".join(
        f"{j.name!r} (|x₁ − x₀| = {j.gap:.3g} at joint {j.joint!r}; its first "
        f"{what.get(j.order, 'difference')} is {j.ratio:.3g}× the largest later one)"
        for j in jumps[:5]
    )
    more = f" and {len(jumps) - 5} more" if len(jumps) > 5 else ""
    start = (
        "their own prefix"
        if all(j.own_prefix for j in jumps)
        else "the problem's x0 (a demonstration without a prefix starts there)"
    )
    return (
        f"demonstration(s) {named}{more} jump at their first step x₁ − x₀, from {start}: they "
        "likely started elsewhere and were wrapped without their prefix, or the problem's x0 "
        "is wrong; learning reads the jump as part of the motion — give each its start "
        "(Demonstration(..., prefix=...), or a problem per start with set_prefix(x0=...) and "
        "learn_multi)"
    )
