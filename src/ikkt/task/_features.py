"""Features in task files: ``feature = "FramePosition"`` with ``args`` as the constructor's.

Every concrete feature class of :mod:`ikkt.features` is available by its class name; its
``args`` are the constructor's keyword arguments after the robot (the required ones by name
too: ``args = { frame = "tool0", target = "goal" }``). Arguments are checked before the
constructor runs (unknown names, missing ones, TOML types against the annotations, frames and
joints against the robot), so an error names ``terms[i].args.<name>``; the constructor's own
errors are wrapped with the key path of the term's ``args``.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

import numpy as np

from .. import features as _features_pkg
from ..errors import IkktError
from ..features import CustomFeature, Feature, Sphere
from ..robot import Robot
from ._schema import Table, is_number, type_name
from ._source import Key, suggest

FRAME_ARGS = ("frame", "frame_a", "frame_b", "other")
KIND_NAMES = {
    "array": "an array",
    "bool": "true or false",
    "int": "an integer",
    "number": "a number",
    "str": "a string",
}
CUSTOM_REFUSAL = (
    "CustomFeature runs your Python function, which a task file cannot hold; build this "
    "problem in Python (ikkt.MotionProblem), or express the feature with the library's features"
)


@cache
def feature_classes() -> dict[str, type[Feature]]:
    """Concrete feature classes by name (``CustomFeature`` included, to refuse it by name)."""
    out: dict[str, type[Feature]] = {}
    for name in _features_pkg.__all__:
        cls = getattr(_features_pkg, name)
        if isinstance(cls, type) and issubclass(cls, Feature) and cls is not Feature:
            if not inspect.isabstract(cls):
                out[name] = cls
    return out


def parameters(cls: type[Feature]) -> dict[str, inspect.Parameter]:
    """The constructor's parameters after ``self`` and ``robot``."""
    sig = inspect.signature(cls.__init__)
    return {k: p for k, p in sig.parameters.items() if k not in ("self", "robot")}


def feature_class(table: Table, name: str) -> type[Feature]:
    """The class called ``table[name]``, or a named error."""
    kind = table.get(name, str)
    classes = feature_classes()
    if kind == "CustomFeature":
        raise table.error(name, CUSTOM_REFUSAL)
    if kind not in classes:
        known = [k for k in classes if k != "CustomFeature"]
        raise table.error(
            name, f"unknown feature {kind!r}{suggest(kind, known)} (features: {', '.join(known)})"
        )
    return classes[kind]


def build_feature(robot: Robot, cls: type[Feature], args: Table) -> Feature:
    """``cls(robot, **args)`` after checking the arguments; errors name ``args.<name>``."""
    params = parameters(cls)
    for k in args.data:
        if k not in params:
            raise args.error(
                k,
                f"{cls.__name__} has no argument {k!r}{suggest(k, params)} "
                f"(arguments: {', '.join(params)})",
            )
    required = [k for k, p in params.items() if p.default is inspect.Parameter.empty]
    missing = [k for k in required if k not in args.data]
    if missing:
        raise args.error(None, f"{cls.__name__} needs argument(s) {missing} in args")
    values = {k: _check_arg(robot, args, k, params[k]) for k in args.data}
    try:
        return cls(robot, **values)  # type: ignore[call-arg]
    except IkktError as exc:
        named = [k for k in args.data if re.search(rf"\b{re.escape(k)}\b", str(exc))]
        raise args.error(named[0] if len(named) == 1 else None, str(exc)) from None


def _allowed(annotation: object) -> set[str]:
    """TOML kinds an annotation admits: ``str``, ``int``, ``number``, ``bool``, ``array``..."""
    text = str(annotation)
    kinds: set[str] = set()
    for part in (p.strip() for p in text.split("|")):
        if part == "str":
            kinds.add("str")
        elif part == "bool":
            kinds.add("bool")
        elif part == "int":
            kinds.add("int")
        elif part == "float":
            kinds.add("number")
        elif part.startswith(("ArrayLike", "Sequence", "SphereSpec")):
            kinds |= {"array", "number"} if part == "ArrayLike" else {"array"}
        elif part != "None":
            kinds.add("any")
    return kinds


