"""What :func:`ikkt.cross_validate` says once for all its folds, not once per fold.

Each fold learns from all demonstrations but one, so a demonstration that violates the
problem's constraints (learned anyway: ``constraint_violations='report'``) was warned about in
every fold that trained on it, and by each learner that read it — 11 folds, 11 nearly equal
lines. :func:`violation_summary` gives one line per violated constraint term over the folds:
in how many folds, by how much (the range), which demonstrations. A learner that fails was
likewise warned about in every fold (the same cause 11 times): inside
:func:`failures_collected` its failures are recorded instead, and :func:`failure_summary`
gives one line per learner and cause.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence

from ._collect import Scoped, collect
from .kkt import ViolationNote
from .options import task_keys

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
