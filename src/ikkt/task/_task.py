"""The :class:`Task`: a checked task file, and the problem, environments and options it gives."""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import IkktError, TaskError
from ..features import Feature
from ..files import check_output_path, write_text_atomic
from ..learning import LearnOptions
from ..problem import KINDS, MotionProblem
from ..robot import Robot
from ..robots import is_package_uri
from ..scaling import SCALINGS
from ..timebasis import basis_from_spec
from ._features import build_feature, feature_args, feature_class
from ._robot import read_robot
from ._schema import (
    EnvValue,
    Horizon,
    Table,
    check_finite,
    number_array,
    read_env,
    read_horizon,
    read_times,
)
from ._source import Source, read_file, refuse_other_kinds, suggest
from ._toml import dumps

FORMAT = "ikkt-task"
VERSION = 1
TOP_KEYS = (
    "format",
    "version",
    "name",
    "description",
    "scaling",
    "robot",
    "horizon",
    "start",
    "env",
    "terms",
    "learn",
)
TERM_KEYS = (
    "name",
    "feature",
    "args",
    "kind",
    "times",
    "param",
    "weight",
    "scale",
    "scaling",
    "basis",
)
COST_ONLY = ("param", "weight", "scale", "scaling", "basis")
LEARN_KEYS = tuple(f.name for f in fields(LearnOptions))


@dataclass(frozen=True)
class TermSpec:
    """One ``[[terms]]`` entry, checked.

    Attributes:
        index: position in ``terms`` (0-based).
        name: the term name given, or ``None``.
        feature: the built feature.
        kind: ``"cost"``, ``"eq"`` or ``"ineq"``.
        times: the time selection for :meth:`ikkt.MotionProblem.resolve_times`.
        param: the cost parameter (``None``: the term's name).
        weight: fixed factor on θ.
        scale: explicit typical magnitude, or ``None``.
        scaling: this term's scaling, or ``None`` (the task's).
        basis: the time basis table ``{kind, count, width}``, or ``None``.
    """

    index: int
    name: str | None
    feature: Feature
    kind: str
    times: str | int | list[int]
    param: str | None
    weight: float
    scale: float | None
    scaling: str | None
    basis: dict[str, Any] | None = None


