"""Leave-one-scene-out cross-validation over one demonstration set: :func:`cross_validate`.

Each fold learns from all demonstrations but one and re-plans the left-out scene with
:func:`~ikkt.learning.heldout.evaluate_generalisation`; the folds' reports are merged into one
:class:`~ikkt.learning.heldout_report.HeldoutReport` (rows with ``"fold"``, the rest keyed
``"<method>/<fold>"``) whose aggregate is over all folds. What every fold would repeat is said
once for all of them (:mod:`.heldout_notes`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

from .. import progress
from ..demos import Demonstration
from ..errors import DemonstrationError, InvalidInputError
from ..problem import MotionProblem
from ..solve import Solution
from .heldout import (
    Learner,
    MeasureFn,
    Predictor,
    SolveFn,
    SuccessFn,
    Theta,
    chosen_motions,
    draw_motions_collected,
    evaluate_generalisation,
)
from .heldout_notes import failure_summary, failures_collected, violation_summary
from .heldout_report import HeldoutReport
from .heldout_stats import aggregate_rows
from .kkt import ViolationNote, violations_collected
from .learner import demonstrations, identical_pairs

log = logging.getLogger(__name__)


def _add_fold(out: HeldoutReport, rep: HeldoutReport, i: int) -> None:
    """Fold ``i``'s report into ``out``: rows with ``"fold"``, the rest keyed ``<method>/<i>``."""
    out.rows += [{**r, "fold": i} for r in rep.rows]
    pairs: list[tuple[dict[str, Any], Mapping[str, Any]]] = [
        (out.thetas, rep.thetas),
        (out.failed, rep.failed),
        (out.motions, rep.motions),
        (out.fits, rep.fits),
        (out.seconds, rep.seconds),
    ]
    for mine, theirs in pairs:
        for m, v in theirs.items():
            mine[f"{m}/{i}"] = v


def _checked_demos(problem: MotionProblem, demos: Sequence[Demonstration]) -> list[Demonstration]:
    """:func:`cross_validate`'s demonstrations, each checked against the problem up front."""
    demos = demonstrations(demos)
    if len(demos) < 2:
        raise InvalidInputError(
            f"cross_validate needs at least two demonstrations, got {len(demos)}"
        )
    for d in demos:  # up front: a misfit would fail every fold that trains on it
        try:
            d.check(problem)
        except DemonstrationError as exc:
            raise DemonstrationError(
                f"cross_validate: every demonstration is trained on or held out in each fold, "
                f"so each must fit the problem: {exc.cause}",
                hint=exc.hint,
                cli_hint=exc.cli_hint,
            ) from None
    same = identical_pairs(demos)
    if same:
        i, j = same[0]
        raise InvalidInputError(
            f"cross_validate: demos[{i}] and demos[{j}] ({demos[i].label} and {demos[j].label}) "
            "are the same demonstration (same x and scene): its folds would train on the scene "
            "they test; pass each demonstration once"
        )
    return demos


def cross_validate(
    problem: MotionProblem,
    demos: Sequence[Demonstration],
    *,
    frame: str,
    learners: Mapping[str, Learner],
    solve: SolveFn | None = None,
    success: SuccessFn | None = None,
    measures: MeasureFn | None = None,
    cache: dict[Any, Solution] | None = None,
    thetas: Mapping[str, Theta | Sequence[Theta]] | None = None,
    predictors: Mapping[str, Predictor] | None = None,
) -> HeldoutReport:
    """Leave-one-scene-out: learn from all demonstrations but one, evaluate on that one
    (``thetas``: fixed θ baselines; ``predictors``: ``(problem, train, y) → (T, n)`` motions
    such as movement primitives, given the fold's training demonstrations and the left-out
    scene ``y``; both as :func:`evaluate_generalisation` takes them: a predictor that raises
    or returns a bad motion is that method's failure in that fold).

    A demonstration that violates the problem's constraints (learned anyway, with a
    learner's ``constraint_violations='report'``) is warned about once for all folds: one
    line per violated term, with the number of folds, the range of the violations and the
    demonstrations (:func:`ikkt.learning.heldout_notes.violation_summary`), not once per
    fold and learner. A learner that fails is warned about once per cause, with the number
    of folds and the left-out demonstrations (:func:`~.heldout_notes.failure_summary`); each
    fold's cause is in ``failed`` and the rows' ``status``.

    Returns:
        A :class:`HeldoutReport` whose rows carry ``"fold"`` (the index of the left-out
        demonstration) and whose aggregate is over all folds; ``thetas``, ``failed``,
        ``fits``, ``seconds`` and ``motions`` are keyed ``"<method>/<fold>"``, the
        ``draw_motions`` of the median and best draw over all folds ``"<method>/<j>/<fold>"``.

    Raises:
        InvalidInputError: fewer than two demonstrations, or two that are the same (same
            ``x`` and scene ``y``).
        DemonstrationError: a demonstration that does not fit the problem (another ``T``,
            time step, joints or scene), named, before any fold runs.
        LearningError: no demonstrations.
    """
    demos = _checked_demos(problem, demos)
    out = HeldoutReport(rows=[], aggregate={})
    violations: list[list[ViolationNote]] = []  # said once for all folds (heldout_notes)
    failures: list[list[tuple[str, str]]] = []
    drawn: list[dict[str, dict[str, Any]]] = []  # every draw's motions per fold
    for i, left_out in enumerate(progress.track(demos, "cross-validation folds", unit="fold")):
        rest = [d for j, d in enumerate(demos) if j != i]
        with (
            violations_collected() as notes,
            failures_collected() as failed,
            draw_motions_collected() as drew,  # the table's draws: over all folds
        ):
            rep = evaluate_generalisation(
                problem,
                rest,
                [left_out],
                frame=frame,
                learners=learners,
                thetas=thetas,
                predictors=predictors,
                solve=solve,
                success=success,
                measures=measures,
                cache=cache,
            )
        violations.append(notes)
        failures.append(failed)
        drawn.append(drew)
        _add_fold(out, rep, i)
    said = violation_summary(violations) + failure_summary(failures, [d.name for d in demos])
    for line in said:
        log.warning("%s", line)
    out.aggregate = aggregate_rows(out.rows)
    for i, drew in enumerate(drawn):
        for key, per in chosen_motions(drew, out.aggregate).items():
            out.draw_motions[f"{key}/{i}"] = per
    return out
