"""Learned models: θ with what it belongs to, as JSON files."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InvalidInputError, UnknownParameterError
from ..files import to_jsonable, write_atomic
from ..problem import MotionProblem

if TYPE_CHECKING:
    from ..task import Task

MODEL_FORMAT = "ikkt-learned-model"
MODEL_VERSION = 1


@dataclass
class LearnedModel:
    """A learned θ with what it belongs to, as saved in a JSON model file.

    File (``format`` ``"ikkt-learned-model"``, ``version`` 1): ``parameters`` (names, θ order),
    ``theta`` (by name, ``Σθ = 1``), ``identifiable`` (by name), ``problem`` (the problem's
    ``describe()``: robot, T, τ, terms...), ``provenance`` (ikkt version, UTC date, method,
    demonstration names, options) and, when the problem can be written as a task file,
    ``task``: the task's tables (docs/tasks.md; paths relative to the model file). With a task,
    the model file alone re-plans: ``model.build_problem()`` rebuilds the problem and
    ``optimize(problem, model.theta_for(problem), y)`` solves it. Files without ``task``
    (older ones, or problems with a ``CustomFeature``) load as before; build their problem in
    code.

    Attributes:
        parameters: parameter names.
        theta: θ by name.
        identifiable: per parameter, whether its value was determined by the data.
        problem: description of the problem learned on.
        provenance: where the model comes from.
        task: the task's tables (``None`` when the problem cannot be written as a task).
        task_dir: the folder the task's relative paths resolve against (the model file's).
    """

    parameters: tuple[str, ...]
    theta: dict[str, float]
    identifiable: dict[str, bool]
    problem: dict[str, Any]
    provenance: dict[str, Any]
    task: dict[str, Any] | None = None
    task_dir: Path | None = None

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
                "this model holds no task (written by an older ikkt, or learned on a problem "
                "a task file cannot express): build the problem in code and use theta_for()"
            )
        return Task(self.task, base_dir=self.task_dir)

    def build_problem(self) -> MotionProblem:
        """The problem the model was learned on, rebuilt from its task (:meth:`get_task`)."""
        return self.get_task().problem()

    def theta_for(self, problem: MotionProblem, check_terms: bool = False) -> dict[str, float]:
        """θ by name for ``problem``, checking that its parameters are the model's.

        Args:
            problem: the problem to solve with this θ.
            check_terms: also require the same term descriptions as the learning problem
                (horizon, time step and prefix may differ).

        Raises:
            UnknownParameterError: parameter names differ (lists the differences).
            InvalidInputError: with ``check_terms``, the terms differ.
        """
        mine, theirs = list(self.parameters), list(problem.parameters)
        if set(mine) != set(theirs):
            raise UnknownParameterError(
                f"the model's parameters {mine} do not match the problem's {theirs}: "
                f"missing from the problem {sorted(set(mine) - set(theirs))}, "
                f"unknown to the model {sorted(set(theirs) - set(mine))}"
            )
        if check_terms:
            a = to_jsonable(self.problem.get("terms"))
            b = to_jsonable(problem.describe().get("terms"))
            if json.dumps(a, sort_keys=True) != json.dumps(b, sort_keys=True):
                raise InvalidInputError(
                    "the problem's terms differ from those the model was learned on"
                )
        return {k: float(self.theta[k]) for k in theirs}

    def to_json(self, task_dir: Path | None = None) -> dict[str, Any]:
        """The JSON object written by :meth:`save` (task paths relative to ``task_dir``)."""
        out = {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "parameters": list(self.parameters),
            "theta": {k: float(self.theta[k]) for k in self.parameters},
            "identifiable": {k: bool(self.identifiable.get(k, False)) for k in self.parameters},
            "problem": to_jsonable(self.problem),
            "provenance": to_jsonable(self.provenance),
        }
        if self.task is not None:
            out["task"] = to_jsonable(self._rebased_task(task_dir))
        return out

    def _rebased_task(self, task_dir: Path | None) -> dict[str, Any]:
        from ..task import rebase_paths

        assert self.task is not None
        return rebase_paths(self.task, self.task_dir, task_dir)

    def save(self, path: str | Path) -> Path:
        """Write the JSON file atomically (temporary file, then ``os.replace``).

        The task's URDF path is written relative to the file's folder, so model, task and
        robot files can move together.
        """
        folder = Path(path).resolve().parent
        text = json.dumps(self.to_json(folder), indent=2, allow_nan=False)

        def write(tmp: str) -> None:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")

        return write_atomic(path, write, ".json")

    @classmethod
    def load(cls, path: str | Path) -> LearnedModel:
        """Read a model file.

        Raises:
            InvalidInputError: missing file, invalid JSON, wrong format or version, or
                inconsistent content (θ not matching the parameter names, negative or NaN θ).
        """
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError(f"model file {str(p)!r} does not exist")
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise InvalidInputError(f"cannot read model file {str(p)!r}: {exc}") from exc
        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise InvalidInputError(f"{str(p)!r} is not an ikkt model (format {MODEL_FORMAT!r})")
        if int(data.get("version", -1)) > MODEL_VERSION:
            raise InvalidInputError(
                f"{str(p)!r}: model version {data.get('version')} is newer than this ikkt "
                f"supports ({MODEL_VERSION}); update ikkt"
            )
        params = data.get("parameters")
        theta = data.get("theta")
        if not isinstance(params, list) or not isinstance(theta, dict):
            raise InvalidInputError(f"{str(p)!r}: 'parameters' (list) and 'theta' (object) needed")
        if set(params) != set(theta):
            raise InvalidInputError(
                f"{str(p)!r}: theta names {sorted(theta)} differ from parameters {params}"
            )
        vals = np.array([theta[k] for k in params], dtype=float)
        if not np.all(np.isfinite(vals)) or np.any(vals < 0):
            raise InvalidInputError(f"{str(p)!r}: theta must be finite and ≥ 0")
        return cls(
            parameters=tuple(params),
            theta={k: float(theta[k]) for k in params},
            identifiable={k: bool(v) for k, v in dict(data.get("identifiable", {})).items()},
            problem=dict(data.get("problem", {})),
            provenance=dict(data.get("provenance", {})),
            task=_task_table(p, data.get("task")),
            task_dir=p.resolve().parent,
        )


def package_version() -> str:
    """The installed ikkt distribution's version ("unknown" when run from a source tree)."""
    try:
        from importlib.metadata import version

        return version("ikkt")
    except Exception:  # noqa: BLE001 - not installed as a distribution
        return "unknown"


def _task_table(path: Path, task: object) -> dict[str, Any] | None:
    if task is None:
        return None
    if not isinstance(task, dict):
        raise InvalidInputError(f"{str(path)!r}: 'task' must be an object (a task's tables)")
    return task
