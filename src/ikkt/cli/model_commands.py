"""``ikkt learn`` and ``ikkt plan``: θ from demonstrations, and new motions from a model."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

import ikkt
from ikkt import (
    Demonstration,
    LearnedModel,
    LearnOptions,
    LearnResult,
    MotionProblem,
    RefineOptions,
    optimize,
    refine_theta,
)
from ikkt.errors import InvalidInputError
from ikkt.learning import RefineResult
from ikkt.task import Scene, Task, load_scenes, load_task

from .workflow import Outcome, add_json, command, fmt_vec, parse_theta, split_list, theta_for


# ----------------------------------------------------------------------------- learn
def learn_theta(
    problem: MotionProblem, demos: Sequence[Demonstration], options: LearnOptions
) -> LearnResult:
    """THE learner of ``ikkt learn``: the one place to switch the default estimator.

    Today plain inverse KKT (:func:`ikkt.learn`); when the robust learner lands, call it here.
    """
    return ikkt.learn(problem, demos, options)


def refine(
    problem: MotionProblem, demos: Sequence[Demonstration], result: LearnResult, tol: float
) -> RefineResult:
    """Trajectory matching from ``result``'s θ (:func:`ikkt.refine_theta`): θ whose optimal
    motions are closest to the demonstrations, the accurate estimate on noisy recordings."""
    start = {k: max(v, 1e-6) for k, v in result.theta.items()}
    free = [k for k in problem.parameters if result.identifiable.get(k, True)]
    try:
        return refine_theta(problem, demos, start, free, RefineOptions(tol=tol))
    except InvalidInputError as exc:
        raise InvalidInputError(
            f"--refine: {exc}; import recordings that start at the task's x0 with --start-tol"
        ) from None


def _learn(args: argparse.Namespace) -> Outcome:
    task = load_task(args.task)
    pb = task.problem()
    demos = [Demonstration.load(d, pb) for d in args.demos]
    options = task.learn_options(
        method=args.method,
        ridge=args.ridge,
        active_tol=args.active_tol,
        exclude=tuple(split_list(args.exclude) or ()) or None,
    )
    result = learn_theta(pb, demos, options)
    model = result.model(args.name or task.name)
    model.task, model.task_dir = task.to_dict(), None  # the task as written, absolute paths
    text = result.summary()
    refined: dict[str, Any] | None = None
    if args.refine:
        rr = refine(pb, demos, result, args.refine_tol)
        refined = {"theta_kkt": result.theta, "rms_start": rr.rms_start, "rms": rr.rms}
        refined.update(iterations=rr.iterations, converged=rr.converged, seconds=rr.seconds)
        model.theta = dict(rr.theta)
        model.provenance["refined"] = refined
        text += (
            f"\nrefined by trajectory matching ({rr.iterations} iterations, {rr.seconds:.1f} s):"
        )
        text += f" RMS distance to the demonstrations {rr.rms_start:.3g} -> {rr.rms:.3g} rad"
        text += "".join(f"\n  {k:>20s} = {v:.6g}" for k, v in rr.theta.items())
    dest = model.save(args.output)
    payload = {
        "model": str(dest),
        "theta": model.theta,
        "refined": refined,
        "theta_identifiable": result.theta_identifiable(),
        "identifiable": result.identifiable,
        "unidentifiable": result.unidentifiable,
        "objective_relative": result.objective_relative,
        "demos": [
            {"name": d.name, "kkt_relative": d.kkt_relative_after, "active_rows": d.n_active}
            for d in result.demos
        ],
    }
    return 0, payload, text + f"\nwrote {dest}"


# ----------------------------------------------------------------------------- plan
def _source(args: argparse.Namespace) -> tuple[Task, dict[str, float], str]:
    """The task and θ to plan with: from a model file, or a task file and ``--theta``."""
    path = Path(args.source)
    if path.suffix.lower() == ".json":
        if args.theta:
            raise InvalidInputError("--theta is for task files; a model file has its θ")
        model = LearnedModel.load(path)
        task = model.get_task()
        return task, model.theta_for(task.problem()), f"model {path}"
    task = load_task(path)
    return task, theta_for(task.problem(), parse_theta(args.theta)), f"task {path}"


def _scene(args: argparse.Namespace) -> Scene | None:
    if not args.env:
        return None
    scenes = load_scenes(args.env)
    if args.scene is None:
        if len(scenes) > 1:
            names = ", ".join(s.name for s in scenes)
            raise InvalidInputError(f"{args.env} holds several scenes ({names}); pick one: --scene")
        return scenes[0]
    for s in scenes:
        if s.name == args.scene:
            return s
    raise InvalidInputError(f"{args.env} has no scene {args.scene!r}")


def _targets(pb: MotionProblem, sol: Any, y: dict[str, Any]) -> dict[str, float]:
    """Largest residual norm of each cost term (how far from its target it ended)."""
    ev = pb.evaluate(sol.x, y, prefix=sol.prefix)
    return {
        te.term.name: float(np.linalg.norm(te.value, axis=1).max()) for te in ev.of_kind("cost")
    }


def _plan(args: argparse.Namespace) -> Outcome:
    task, theta, origin = _source(args)
    scene = _scene(args)
    pb = task.problem()
    if scene is not None:
        x0, prefix = scene.start_for(task)
        if x0 is not None or prefix is not None:
            pb.set_prefix(x0=x0, prefix=prefix)
    y = task.environment(scene)
    init = None if args.init is None else Demonstration.load(args.init, pb).x
    sol = optimize(pb, theta, y, init=init)
    name = Path(args.output).stem
    demo = Demonstration.from_solution(pb, sol, y, name=name)
    demo.metadata["plan"] = {
        "from": origin,
        "scene": None if scene is None else scene.name,
        "theta": theta,
        "converged": sol.converged,
        "reason": sol.reason,
        "max_violation": sol.max_violation,
        "cost": sol.cost,
        "notes": sol.notes,
    }
    base = Path(args.output)
    base = base.with_suffix("") if base.suffix in (".npz", ".csv") else base
    npz = demo.save(base.with_name(base.name + ".npz"))
    csv = demo.to_csv(base.with_name(base.name + ".csv"))
    residuals = _targets(pb, sol, y)
    payload = {"plan": str(npz), "csv": str(csv), **demo.metadata["plan"], "residuals": residuals}
    lines = [f"planned {task.name!r} from {origin} in scene {payload['scene'] or '(defaults)'}"]
    lines += [sol.summary(), f"  final x {fmt_vec(sol.x[-1])}"]
    lines += [f"  cost term {k}: largest residual {v:.3g}" for k, v in residuals.items()]
    lines.append(f"wrote {npz} and {csv}")
    if not sol.converged:
        print(
            f"error: the solve did not converge ({sol.reason}); the plan was written to {npz} "
            "for inspection",
            file=sys.stderr,
        )
        return 1, payload, "\n".join(lines)
    return 0, payload, "\n".join(lines)


def register(sub: Any) -> None:
    p = sub.add_parser("learn", help="learn θ from demonstrations; write a model file")
    p.add_argument("task", metavar="TASK")
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration files (.npz)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file (.json)")
    p.add_argument("--name", help="the model's name (default: the task's)")
    p.add_argument("--method", choices=["simplex", "sphere", "joint"], help="the QP variant")
    p.add_argument("--ridge", type=float, help="ridge regularisation (LearnOptions.ridge)")
    p.add_argument("--active-tol", type=float, help="inequality activity tolerance")
    p.add_argument("--exclude", help="parameters held at 0 (comma separated)")
    p.add_argument(
        "--refine",
        action="store_true",
        help="then match the optimal motions to the demonstrations (accurate on noisy data; "
        "needs demonstrations that start at the task's x0)",
    )
    p.add_argument("--refine-tol", type=float, default=1e-4, help="refinement step tolerance")
    add_json(p)
    p.set_defaults(func=command(_learn))

    p = sub.add_parser("plan", help="plan a new scene with a model (or a task and --theta)")
    p.add_argument("source", metavar="MODEL|TASK", help="a model file (.json) or a task file")
    p.add_argument("--env", metavar="SCENE", help="scene file (TOML or JSON)")
    p.add_argument("--scene", help="the scene's name, when the file holds several")
    p.add_argument("--theta", help="with a task file: θ as name=value,... (default: all 1)")
    p.add_argument("--init", metavar="DEMO", help="start the solver from this trajectory")
    p.add_argument(
        "-o", "--output", required=True, metavar="PLAN", help="writes PLAN.npz, PLAN.csv"
    )
    add_json(p)
    p.set_defaults(func=command(_plan))
