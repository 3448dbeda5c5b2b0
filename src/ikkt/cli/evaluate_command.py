"""``ikkt evaluate``: how well θ learned from your demonstrations plans your held-out scenes.

Leave one demonstration out, learn θ from the others (robust, the default of ``ikkt learn``,
and plain inverse KKT), plan the left-out scene with it — with the θ the model file ``ikkt
learn`` writes plans with (``planning_theta()``: the parameters that move no optimal motion at
the mean weight, ``LearnedModel.theta_for``) — and compare the plan with the
demonstration: the RMS joint distance [rad] and the RMS distance of the tool frame [mm] over
the horizon, and whether the plan meets the scene's constraints. The same for the baselines a
learned θ has to beat: uniform θ and random θ (Dirichlet draws; their median and best draw).
:func:`ikkt.learning.heldout.cross_validate` does the work; the paper's experiments use the
same tables (``ikkt reproduce ... --json``).

For demonstrations imported from recordings the distances are taken at the recorded samples,
each plan's onset and duration aligned to the recording in the distance reported
(:mod:`ikkt.learning.heldout_timing`): the recording's clock is not the plan's, and on the
grid values as imported the import's timing put a floor of ≈ 1 mm under every method's tool
distance on the tutorial's wipe task padded with 0.5 s of rest (robust θ: 0.97 mm there, 0.09
mm aligned, as on recordings over the horizon).
"""

from __future__ import annotations

import argparse
from typing import Any

from ikkt.errors import InvalidInputError
from ikkt.learning.heldout import (
    cross_validate,
    dirichlet_thetas,
    kkt_learner,
    uniform_theta,
)
from ikkt.learning.heldout_stats import format_aggregate
from ikkt.learning.robust import RobustOptions, robust_learner
from ikkt.task import Task, load_task

from .args import nonnegative_int
from .model_commands import demos_on_horizons
from .workflow import Outcome, add_json, command, note_size


def tool_frame(task: Task, given: str | None) -> str:
    """The frame whose distance the table reports: ``given`` (checked), else the first frame
    a cost or constraint term of the task reads (its tool)."""
    if given is not None:
        task.robot.frame_id(given)  # an unknown frame: UnknownFrameError with close names
        return given
    for spec in task.terms:
        frame = getattr(spec.feature, "frame", None)
        if isinstance(frame, str):
            return frame
    raise InvalidInputError(
        "the task has no term on a frame: give the tool frame with --frame (ikkt robots --frames)"
    )


def _evaluate(args: argparse.Namespace) -> Outcome:
    task = load_task(args.task)
    pb = task.problem()
    demos, pbs = demos_on_horizons(task, pb, args.demos)
    own = [d.name for d, p in zip(demos, pbs, strict=True) if p is not pb]
    if own:
        raise InvalidInputError(
            f"ikkt evaluate plans the scenes on the task's horizon; {', '.join(own)} have their "
            "own (imported with --duration keep): import them with --duration scale to evaluate"
        )
    if len(demos) < 2:
        raise InvalidInputError(
            f"ikkt evaluate leaves one demonstration out and learns from the others: it needs "
            f"at least 2, got {len(demos)}"
        )
    frame = tool_frame(task, args.frame)
    note_size(f"{len(demos)} folds, T = {pb.T} steps")
    learners = {
        "robust": robust_learner(RobustOptions(timing=args.timing)),
        "plain": kkt_learner(task.learn_options(), quiet=True),  # the table judges it
    }
    thetas: dict[str, Any] = {"uniform": uniform_theta(pb)}
    if args.draws > 0:
        thetas["random"] = dirichlet_thetas(pb, args.draws, seed=args.seed)
    report = cross_validate(pb, demos, frame=frame, learners=learners, thetas=thetas)
    payload = {"frame": frame, "folds": len(demos), **report.to_json()}
    text = (
        f"leave-one-out over {len(demos)} demonstrations (plans of each left-out scene against "
        f"its demonstration; tool frame {frame}):\n" + format_aggregate(report.aggregate)
    )
    verdict = _verdict(report.aggregate)
    if verdict:
        text += "\n" + verdict
    return 0, payload, text


def _verdict(aggregate: dict[str, dict[str, Any]]) -> str:
    """A line per learner: its mean tool distance against the baselines' (the random θ's
    median draw, as in the table)."""

    def task_mm(a: dict[str, Any] | None) -> float | None:
        if a is not None and "draws" in a:
            a = a["median"]
        v = None if a is None else a.get("rms_task_mean")
        return None if v is None else 1e3 * float(v)

    base = {"uniform θ": task_mm(aggregate.get("uniform"))}
    base["random θ (median draw)"] = task_mm(aggregate.get("random"))
    lines = []
    for method in ("robust", "plain"):
        mine = task_mm(aggregate.get(method))
        if mine is None:
            continue
        parts = []
        for name, v in base.items():
            if v is None or mine <= 0:
                continue
            ratio = v / mine
            how = f"{ratio:.3g}× closer than" if ratio >= 1 else f"{1 / ratio:.3g}× farther than"
            parts.append(f"{how} {name} ({v:.3g} mm)")
        if parts:
            lines.append(f"{method}: {mine:.3g} mm from the held-out motions, " + ", ".join(parts))
    return "\n".join(lines)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "evaluate",
        help="leave-one-out: learned θ against uniform and random θ on your held-out scenes",
    )
    p.add_argument("task", metavar="TASK", help="the task file (TOML) the demonstrations are of")
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration files (.npz), ≥ 2")
    p.add_argument("--frame", help="the tool frame of the task distance (default: the task's)")
    p.add_argument(
        "--draws", type=nonnegative_int, default=10, help="random θ baselines (default 10)"
    )
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the random θ")
    p.add_argument(
        "--timing",
        choices=["fit", "onset", "import"],
        default="fit",
        help="the robust learner's RobustOptions.timing (as ikkt learn --timing)",
    )
    add_json(p)
    p.set_defaults(func=command(_evaluate))
