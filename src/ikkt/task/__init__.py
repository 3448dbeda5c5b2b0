"""Task files: a robot, a horizon, environment values and terms, as TOML (docs/tasks.md).

A task file holds what a :class:`~ikkt.MotionProblem` is made of, so the command line (and a
model file alone) can build, learn and re-plan it::

    from ikkt.task import load_task, load_scenes

    task = load_task("wipe.toml")             # checked: errors name file, line and key
    problem = task.problem()                  # a MotionProblem
    y = task.environment(load_scenes("scene.toml")[0])   # scene values, else defaults
    problem.to_task().save("copy.toml")       # and back

The layout (``[robot]``, ``[horizon]``, ``[start]``, ``[env.<name>]``, ``[[terms]]``,
``[learn]``) and every rule are in docs/tasks.md. Every feature of :mod:`ikkt.features` is
available by its class name except ``CustomFeature`` (Python code).
"""

from ..checks import MAX_T
from ..errors import TaskError
from ._features import feature_classes
from ._report import describe_task, task_warnings
from ._robot import base_table
from ._scenes import Scene, dump_scenes, load_scenes, scene_for
from ._schema import MIN_TAU, TIME_FORMS, EnvValue, Horizon
from ._source import format_key, key_lines
from ._task import (
    FORMAT,
    VERSION,
    Task,
    TermSpec,
    load_task,
    problem_to_task,
    rebase_paths,
    save_task,
)
from ._toml import dumps as to_toml

__all__ = [
    "FORMAT",
    "MAX_T",
    "MIN_TAU",
    "TIME_FORMS",
    "VERSION",
    "EnvValue",
    "Horizon",
    "Scene",
    "Task",
    "TaskError",
    "TermSpec",
    "base_table",
    "describe_task",
    "dump_scenes",
    "feature_classes",
    "format_key",
    "key_lines",
    "load_scenes",
    "load_task",
    "problem_to_task",
    "rebase_paths",
    "save_task",
    "scene_for",
    "task_warnings",
    "to_toml",
]
