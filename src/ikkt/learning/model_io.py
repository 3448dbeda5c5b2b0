"""Learned models: θ with what it belongs to, as JSON files."""

from __future__ import annotations

import functools
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..checks import did_you_mean
from ..errors import InvalidInputError, UnknownParameterError
from ..files import (
    check_header,
    check_output_path,
    check_path,
    header_field,
    not_a_file,
    read_text,
    to_jsonable,
    write_json_atomic,
)
from ..problem import MotionProblem
from .metrics import fill_weights

if TYPE_CHECKING:
    from ..task import Task

MODEL_FORMAT = "ikkt-learned-model"
MODEL_VERSION = 3

log = logging.getLogger(__name__)


@dataclass
class LearnedModel:
    """A learned θ with what it belongs to, as saved in a JSON model file.

    File (``format`` ``"ikkt-learned-model"``, ``version`` 3): ``parameters`` (names, θ order),
    ``theta`` (by name, ``Σθ = 1``: the learner's ``theta``), ``identifiable`` (by name),
    ``inert`` (the parameters that move no optimal trajectory, which planning fills:
    :meth:`planning_theta`), ``robot`` (the identity of the robot learned on: name, joint
    names and a hash of the reduced model, see :attr:`ikkt.Robot.identity`), ``problem`` (the
    problem's ``describe()``: robot, T, τ, terms...) and ``provenance`` (ikkt version, UTC
    date, method — ``"simplex"``... for inverse KKT, ``"robust"`` for :func:`ikkt.learn_robust`
    with its noise level and verdict —, demonstration names, options). Version 2 files
    (without ``inert``) and version 1 files (without ``robot`` either; their robot is not
    checked) are still read, and plan with θ as saved. When the problem can be written as a
    task file, ``task`` holds the task's tables (docs/tasks.md; paths relative to the model
    file): ``model.build_problem()`` rebuilds the problem and
    ``optimize(problem, model.theta_for(problem), y)`` solves it. Files without ``task``
    (older ones, or problems with a ``CustomFeature``) load as before; build their problem in
    code.

    Attributes:
        parameters: parameter names.
        theta: θ by name.
        identifiable: per parameter, whether its value was determined by the data.
        problem: description of the problem learned on.
        provenance: where the model comes from.
        robot: identity of the robot learned on (``None``: unknown, an old file).
        task: the task's tables (``None`` when the problem cannot be written as a task).
        task_dir: the folder the task's relative paths resolve against (the model file's).
        inert: parameters that move no optimal trajectory (not identifiable, not excluded):
            :meth:`planning_theta` gives them the mean weight of the others, as the learner's
            ``planning_theta()`` and the held-out evaluation do (empty for older files).
    """

    parameters: tuple[str, ...]
    theta: dict[str, float]
    identifiable: dict[str, bool]
    problem: dict[str, Any]
    provenance: dict[str, Any]
    robot: dict[str, Any] | None = None
    task: dict[str, Any] | None = None
    task_dir: Path | None = None
    inert: tuple[str, ...] = ()

    def get_task(self) -> Task:
        """The :class:`ikkt.task.Task` the model was learned on.

        Raises:
            InvalidInputError: the file holds no task (an older file, or a problem that a task
                cannot express); build the problem in code and use :meth:`theta_for`.
            TaskError: the task no longer loads (e.g. its URDF moved).
        """
        from ..task import Task

        if self.task is None:
            raise InvalidInputError(
                f"this model holds no task ({self._why_no_task()})",
                hint="build the problem in code and use theta_for()",
                cli_hint="plan from Python: build the problem in code, then "
                "optimize(problem, LearnedModel.load(MODEL).theta_for(problem), y)",
            )
        return Task(self.task, base_dir=self.task_dir)

    def _why_no_task(self) -> str:
        """Why :attr:`task` is ``None``: the features of :attr:`problem` that a task file
        cannot name (a ``CustomFeature``, a ``Feature`` subclass of the user's own), else an
        older file."""
        from ..task._features import feature_classes

        known = set(feature_classes()) - {"CustomFeature"}
        terms = self.problem.get("terms") if isinstance(self.problem, dict) else None
        kinds = [
            t["feature"].get("type")
            for t in (terms if isinstance(terms, list) else [])
            if isinstance(t, dict) and isinstance(t.get("feature"), dict)
        ]
        foreign = sorted({str(k) for k in kinds if k not in known})
        if not foreign:
            return "written by an older ikkt, or learned on a problem a task file cannot express"
        return (
            f"its problem has feature(s) a task file cannot name: {', '.join(foreign)} "
            "(a CustomFeature or a Feature subclass of your own is Python code; task files name "
            "the features of ikkt.features)"
        )

    def build_problem(self) -> MotionProblem:
        """The problem the model was learned on, rebuilt from its task (:meth:`get_task`)."""
        return self.get_task().problem()

    def planning_theta(self) -> dict[str, float]:
        """θ to plan with, by name: :attr:`theta` with the :attr:`inert` parameters at the
        mean weight of the other positive ones — the rule of
        :meth:`ikkt.LearnResult.planning_theta` and :meth:`ikkt.RobustResult.planning_theta`,
        so the model plans with the θ the held-out evaluation
        (:func:`ikkt.evaluate_generalisation`, ``ikkt evaluate``) judged. With weight 0 such a
        term can leave the solver in another local minimum."""
        return fill_weights(self.theta, self.inert)

    def theta_for(self, problem: MotionProblem, check_terms: bool = False) -> dict[str, float]:
        """θ to plan ``problem`` with (:meth:`planning_theta`), by name in the problem's order,
        checking its robot and that its parameters are the model's.

        Args:
            problem: the problem to solve with this θ.
            check_terms: also require the same term descriptions as the learning problem
                (horizon, time step and prefix may differ).

        Raises:
            InvalidInputError: ``problem`` is not a MotionProblem, its robot is not the one the
                model was learned on, or (with ``check_terms``) the terms differ.
            UnknownParameterError: parameter names differ (lists the differences).
        """
        if not isinstance(problem, MotionProblem):
            raise InvalidInputError(
                f"theta_for needs a MotionProblem, got {type(problem).__name__}"
            )
        if self.robot is not None and problem.robot.identity != self.robot:
            mine = self.robot
            theirs = problem.robot.identity
            raise InvalidInputError(
                f"the model was learned on robot {mine.get('name')!r} (model "
                f"{mine.get('model_sha256')}, joints {mine.get('joints')}) and cannot be applied "
                f"to robot {theirs['name']!r} (model {theirs['model_sha256']}, joints "
                f"{theirs['joints']}); learn a model for this robot"
            )
        mine_p, theirs_p = list(self.parameters), list(problem.parameters)
        if set(mine_p) != set(theirs_p):
            raise UnknownParameterError(
                f"the model's parameters {mine_p} do not match the problem's {theirs_p}: "
                f"missing from the problem {sorted(set(mine_p) - set(theirs_p))}, "
                f"unknown to the model {sorted(set(theirs_p) - set(mine_p))}"
            )
        if check_terms:
            a = to_jsonable(self.problem.get("terms"))
            b = to_jsonable(problem.describe().get("terms"))
            if json.dumps(a, sort_keys=True) != json.dumps(b, sort_keys=True):
                raise InvalidInputError(
                    "the problem's terms differ from those the model was learned on"
                )
        plan = self.planning_theta()
        return {k: float(plan[k]) for k in theirs_p}

    def to_json(self, task_dir: Path | None = None) -> dict[str, Any]:
        """The JSON object written by :meth:`save` (task paths relative to ``task_dir``).

        Raises:
            InvalidInputError: a θ value that is NaN, infinite or negative (names it).
            UnknownParameterError: a θ name that is not one of :attr:`parameters` (it would be
                dropped from the file; names the close matches).
        """
        unknown = [k for k in self.theta if k not in self.parameters]
        if unknown:
            hints = "".join(did_you_mean(k, self.parameters) for k in unknown[:1])
            raise UnknownParameterError(
                f"cannot save the model: theta has {unknown}{hints}, not among its parameters "
                f"{list(self.parameters)} (the file would drop them)"
            )
        for k in self.parameters:
            v = self.theta.get(k)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise InvalidInputError(
                    f"cannot save the model: theta[{k!r}] = {v!r} is not a finite number ≥ 0"
                )
        unknown = sorted(set(self.inert) - set(self.parameters))
        if unknown:
            raise InvalidInputError(
                f"cannot save the model: inert parameters {unknown} are not among its "
                f"parameters {list(self.parameters)}"
            )
        out = {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "parameters": list(self.parameters),
            "theta": {k: float(self.theta[k]) for k in self.parameters},
            "identifiable": {k: bool(self.identifiable.get(k, False)) for k in self.parameters},
            "inert": [k for k in self.parameters if k in self.inert],
            "problem": to_jsonable(self.problem),
            "provenance": to_jsonable(self.provenance),
        }
        if self.robot is not None:
            out["robot"] = to_jsonable(self.robot)
        if self.task is not None:
            out["task"] = to_jsonable(self._rebased_task(task_dir))
        return out

    def _rebased_task(self, task_dir: Path | None) -> dict[str, Any]:
        from ..task import rebase_paths

        assert self.task is not None
        return rebase_paths(self.task, self.task_dir, task_dir)

    def save(self, path: str | Path) -> Path:
        """Write the JSON file atomically (:mod:`ikkt.files`).

        The task's URDF path is written relative to the file's folder, so model, task and
        robot files can move together.

        Raises:
            InvalidInputError: NaN or negative θ, or content that is not JSON data.
            UnknownParameterError: a θ name that is not a parameter (nothing is written).
        """
        dest = check_output_path(path)
        return write_json_atomic(dest, self.to_json(dest.resolve().parent))

    @classmethod
    def load(cls, path: str | Path) -> LearnedModel:
        """Read a model file.

        Raises:
            InvalidInputError: missing file, not UTF-8, invalid JSON, wrong format or version,
                fields of the wrong type, or inconsistent content (θ not matching the parameter
                names, negative or NaN θ); the message names the file and the field.
        """
        p = check_path(path)
        where = repr(str(p))
        if not p.is_file():
            raise InvalidInputError(f"model file {where} {not_a_file(p)}")
        try:
            data = json.loads(read_text(p))
        except UnicodeDecodeError as exc:
            raise InvalidInputError(
                f"model file {where} is not UTF-8 JSON (byte {exc.start})"
            ) from None
        except (OSError, json.JSONDecodeError) as exc:
            raise InvalidInputError(f"cannot read model file {where}: {exc}") from None
        header = check_header(
            data,
            fmt=MODEL_FORMAT,
            version=MODEL_VERSION,
            where=where,
            error=InvalidInputError,
            what="ikkt model",
        )
        model = cls._from_header(header, where)
        model.task = _task_table(p, header.get("task"))
        model.task_dir = p.resolve().parent
        return model

    @classmethod
    def _from_header(cls, data: dict[str, Any], where: str) -> LearnedModel:
        field = functools.partial(header_field, data, where=where, error=InvalidInputError)
        params = field("parameters", list, items=str)
        theta = field("theta", dict, items=(int, float))
        identifiable = field("identifiable", dict, default={}, items=bool)
        problem = field("problem", dict, default={})
        provenance = field("provenance", dict, default={})
        robot = field("robot", dict, default=None)
        inert = field("inert", list, items=str) if data["version"] >= 3 else []
        if len(set(params)) != len(params):
            raise InvalidInputError(f"{where}: 'parameters' lists a name twice: {params}")
        if set(params) != set(theta):
            raise InvalidInputError(
                f"{where}: theta names {sorted(theta)} differ from parameters {params}"
            )
        bad = [k for k in params if not math.isfinite(theta[k]) or theta[k] < 0]
        if bad:
            raise InvalidInputError(
                f"{where}: theta of {bad} must be finite and ≥ 0, got {[theta[k] for k in bad]}"
            )
        if robot is not None:
            for key, types in (("name", str), ("joints", list), ("model_sha256", str)):
                header_field(robot, key, types, where=f"{where} 'robot'", error=InvalidInputError)
        elif data["version"] >= 2:
            raise InvalidInputError(
                f"{where}: a version {data['version']} model needs the 'robot' identity"
            )
        else:
            log.warning("%s: a version 1 model without robot identity; robot not checked", where)
        options = provenance.get("options")  # the learner's: its exclude stays at 0
        held = options.get("exclude") if isinstance(options, dict) else None
        _check_inert(data["version"], where, params, theta, identifiable, inert, held)
        return cls(
            parameters=tuple(params),
            theta={k: float(theta[k]) for k in params},
            identifiable={k: bool(v) for k, v in identifiable.items()},
            problem=dict(problem),
            provenance=dict(provenance),
            robot=None if robot is None else dict(robot),
            inert=tuple(inert),
        )