class Task:
    """A task file's content, checked: robot, horizon, start, environment values, terms, learning.

    Build one with :func:`load_task` (a file), ``Task(data)`` (a dict in the file's layout,
    docs/tasks.md) or :meth:`ikkt.MotionProblem.to_task`. Everything is checked when the task
    is made, including building the problem once, so a task that loads also plans.

    Args:
        data: the file's tables.
        base_dir: the folder relative paths (the URDF) resolve against (default: the file's
            folder, else the working directory).
        source: the file, for error locations.

    Attributes:
        data: the tables (as given; :meth:`to_dict` rebases paths).
        name: the task's name.
        robot: the robot.
        horizon: ``T``, ``tau``, ``order``.
        env: the declared environment values by name.
        terms: the checked terms.
        scaling: ``"auto"`` (default in task files) or ``"none"``.

    Raises:
        TaskError: anything malformed; the message names the file, key path and line.
    """

    def __init__(
        self,
        data: Mapping[str, Any],
        base_dir: str | Path | None = None,
        source: Source | None = None,
    ) -> None:
        self.data: dict[str, Any] = copy.deepcopy(dict(data))
        self.source = source or Source()
        self.path = self.source.path
        if base_dir is not None:
            self.base_dir = Path(base_dir).resolve()
        else:
            self.base_dir = (self.path.parent if self.path else Path.cwd()).resolve()
        self._compile()

    # ------------------------------------------------------------------ checks
    def _compile(self) -> None:
        check_finite(self.data, self.source)  # TOML reads nan and inf: no task value is one
        root = Table(self.data, self.source)
        root.only(TOP_KEYS, "a task file")
        if root.get("format", str, FORMAT) != FORMAT:
            raise root.error("format", f'must be "{FORMAT}" (or left out)')
        if root.get("version", int, VERSION) > VERSION:
            raise root.error("version", f"is newer than this ikkt reads ({VERSION}); update ikkt")
        stem = self.path.stem if self.path else "task"
        self.name: str = root.get("name", str, stem)
        self.description: str = root.get("description", str, "")
        self.scaling: str = _choice(root, "scaling", SCALINGS, "auto")
        robot_t = root.table("robot", required=True)
        horizon_t = root.table("horizon", required=True)
        assert robot_t is not None and horizon_t is not None
        self.robot: Robot = read_robot(robot_t, self.base_dir)
        self.horizon: Horizon = read_horizon(horizon_t)
        self._x0, self._prefix = self._read_start(root.table("start"))
        self.env: dict[str, EnvValue] = read_env(root.table("env") or Table({}, self.source))
        raw_terms = root.data.get("terms")
        if not isinstance(raw_terms, list) or not raw_terms:
            raise root.error("terms", "give at least one [[terms]] table (costs or constraints)")
        self.terms = [self._term(i, t) for i, t in enumerate(raw_terms)]
        self._check_env_use()
        self.problem()
        self._learn = self._read_learn(root.table("learn"))

    def _read_start(self, t: Table | None) -> tuple[Any, Any]:
        if t is None:
            return None, None
        t.only(("x0", "prefix"), "[start]")
        if "x0" in t.data and "prefix" in t.data:
            raise t.error("prefix", "give x0 or prefix, not both")
        n, k = self.robot.n, self.horizon.order
        if "prefix" in t.data:
            return None, number_array(t, "prefix", (k, n))
        if t.data.get("x0") == "home" or "x0" not in t.data:
            return None, None
        return number_array(t, "x0", (n,)), None

    def _term(self, i: int, raw: object) -> TermSpec:
        where = ("terms", i)
        if not isinstance(raw, Mapping):
            raise self.source.error(where, "each term is a table ([[terms]])")
        t = Table(raw, self.source, where)
        t.only(TERM_KEYS, "a term")
        cls = feature_class(t, "feature")
        args = t.table("args") or Table({}, self.source, (*where, "args"))
        feature = build_feature(self.robot, cls, args)
        kind = _choice(t, "kind", KINDS, "cost")
        if kind != "cost":
            for k in COST_ONLY:
                if k in raw:
                    raise t.error(k, f"only cost terms have {k} (this term is kind = {kind!r})")
        weight = t.get("weight", float, 1.0)
        if weight < 0:
            raise t.error("weight", f"must be ≥ 0, got {weight}")
        scale = t.get("scale", float, None)
        if scale is not None and scale <= 0:
            raise t.error("scale", f"must be > 0 (a typical magnitude), got {scale}")
        if feature.order > self.horizon.order:
            raise t.error(
                "feature",
                f"{cls.__name__} has order {feature.order} but [horizon] order = "
                f"{self.horizon.order}; set order = {feature.order}",
            )
        return TermSpec(
            i,
            t.get("name", str, None),
            feature,
            kind,
            read_times(t, "times", self.horizon),
            t.get("param", str, None),
            weight,
            scale,
            _choice(t, "scaling", SCALINGS, None) if "scaling" in raw else None,
            _basis_table(t, raw),
        )

    def _check_env_use(self) -> None:
        for spec in self.terms:
            for name, shape in spec.feature.env_spec().items():
                key = ("terms", spec.index, "args", _arg_holding(spec, name))
                if name not in self.env:
                    raise self.source.error(
                        key,
                        f"reads environment value {name!r}, which [env] does not declare"
                        f"{suggest(name, self.env)}; declare it: [env.{name}] with shape = "
                        f"{list(shape)} (and a default = ...)",
                    )
                if self.env[name].shape != shape:
                    raise self.source.error(
                        ("env", name, "shape"),
                        f"is {list(self.env[name].shape)} but terms[{spec.index}] reads "
                        f"{name!r} with shape {list(shape)}",
                    )

    def _read_learn(self, t: Table | None) -> dict[str, Any]:
        if t is None:
            return {}
        t.only(LEARN_KEYS, "[learn] (the fields of ikkt.LearnOptions)")
        opts: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in t.data.items()
        }
        try:
            LearnOptions(**opts).validate(self.problem())
        except IkktError as exc:
            field = next((k for k in opts if f".{k} " in str(exc)), None)
            raise t.error(field, str(exc)) from None
        return opts

    # ------------------------------------------------------------------ what it gives
    def problem(self) -> MotionProblem:
        """A new :class:`~ikkt.MotionProblem` of the task (its ``task`` attribute is this)."""
        h = self.horizon
        try:
            pb = MotionProblem(
                self.robot,
                h.T,
                h.tau,
                h.order,
                x0=self._x0,
                prefix=self._prefix,
                name=self.name,
                scaling=self.scaling,  # type: ignore[arg-type]
            )
        except IkktError as exc:
            given = self.data.get("start")
            keys = [k for k in ("prefix", "x0") if isinstance(given, Mapping) and k in given]
            raise self.source.error(("start", *keys[:1]), str(exc)) from None
        for s in self.terms:
            try:
                if s.kind == "cost":
                    pb.add_cost(
                        s.feature,
                        s.times,
                        s.param,
                        s.weight,
                        s.name,
                        scaling=s.scaling,  # type: ignore[arg-type]
                        scale=s.scale,
                        basis=s.basis,
                    )
                elif s.kind == "eq":
                    pb.add_eq(s.feature, s.times, s.name)
                else:
                    pb.add_ineq(s.feature, s.times, s.name)
            except IkktError as exc:
                key = ("terms", s.index, "name") if "term named" in str(exc) else ("terms", s.index)
                raise self.source.error(key, str(exc)) from None
        pb.task = self
        return pb

    def with_horizon(self, T: int, tau: float) -> Task:
        """This task on another horizon: ``T`` steps of ``tau`` seconds, the order and
        everything else unchanged, term times given in seconds or as a phase resolved anew
        (a demonstration of its own duration: ``ikkt import --duration keep``).

        Raises:
            TaskError: a term time the horizon does not hold (a step or a time in seconds
                beyond it); the message says which horizon.
        """
        if T == self.horizon.T and tau == self.horizon.tau:
            return self
        data = copy.deepcopy(self.data)
        data["horizon"] = {"T": int(T), "tau": float(tau), "order": self.horizon.order}
        try:
            return Task(data, base_dir=self.base_dir, source=self.source)
        except TaskError as exc:
            raise TaskError(
                f"on the horizon of T = {T} steps of {tau:.6g} s ({T * tau:.6g} s): {exc}"
            ) from None

    def environment(self, scene: Any = None) -> dict[str, NDArray[np.float64]]:
        """The environment values ``y``: the scene's, else the declared defaults.

        Args:
            scene: a :class:`~ikkt.task.Scene`, a mapping of values, or ``None`` (defaults).

        Raises:
            TaskError: an unknown or misshaped value, or one with neither a scene value nor a
                default (names the scene file, key and the fix).
        """
        from ._scenes import Scene

        named = "" if scene is None else "scene"  # none given: the defaults alone
        sc = scene if isinstance(scene, Scene) else Scene(named, dict(scene or {}), None, None)
        return sc.values_for(self)

    def learn_dict(self) -> dict[str, Any]:
        """The ``[learn]`` table as given (checked)."""
        return dict(self._learn)

    def learn_options(self, **overrides: Any) -> LearnOptions:
        """The ``[learn]`` options as :class:`~ikkt.LearnOptions` (``overrides`` win)."""
        opts = {**self._learn, **{k: v for k, v in overrides.items() if v is not None}}
        return LearnOptions(**opts)

    def to_dict(self, relative_to: str | Path | None = None) -> dict[str, Any]:
        """The tables, with the URDF and package paths relative to ``relative_to`` when it is
        given (else absolute)."""
        return rebase_paths(self.data, self.base_dir, relative_to)

    def dumps(self, relative_to: str | Path | None = None) -> str:
        """The task as TOML text."""
        return dumps(self.to_dict(relative_to), header=f"ikkt task file: {self.name}")

    def save(self, path: str | Path) -> Path:
        """Write the task as a TOML file (paths relative to its folder), atomically."""
        dest = check_output_path(path)
        return write_text_atomic(dest, self.dumps(dest.resolve().parent))

    def __repr__(self) -> str:
        return f"Task({self.name!r}, robot={self.robot.name!r}, terms={len(self.terms)})"