def _kind_ok(v: object, kinds: set[str]) -> bool:
    if "any" in kinds:
        return True
    if isinstance(v, bool):
        return "bool" in kinds
    if isinstance(v, str):
        return "str" in kinds
    if isinstance(v, int):
        return bool(kinds & {"int", "number"})
    if isinstance(v, float):
        return "number" in kinds
    return isinstance(v, list) and "array" in kinds


def _check_arg(robot: Robot, args: Table, k: str, param: inspect.Parameter) -> Any:
    v = args.data[k]
    kinds = _allowed(param.annotation)
    if not _kind_ok(v, kinds):
        want = " or ".join(KIND_NAMES[w] for w in sorted(kinds - {"any"}))
        what = " (a frame name)" if k in FRAME_ARGS else ""
        raise args.error(k, f"must be {want}{what}, got {type_name(v)} {v!r}")
    if k in FRAME_ARGS and isinstance(v, str):
        _frame(robot, args, (k,), v)
    elif k == "joints":
        for i, j in enumerate([v] if isinstance(v, str) else v):
            _joint(robot, args, (k, i) if isinstance(v, list) else (k,), j)
    elif k == "spheres" and isinstance(v, list):
        v = [v] if v and isinstance(v[0], str) else v  # one sphere: ["tool0", 0.05]
        for i, sph in enumerate(v):
            if isinstance(sph, list) and sph and isinstance(sph[0], str):
                _frame(robot, args, (k, i, 0), sph[0])
    return v


def _frame(robot: Robot, args: Table, key: Key, frame: str) -> None:
    try:
        robot.frame_id(frame)
    except IkktError:
        raise args.source.error(
            args.key + key,
            f"robot {robot.name!r} has no frame {frame!r}{suggest(frame, robot.frame_names)} "
            "(`ikkt robots --urdf FILE` lists the frames)",
        ) from None


def _joint(robot: Robot, args: Table, key: Key, joint: object) -> None:
    if not isinstance(joint, str) or joint not in robot.joint_names:
        raise args.source.error(
            args.key + key,
            f"{joint!r} is not a moving joint of {robot.name!r}"
            f"{suggest(str(joint), robot.joint_names)} (joints: {', '.join(robot.joint_names)})",
        )


# ----------------------------------------------------------------------------- export
def feature_args(feature: Feature, where: str) -> dict[str, Any]:
    """The recorded constructor arguments of ``feature`` as TOML values (``None`` left out).

    Raises:
        ValueError: a ``CustomFeature``, or an argument TOML cannot hold (message starts with
            ``where``).
    """
    if isinstance(feature, CustomFeature):
        raise ValueError(f"{where}: {CUSTOM_REFUSAL}")
    params = parameters(type(feature))
    out: dict[str, Any] = {}
    for k, v in feature.arguments.items():
        default = params[k].default
        if v is None:
            if default is not None:
                raise ValueError(f"{where}: argument {k} = None differs from its default")
            continue
        if isinstance(v, (str, bool, int, float)) and type(v) is type(default) and v == default:
            continue  # the constructor's default: left out
        if k == "spheres" and hasattr(feature, "spheres"):
            v = list(feature.spheres)  # the parsed list: one sphere is written as a list of one
        out[k] = _toml_value(v, f"{where}.args.{k}")
    return out


def _toml_value(v: Any, where: str) -> Any:
    if isinstance(v, Sphere):
        return [v.frame, v.radius] + ([] if v.offset is None else [v.offset.tolist()])
    if isinstance(v, (bool, str)):
        return v
    if is_number(v) or isinstance(v, np.generic):
        x = v.item() if isinstance(v, np.generic) else v
        if isinstance(x, float) and not np.isfinite(x):
            raise ValueError(f"{where}: {x} cannot be written to a task file")
        return x
    if isinstance(v, np.ndarray):
        return _toml_value(v.tolist(), where)
    if isinstance(v, Mapping):
        return {str(k): _toml_value(e, f"{where}.{k}") for k, e in v.items()}
    if isinstance(v, Sequence):
        return [_toml_value(e, f"{where}[{i}]") for i, e in enumerate(v)]
    raise ValueError(f"{where}: a {type(v).__name__} cannot be written to a task file")