def package_version() -> str:
    """The installed ikkt distribution's version ("unknown" when run from a source tree)."""
    try:
        from importlib.metadata import version

        return version("ikkt")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


def _check_inert(
    version: int,
    where: str,
    params: list[str],
    theta: dict[str, float],
    identifiable: dict[str, bool],
    inert: list[str],
    excluded: object,
) -> None:
    """``inert`` names parameters of the model that are not identifiable; a file older than
    version 3 has none, and its unidentifiable parameters at θ = 0 (not ``excluded`` by its
    options, which stay at 0 anyway) are planned at 0 (said)."""
    wrong = [k for k in inert if k not in params or identifiable.get(k, False)]
    if wrong:
        raise InvalidInputError(
            f"{where}: 'inert' lists {wrong}, which are not unidentifiable parameters of the "
            f"model {params}"
        )
    held = set(excluded) if isinstance(excluded, list) else set()
    zero = [k for k in params if not identifiable.get(k, True) and theta[k] == 0 and k not in held]
    if version < 3 and zero:
        log.warning(
            "%s: a version %d model does not say which unidentifiable parameters move no "
            "optimal trajectory; %s are planned at their saved θ = 0, not at the mean weight "
            "the held-out evaluation and newer model files use (learn it again to plan as "
            "evaluated)",
            where,
            version,
            zero,
        )


def _task_table(path: Path, task: object) -> dict[str, Any] | None:
    if task is None:
        return None
    if not isinstance(task, dict):
        raise InvalidInputError(f"{str(path)!r}: 'task' must be an object (a task's tables)")
    return task