def _choice(t: Table, name: str, choices: tuple[str, ...], default: Any) -> Any:
    v = t.get(name, str, default)
    if v is not None and v not in choices:
        raise t.error(name, f"must be one of {', '.join(choices)}, got {v!r}{suggest(v, choices)}")
    return v


def _arg_holding(spec: TermSpec, name: str) -> str:
    for k, v in spec.feature.arguments.items():
        if v == name and isinstance(v, str):
            return k
    return "?"


def rebase_paths(
    data: Mapping[str, Any], base_dir: str | Path | None, relative_to: str | Path | None
) -> dict[str, Any]:
    """A copy of a task's tables whose URDF and package paths, relative to ``base_dir`` (default:
    the working directory), are made relative to ``relative_to`` (``None``: absolute)."""
    out = copy.deepcopy(dict(data))
    base = Path(base_dir or Path.cwd()).resolve()
    robot = out.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("urdf"), str):
        robot["urdf"] = _rebase(robot["urdf"], base, relative_to)
        dirs = robot.get("package_dirs")
        if isinstance(dirs, list):
            robot["package_dirs"] = [
                _rebase(d, base, relative_to) if isinstance(d, str) else d for d in dirs
            ]
    return out


def _rebase(path: str, base: Path, relative_to: str | Path | None) -> str:
    if is_package_uri(path):  # found by package, wherever the file is written
        return path
    absolute = (base / path).resolve()
    if relative_to is None:
        return str(absolute)
    return os.path.relpath(absolute, Path(relative_to).resolve())


