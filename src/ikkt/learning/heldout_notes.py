"""What :func:`ikkt.cross_validate` says once for all its folds, not once per fold.

Each fold learns from all demonstrations but one, so a demonstration that violates the
problem's constraints (learned anyway: ``constraint_violations='report'``) was warned about in
every fold that trained on it, and by each learner that read it — 11 folds, 11 nearly equal
lines. :func:`violation_summary` gives one line per violated constraint term over the folds:
in how many folds, by how much (the range), which demonstrations. A learner that fails was
likewise warned about in every fold (the same cause 11 times): inside
:func:`failures_collected` its failures are recorded instead, and :func:`failure_summary`
gives one line per learner and cause. Demonstrations that no θ of the family makes optimal
(plain inverse KKT's warning, said once for the run) were named as the first fold's learn saw
them, though each fold trains on others: inside :func:`inconsistencies_collected` they are
recorded, and :func:`inconsistency_summary` names them over all folds.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass

from ._collect import Scoped, collect
from .kkt import ViolationNote
from .options import task_keys
from .result import inconsistency_message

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
class InconsistentNote:
    """One learn's demonstrations that no θ of the family makes optimal, as
    :func:`~ikkt.learning.learner.warn_inconsistent` would warn about them: ``residuals``
    (name, relative KKT residual) and the ``notes`` on their likely cause."""

    residuals: tuple[tuple[str, float], ...]
    notes: tuple[str, ...] = ()


#: where :func:`collect_inconsistent` records (:func:`inconsistencies_collected`)
_INCONSISTENT: Scoped[list[InconsistentNote]] = Scoped("ikkt_inconsistent_collected", list)


def inconsistencies_collected() -> contextlib.AbstractContextManager[list[InconsistentNote]]:
    """Inside, the warning that no θ of the family makes demonstrations optimal is recorded in
    the yielded list instead of logged, for a caller that says it once over its folds
    (:func:`ikkt.cross_validate`: :func:`inconsistency_summary`)."""
    return _INCONSISTENT.scope()


def collect_inconsistent(note: InconsistentNote) -> bool:
    """Record ``note`` when inside :func:`inconsistencies_collected`; ``False`` outside (the
    caller warns)."""
    return collect(_INCONSISTENT, note)


def inconsistency_summary(per_fold: Sequence[Sequence[InconsistentNote]]) -> list[str]:
    """The warning that no θ of the family makes demonstrations optimal, over the folds.

    Args:
        per_fold: the :class:`InconsistentNote` recorded in each fold
            (:func:`inconsistencies_collected`).

    Returns:
        ``[]`` when no fold recorded one, else one line: ``"in 3 of 3 folds, no θ of this
        feature family makes demonstration(s) 'a' (9.87e-01–1.00e+00), 'b' (1.00e+00), ...
        optimal: ..."`` (:func:`~ikkt.learning.result.inconsistency_message`), every training
        demonstration named where a fold's learn found it so (at most :data:`NAMED`, the rest
        counted), with the range of its residual over those folds.
    """
    where = sum(1 for notes in per_fold if notes)
    if not where:
        return []
    residuals: dict[str, list[float]] = {}
    causes: dict[str, None] = {}
    for notes in per_fold:
        for n in notes:
            for name, r in n.residuals:
                residuals.setdefault(name, []).append(r)
            causes |= dict.fromkeys(n.notes)
    spans = [f"{name!r} ({_span(rs)})" for name, rs in residuals.items()]
    more = f" and {len(spans) - NAMED} more" if len(spans) > NAMED else ""
    named = ", ".join(spans[:NAMED]) + more
    return [f"in {where} of {len(per_fold)} folds, {inconsistency_message(named, list(causes))}"]


def _span(values: Sequence[float]) -> str:
    """``"1.00e+00"``, or the range ``"9.87e-01–1.00e+00"``."""
    lo, hi = f"{min(values):.2e}", f"{max(values):.2e}"
    return lo if lo == hi else f"{lo}–{hi}"
