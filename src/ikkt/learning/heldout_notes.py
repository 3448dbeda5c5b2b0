"""What :func:`ikkt.cross_validate` says once for all its folds, not once per fold.

Each fold learns from all demonstrations but one, so a demonstration that violates the
problem's constraints (learned anyway: ``constraint_violations='report'``) was warned about in
every fold that trained on it, and by each learner that read it — 11 folds, 11 nearly equal
lines. :func:`violation_summary` gives one line per violated constraint term over the folds:
in how many folds, by how much (the range), which demonstrations. A learner that fails was
likewise warned about in every fold (the same cause 11 times): inside
:func:`failures_collected` its failures are recorded instead, and :func:`failure_summary`
gives one line per learner and cause. Demonstrations that no θ of the family makes optimal
and demonstrations whose first step jumps (plain inverse KKT's warning, said once for the run)
were named as the first fold's learn saw them, though each fold trains on others: inside
:func:`learn_notes_collected` they are recorded, and :func:`learn_note_summary` names them
over all folds.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ._collect import Scoped, collect
from .kkt import ViolationNote
from .options import task_keys
from .result import inconsistency_message
from .starts import StartJump, start_jump_message

#: demonstrations named in one summary line (the rest are counted)
NAMED = 4


def violation_summary(per_fold: Sequence[Sequence[ViolationNote]]) -> list[str]:
    """One warning line per violated constraint term (and tolerance) over the folds.

    Args:
        per_fold: the :class:`~ikkt.learning.kkt.ViolationNote` recorded in each fold
            (:func:`~ikkt.learning.kkt.violations_collected`).

    Returns:
        ``"in 11 of 12 folds, 3 training demonstrations violate the problem's constraints
        beyond LearnOptions.constraint_tol=0.001: term 'contact' (eq) by 0.00123–0.00201;
        a.npz, b.npz, c.npz; learning anyway (constraint_violations='report')"`` per cause
        (term, kind and tolerance), in order of first appearance (at most :data:`NAMED`
        demonstrations named, the rest counted).
    """
    folds = len(per_fold)
    causes: dict[tuple[str, str, float], list[tuple[int, ViolationNote]]] = {}
    for i, notes in enumerate(per_fold):
        for n in notes:
            causes.setdefault((n.term, n.kind, n.tol), []).append((i, n))
    lines = []
    for (term, kind, tol), seen in causes.items():
        where = len({i for i, _ in seen})
        who = list(dict.fromkeys(n.who for _, n in seen))
        lo, hi = min(n.size for _, n in seen), max(n.size for _, n in seen)
        size = f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g}–{hi:.3g}"
        more = f" and {len(who) - NAMED} more" if len(who) > NAMED else ""
        named = ", ".join(who[:NAMED]) + more
        demos = (
            "1 training demonstration violates"
            if len(who) == 1
            else f"{len(who)} training demonstrations violate"
        )
        lines.append(
            f"in {where} of {folds} folds, {demos} the problem's constraints beyond "
            f"LearnOptions.constraint_tol={tol:g}: term {term!r} ({kind}) by {size}; "
            f"{named}; learning anyway (constraint_violations='report'{task_keys()})"
        )
    return lines


#: where :func:`collect_failure` records a learner's failure (:func:`failures_collected`)
_FAILURES: Scoped[list[tuple[str, str]]] = Scoped("ikkt_learner_failures", list)


def failures_collected() -> contextlib.AbstractContextManager[list[tuple[str, str]]]:
    """Inside, a learner that fails in :func:`~ikkt.learning.heldout.evaluate_generalisation`
    is recorded in the yielded list as ``(method, why)`` instead of logged, for a caller that
    summarises them (:func:`ikkt.cross_validate`: :func:`failure_summary`)."""
    return _FAILURES.scope()


def collect_failure(method: str, why: str) -> bool:
    """Record that learner ``method`` failed (``why``: the error) when inside
    :func:`failures_collected`; ``False`` outside (the caller logs it)."""
    return collect(_FAILURES, (method, why))


def failure_summary(
    per_fold: Sequence[Sequence[tuple[str, str]]], left_out: Sequence[str]
) -> list[str]:
    """One warning line per learner and cause over the folds.

    Args:
        per_fold: the ``(method, why)`` recorded in each fold (:func:`failures_collected`).
        left_out: the name of each fold's left-out demonstration.

    Returns:
        ``"learner robust failed in 3 of 4 folds (left out: a, b, d): LearningError: ..."``
        per learner and cause, in order of first appearance (at most :data:`NAMED`
        demonstrations named, the rest counted).
    """
    causes: dict[tuple[str, str], list[int]] = {}
    for i, failures in enumerate(per_fold):
        for method, why in failures:
            folds = causes.setdefault((method, why), [])
            if i not in folds:
                folds.append(i)
    lines = []
    for (method, why), folds in causes.items():
        names = [left_out[i] for i in folds]
        more = f" and {len(names) - NAMED} more" if len(names) > NAMED else ""
        lines.append(
            f"learner {method} failed in {len(folds)} of {len(per_fold)} folds "
            f"(left out: {', '.join(names[:NAMED])}{more}): {why}"
        )
    return lines


@dataclass(frozen=True)
class LearnNote:
    """What one learn's :func:`~ikkt.learning.learner.warn_inconsistent` would warn about: the
    demonstrations that no θ of the family makes optimal (``residuals``: name, relative KKT
    residual) and those whose first step jumps (``jumps``, :mod:`ikkt.learning.starts`)."""

    residuals: tuple[tuple[str, float], ...] = ()
    jumps: tuple[StartJump, ...] = ()


#: where :func:`collect_learn_note` records (:func:`learn_notes_collected`)
_LEARN_NOTES: Scoped[list[LearnNote]] = Scoped("ikkt_learn_notes_collected", list)


def learn_notes_collected() -> contextlib.AbstractContextManager[list[LearnNote]]:
    """Inside, a learn's warnings that no θ of the family makes demonstrations optimal and that
    demonstrations jump at their first step are recorded in the yielded list instead of
    logged, for a caller that says them once over its folds (:func:`ikkt.cross_validate`:
    :func:`learn_note_summary`)."""
    return _LEARN_NOTES.scope()


def collect_learn_note(note: LearnNote) -> bool:
    """Record ``note`` when inside :func:`learn_notes_collected`; ``False`` outside (the caller
    warns)."""
    return collect(_LEARN_NOTES, note)


def learn_note_summary(per_fold: Sequence[Sequence[LearnNote]]) -> list[tuple[str, str]]:
    """The learns' warning over the folds, as ``(kind, line)`` for
    :func:`~ikkt.learning.kkt.warn_once`: the one line a learn would say, naming what every
    fold's learn found.

    Args:
        per_fold: the :class:`LearnNote` recorded in each fold (:func:`learn_notes_collected`).

    Returns:
        ``[]`` when no fold recorded one. Else, when a fold found demonstrations that no θ
        makes optimal, ``("inconsistent", "in 3 of 3 folds, no θ of this feature family makes
        demonstration(s) 'a' (9.87e-01–1.00e+00), 'b' (1.00e+00), ... optimal: ...")``
        (:func:`~ikkt.learning.result.inconsistency_message`: every training demonstration
        named where a fold's learn found it so, at most :data:`NAMED`, the rest counted, with
        the range of its residual over those folds), after ``"in 2 of 3 folds,
        demonstration(s) ... jump at their first step ...; "`` when any jumped; else
        ``("start_jump", "in 2 of 3 folds, demonstration(s) ... jump ...")``
        (:func:`~ikkt.learning.starts.start_jump_message`). Each demonstration is named once,
        in the order the folds met it.
    """
    residuals: dict[str, list[float]] = {}
    jumps: dict[str, StartJump] = {}
    for notes in per_fold:
        for n in notes:
            for name, r in n.residuals:
                residuals.setdefault(name, []).append(r)
            for jump in n.jumps:
                jumps.setdefault(jump.name, jump)  # the same demonstration and problem: one jump
    jumped = _folds_with(per_fold, lambda n: bool(n.jumps))
    said = f"{jumped}{start_jump_message(list(jumps.values()))}" if jumps else ""
    if not residuals:
        return [("start_jump", said)] if said else []
    spans = [f"{name!r} ({_span(rs)})" for name, rs in residuals.items()]
    more = f" and {len(spans) - NAMED} more" if len(spans) > NAMED else ""
    named = ", ".join(spans[:NAMED]) + more
    where = _folds_with(per_fold, lambda n: bool(n.residuals))
    return [("inconsistent", inconsistency_message(named, [said] if said else [], where))]


def _folds_with(per_fold: Sequence[Sequence[LearnNote]], has: Callable[[LearnNote], bool]) -> str:
    """``"in 2 of 3 folds, "``: the folds with a note that ``has`` it."""
    where = sum(1 for notes in per_fold if any(has(n) for n in notes))
    return f"in {where} of {len(per_fold)} folds, "


def _span(values: Sequence[float]) -> str:
    """``"1.00e+00"``, or the range ``"9.87e-01–1.00e+00"``."""
    lo, hi = f"{min(values):.2e}", f"{max(values):.2e}"
    return lo if lo == hi else f"{lo}–{hi}"