def load_task(path: str | Path) -> Task:
    """Read and check a task file (TOML, or JSON with the same layout).

    Raises:
        TaskError: the file is missing, not valid TOML (with the line), or malformed (file,
            key path, line and the fix).
    """
    data, source = read_file(path, "task file")
    refuse_other_kinds(data, source, "task file")
    return Task(data, source=source)


def save_task(task: Task, path: str | Path) -> Path:
    """Write ``task`` as a TOML file (see :meth:`Task.save`)."""
    return task.save(path)


def same_feature_key(feature: Feature) -> str:
    """A key equal for features of the same type and arguments (the name aside)."""
    args = {k: v for k, v in feature_args(feature, "feature").items() if k != "name"}
    return json.dumps([type(feature).__name__, args], sort_keys=True)


def _env_tables(pb: MotionProblem, env: Mapping[str, Any] | None) -> dict[str, Any]:
    known = pb.task.env if pb.task is not None else {}
    out: dict[str, Any] = {}
    for name, shape in pb.env_spec().items():
        decl = known.get(name)
        out[name] = decl.to_dict() if decl is not None else {"shape": list(shape)}
    for name, v in (env or {}).items():
        out[name] = (
            dict(v)
            if isinstance(v, Mapping)
            else {"shape": list(np.shape(v)) or [1], "default": np.atleast_1d(v).tolist()}
        )
    return out


def problem_to_task(
    pb: MotionProblem,
    env: Mapping[str, Any] | None = None,
    learn: Mapping[str, Any] | None = None,
    name: str | None = None,
) -> Task:
    """The :class:`Task` of a problem: the same terms, times in steps.

    Args:
        pb: the problem.
        env: environment declarations to add: name → default value, or name → an
            ``[env.<name>]`` table (``shape``, ``default``, ``unit``, ``doc``).
        learn: ``[learn]`` options (default: those of the task ``pb`` was built from).
        name: the task's name (default: the problem's).

    Raises:
        TaskError: what a task file cannot express (a ``CustomFeature``, a robot built in code).
    """
    from ._robot import robot_table

    try:
        data: dict[str, Any] = {"name": name or pb.name, "scaling": pb.scaling}
        data["robot"] = robot_table(pb.robot)
        data["horizon"] = {"T": pb.T, "tau": pb.tau, "order": pb.order}
        if pb.order and np.any(pb.prefix != pb.prefix[-1]):
            data["start"] = {"prefix": pb.prefix.tolist()}
        else:
            data["start"] = {"x0": pb.x0.tolist()}
        data["env"] = _env_tables(pb, env)
        data["terms"] = [_term_table(pb, i) for i in range(len(pb.terms))]
    except ValueError as exc:
        raise TaskError(f"cannot write problem {pb.name!r} as a task: {exc}") from None
    learn_opts = dict(learn) if learn is not None else (pb.task.learn_dict() if pb.task else {})
    if learn_opts:
        data["learn"] = {k: list(v) if isinstance(v, tuple) else v for k, v in learn_opts.items()}
    if not data["env"]:
        del data["env"]
    return Task(data)


def _term_table(pb: MotionProblem, i: int) -> dict[str, Any]:
    term = pb.terms[i]
    d: dict[str, Any] = {"name": term.name, "feature": type(term.feature).__name__}
    d["kind"] = term.kind
    spec = term.times_spec
    if isinstance(spec, str) or (isinstance(spec, int) and not isinstance(spec, bool)):
        d["times"] = spec
    else:
        steps = [int(t) for t in term.times]
        contiguous = steps == list(range(steps[0], steps[-1] + 1))
        d["times"] = {"from": steps[0], "to": steps[-1]} if contiguous else steps
        if len(steps) == 1:
            d["times"] = steps[0]
    if term.kind == "cost":
        d["param"] = term.param
        d["weight"] = term.weight
        if term.scale_given:
            d["scale"] = term.scale
        elif (term.scale is None) != (pb.scaling == "none"):
            d["scaling"] = "none" if term.scale is None else "auto"
        if term.basis is not None:
            d["basis"] = term.basis.describe()
    d["args"] = feature_args(term.feature, f"terms[{i}]")
    return d


def _basis_table(t: Table, raw: Mapping[str, Any]) -> dict[str, Any] | None:
    """A term's ``basis`` table, checked by building the basis (:mod:`ikkt.timebasis`)."""
    if "basis" not in raw:
        return None
    spec = raw["basis"]
    try:
        basis_from_spec(dict(spec) if isinstance(spec, Mapping) else spec)
    except IkktError as exc:
        raise t.error("basis", str(exc)) from None
    return dict(spec)
