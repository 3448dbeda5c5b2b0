"""Scene files: the environment values (and optionally the start) of one or more scenes.

A scene file is TOML (or JSON). Its top-level keys are environment values (``target = [0.5,
0.1, 0.2]``), or it holds several scenes as ``[scenes.<name>]`` tables. A scene may give its
start: ``x0 = [...]`` or ``prefix = [[...], ...]`` (so no environment value is called ``x0`` or
``prefix``). Values a scene leaves out take the task's declared defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import IkktError, TaskError
from ._schema import Table, check_finite, number_array
from ._source import Source, read_file, suggest
from ._toml import dumps

if TYPE_CHECKING:
    from ._task import Task

Array = NDArray[np.float64]


@dataclass
class Scene:
    """One scene: environment values by name and an optional start.

    Attributes:
        name: the scene's name (``[scenes.<name>]``, or the file's stem).
        values: environment values as written.
        start: ``{"x0": [...]}`` or ``{"prefix": [[...]]}``, or ``None`` (the task's start).
            In the file these are the scene's keys ``x0`` and ``prefix``.
        source: where it was read, for error locations.
    """

    name: str
    values: dict[str, Any]
    start: dict[str, Any] | None = None
    source: Source | None = None

    def values_for(self, task: Task) -> dict[str, Array]:
        """The environment ``y`` for ``task``: this scene's values, else the defaults.

        Raises:
            TaskError: a value the task does not declare, a wrong shape, or a value with
                neither a scene value nor a default.
        """
        src = self.source or Source()
        t = Table(self.values, src)
        for k in self.values:
            if k not in task.env:
                raise t.error(
                    k,
                    f"scene {self.name!r}: task {task.name!r} has no environment value {k!r}"
                    f"{suggest(k, task.env)} (values: {', '.join(task.env) or 'none'})",
                )
        out: dict[str, Array] = {}
        for name, decl in task.env.items():
            if name in self.values:
                out[name] = number_array(t, name, decl.shape).astype(float)
            elif decl.default is not None:
                out[name] = decl.default.copy()
            else:
                raise src.error((), self._missing(name, decl.shape, decl.unit))
        return out

    def _missing(self, name: str, shape: tuple[int, ...], unit: str) -> str:
        """Why the value ``name`` is missing, and both fixes; a scene named ``""`` is none
        given (the task's defaults alone)."""
        what = f"(shape {list(shape)}{f', {unit}' if unit else ''})"
        if not self.name:
            return (
                f"no scene was given, and [env.{name}] {what} has no default; give a scene "
                f"with {name} = [...] (a scene file: ikkt plan/simulate/import --env SCENES), "
                f"or default = [...] to [env.{name}]"
            )
        return (
            f"scene {self.name!r} gives no value for {name!r} {what} and [env.{name}] has no "
            f"default; add {name} = [...] to the scene, or default = [...] to [env.{name}]"
        )

    def start_for(self, task: Task) -> tuple[Array | None, Array | None]:
        """``(x0, prefix)`` of this scene (``None``s: the task's start)."""
        if self.start is None:
            return None, None
        t = Table(self.start, self.source or Source())
        if "x0" in self.start and "prefix" in self.start:
            raise t.error("prefix", f"scene {self.name!r}: give x0 or prefix, not both")
        n, k = task.robot.n, task.horizon.order
        key = "prefix" if "prefix" in self.start else "x0" if "x0" in self.start else None
        if key is None:
            return None, None
        value = number_array(t, key, (k, n) if key == "prefix" else (n,)).astype(float)
        for i, row in enumerate(value if key == "prefix" else [value]):
            try:
                task.robot.check_limits(row, f"{key}[{i}]" if key == "prefix" else key)
            except IkktError as exc:
                raise t.error(key, f"scene {self.name!r}: {exc}") from None
        return (None, value) if key == "prefix" else (value, None)

    def to_dict(self) -> dict[str, Any]:
        """The scene's table."""
        d = {k: np.asarray(v).tolist() for k, v in self.values.items()}
        d.update({k: np.asarray(v).tolist() for k, v in (self.start or {}).items()})
        return d


#: scene keys that give the start, not environment values
START_KEYS = ("x0", "prefix")


def _scene(name: str, raw: Mapping[str, Any], source: Source) -> Scene:
    values = {k: v for k, v in raw.items() if k not in START_KEYS}
    start = {k: v for k, v in raw.items() if k in START_KEYS}
    return Scene(name, values, start or None, source)


def load_scenes(path: str | Path) -> list[Scene]:
    """The scenes of a scene file (one scene, or ``[scenes.<name>]`` tables).

    Raises:
        TaskError: a missing or invalid file, or ``scenes`` that is not a table of tables.
    """
    data, source = read_file(path, "scene file")
    check_finite(data, source)
    if not data:
        raise TaskError(
            f"{path}: the scene file is empty; give the scene's values (name = value) or "
            "[scenes.<name>] tables (docs/tasks.md)"
        )
    _refuse_table_arrays(data, source)
    if "scenes" not in data:
        return [_scene(Path(path).stem, data, source)]
    scenes = data["scenes"]
    extra = [k for k in data if k != "scenes"]
    if extra:
        raise source.error(
            (extra[0],), "a file with [scenes.<name>] tables holds nothing else; move it into them"
        )
    if not isinstance(scenes, Mapping) or not scenes:
        raise source.error(("scenes",), "must hold [scenes.<name>] tables")
    out = []
    for name, raw in scenes.items():
        if not isinstance(raw, Mapping):
            raise source.error(("scenes", name), "must be a table: [scenes.<name>]")
        out.append(_scene(name, raw, source.at(("scenes", name))))
    return out


def _refuse_table_arrays(data: Mapping[str, Any], source: Source) -> None:
    """An array of tables (``[[scene]]``, ``[[scenes]]``) is no scene value: several scenes
    are named tables, and the error says how to write them."""
    for key, value in data.items():
        if isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            names = [str(v.get("name", f"scene_{i + 1}")) for i, v in enumerate(value)]
            raise source.error(
                (key,),
                f"an array of tables ([[{key}]]) is not a scene file's form; several scenes "
                f"are named tables, [scenes.<name>], e.g. [scenes.{names[0]}] (the name is "
                "the recording's file stem, docs/tasks.md)",
            )


#: how a recording's scene is named, unless the caller says otherwise (:func:`scene_for`)
FILE_STEM = "the recording's file stem"


def scene_for(scenes: list[Scene], name: str, what: str, like: str | None = None) -> Scene:
    """The scene called ``name``, or the only scene; a named error otherwise (saying to name
    the scene ``like``)."""
    if len(scenes) == 1:
        return scenes[0]
    for s in scenes:
        if s.name == name:
            return s
    names = [s.name for s in scenes]
    raise TaskError(
        f"{what}: no scene named {name!r}{suggest(name, names)} (scenes: {', '.join(names)}); "
        f"name the scene like {like or FILE_STEM}"
    )


def dump_scenes(scenes: list[Scene]) -> str:
    """Scenes as TOML text (``[scenes.<name>]`` tables)."""
    return dumps({"scenes": {s.name: s.to_dict() for s in scenes}})
