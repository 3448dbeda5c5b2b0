"""Which scene ``ikkt show`` draws for each file, and the scenes of task files.

For each motion file the first that applies (:func:`scene_hooks`):

1. ``--task``: a bundled experiment's name (box-slide, drawer, reach), a task file (TOML or
   JSON, docs/tasks.md) or a model file (``ikkt learn``'s, which holds its task); it applies
   to every file.
2. The task the file holds: ``ikkt plan`` and ``ikkt import`` write it into the ``.npz``
   (``metadata["task"]``).
3. The bundled experiment the file says it comes from (``"experiment"`` of
   ``ikkt reach --json``).
4. Environment names that only a bundled experiment uses (box-slide, drawer).

A task's scene is :func:`~ikkt.viewer.shapes_from_problem` of its problem on the file's
environment values, whatever their names; a file without values gets the task's defaults.
Files with none of these get no scene shapes, and ``ikkt show`` says so once.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ikkt.errors import IkktError, InvalidInputError
from ikkt.files import read_text
from ikkt.learning.model_io import MODEL_FORMAT
from ikkt.task import Task, load_task

from .experiments import SceneHook, hook, task_names
from .files import Motion
from .shapes import shapes_from_problem

log = logging.getLogger(__name__)


def task_hook(task: Task, name: str) -> SceneHook:
    """The scene of a task: :func:`shapes_from_problem` of its problem, its declared defaults
    for files without environment values, and its robot.

    Args:
        task: the task.
        name: what the scene is of (in messages), e.g. ``"task 'place' (place.toml)"``.
    """
    problem = task.problem()
    defaults = {k: v.default for k, v in task.env.items() if v.default is not None}

    def static(y: Mapping[str, Any]) -> list[dict[str, Any]]:
        return [dict(s) for s in shapes_from_problem(problem, y)]

    def default_env() -> dict[str, Any]:
        return {k: np.array(v, dtype=np.float64) for k, v in defaults.items()}

    return SceneHook(name, (), task.robot, static, default_env=default_env, by_names=False)


def read_task(path: str | Path) -> Task:
    """The task of a task file (TOML or JSON) or of a model file (the task it holds).

    Raises:
        TaskError: a malformed task file (file, line, key and the fix).
        InvalidInputError: a model file without a task, or an unreadable one.
    """
    p = Path(path)
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(read_text(p))
        except (OSError, ValueError):
            data = None  # load_task says what is wrong with it
        if isinstance(data, Mapping) and data.get("format") == MODEL_FORMAT:
            from ikkt import LearnedModel

            return LearnedModel.load(p).get_task()
    return load_task(p)


def given_hook(text: str) -> SceneHook:
    """``--task TEXT``: a bundled experiment's name, or a task or model file.

    Raises:
        InvalidInputError: neither a bundled experiment nor an existing file (or the file's
            error, see :func:`read_task`).
    """
    if text in task_names():
        h = hook(text)
        assert h is not None
        return h
    p = Path(text)
    if not p.is_file():
        raise InvalidInputError(
            f"unknown task {text!r}: no such task file, and not a bundled experiment "
            f"({', '.join(task_names())}); give a task file (TOML, docs/tasks.md) or a model file"
        )
    task = read_task(p)
    return task_hook(task, f"task {task.name!r} ({p})")


def file_hook(m: Motion) -> SceneHook | None:
    """The scene that a file names: the task it holds, the experiment it comes from, or
    environment names that only a bundled experiment uses; ``None`` when it names none (or
    its task no longer loads, which is logged)."""
    if m.task is not None:
        try:
            task = Task(m.task, base_dir=Path(m.path).resolve().parent)
        except IkktError as exc:
            log.warning("%s: the task it holds does not load (%s)", m.path, exc)
            return None
        return task_hook(task, f"task {task.name!r} ({m.path})")
    if m.experiment in task_names():
        return hook(m.experiment)
    return hook(None, m.y)


def scene_hooks(task: str | None, motions: Sequence[Motion]) -> list[SceneHook | None]:
    """The scene of each motion: ``--task`` (``task``) for all, else each file's own
    (:func:`file_hook`). Files left without one are named once in a warning: those with
    environment values, or every file when none has a scene."""
    if task is not None:
        return [given_hook(task)] * len(motions)
    hooks = [file_hook(m) for m in motions]
    none_known = all(h is None for h in hooks)
    lost = [
        m.path for m, h in zip(motions, hooks, strict=True) if h is None and (m.y or none_known)
    ]
    if lost:
        log.warning(
            "scene shapes not drawn for %s: no task is known for %s; pass --task TASK.toml "
            "(a task file or model file, or one of %s)",
            ", ".join(lost),
            "it" if len(lost) == 1 else "them",
            ", ".join(task_names()),
        )
    return hooks
