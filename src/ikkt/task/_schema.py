"""Reading the tables of a task file: keys, types, horizon, time selections, environment values.

Every check raises a :class:`~ikkt.errors.TaskError` that names the file, key path and line
(:class:`~ikkt.task._source.Source`) and says how to fix the value.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..checks import MAX_T
from ..errors import TaskError
from ._source import Key, Source, suggest

MISSING: Any = object()
TYPE_NAMES = {
    str: "a string",
    int: "an integer",
    float: "a number",
    bool: "true or false",
    list: "an array",
    dict: "a table",
}


def type_name(value: object) -> str:
    """How a TOML value's type is called in messages."""
    if isinstance(value, bool):
        return "true/false"
    for t, name in TYPE_NAMES.items():
        if isinstance(value, t):
            return name.split(" ", 1)[1]
    return type(value).__name__


def is_number(value: object) -> bool:
    """An int or float (not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


class Table:
    """A table of a task file with its key path, for checked reads.

    Args:
        data: the table's content.
        source: the file it came from.
        key: the table's key path in the file.
    """

    def __init__(self, data: Mapping[str, Any], source: Source, key: Key = ()) -> None:
        self.data = data
        self.source = source
        self.key = key

    def error(self, name: str | int | Key | None, message: str) -> TaskError:
        """An error at ``key.name`` (a name, a key path below the table, or the table)."""
        if name is None:
            return self.source.error(self.key, message)
        below = name if isinstance(name, tuple) else (name,)
        return self.source.error((*self.key, *below), message)

    def only(self, allowed: Iterable[str], what: str) -> None:
        """Refuse keys outside ``allowed`` (with a "did you mean")."""
        allowed = list(allowed)
        for k in self.data:
            if k not in allowed:
                raise self.error(
                    k, f"unknown key in {what}{suggest(k, allowed)} (keys: {', '.join(allowed)})"
                )

    def get(self, name: str, kind: type | tuple[type, ...], default: Any = MISSING) -> Any:
        """The value of ``name``, checked to be of ``kind`` (int accepted for float)."""
        if name not in self.data:
            if default is MISSING:
                want = _kind_name(kind)
                raise self.error(None, f"missing key {name!r} ({want})")
            return default
        v = self.data[name]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        ok = any(_is(v, k) for k in kinds)
        if not ok:
            raise self.error(name, f"must be {_kind_name(kind)}, got {type_name(v)} {v!r}")
        return float(v) if kinds == (float,) else v

    def table(self, name: str, required: bool = False) -> Table | None:
        """The sub-table ``name`` (``None`` when absent and not required)."""
        if name not in self.data:
            if required:
                raise self.error(None, f"missing table [{name}]")
            return None
        v = self.data[name]
        if not isinstance(v, Mapping):
            raise self.error(name, f"must be a table ([{name}] or {{...}}), got {type_name(v)}")
        return Table(v, self.source, (*self.key, name))


def _is(v: object, kind: type) -> bool:
    if kind is float:
        return is_number(v)
    if kind is int:
        return isinstance(v, int) and not isinstance(v, bool)
    return isinstance(v, kind)


def _kind_name(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(TYPE_NAMES.get(k, k.__name__) for k in kinds)


def number_array(table: Table, name: str, shape: tuple[int, ...] | None = None) -> NDArray[Any]:
    """The array ``table[name]`` of numbers, of ``shape`` when given (a number is ``(1,)``)."""
    raw = table.data[name]
    arr = _numeric(raw)
    if arr is None:
        raise table.error(name, f"must be a number or an array of numbers, got {raw!r}")
    if shape is not None:
        if arr.ndim == 0 and shape == (1,):
            arr = arr.reshape(1)
        if arr.shape != shape:
            raise table.error(name, f"must have shape {list(shape)}, got {list(arr.shape)}")
    return arr


def _numeric(raw: object) -> NDArray[Any] | None:
    if isinstance(raw, bool) or isinstance(raw, (str, Mapping)):
        return None
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        return None
    if not np.all(np.isfinite(arr)) or _has_bool(raw):
        return None
    return arr


def check_finite(data: object, source: Source, key: Key = ()) -> None:
    """Refuse NaN and ±inf anywhere in a task or scene file's tables (TOML reads ``nan`` and
    ``inf`` as numbers; no value of a task can be one), naming the key.

    Raises:
        TaskError: the first non-finite number, at its key path and line.
    """
    if isinstance(data, float) and not math.isfinite(data):
        raise source.error(key, f"must be a finite number, got {data}")
    if isinstance(data, np.ndarray) and data.dtype.kind in "fc" and not np.isfinite(data).all():
        raise source.error(key, "must hold finite numbers, got NaN or inf")
    if isinstance(data, Mapping):
        for k, v in data.items():
            check_finite(v, source, (*key, str(k)))
    elif isinstance(data, (list, tuple)):
        for i, v in enumerate(data):
            check_finite(v, source, (*key, i))


def _has_bool(raw: object) -> bool:
    if isinstance(raw, bool):
        return True
    if isinstance(raw, list):
        return any(_has_bool(e) for e in raw)
    return False


# ----------------------------------------------------------------------------- horizon
#: the shortest time step a task file may give [s] (a 1 MHz rate)
MIN_TAU = 1e-6


@dataclass(frozen=True)
class Horizon:
    """``T`` steps of ``tau`` seconds and the order ``k``."""

    T: int
    tau: float
    order: int


def read_horizon(table: Table) -> Horizon:
    """``[horizon]``: ``T`` and ``tau``, or two of ``T``, ``duration`` [s], ``rate`` [Hz].

    Every number is finite and > 0, ``T ≤`` :data:`MAX_T` and ``tau ≥`` :data:`MIN_TAU`.
    """
    table.only(("T", "tau", "duration", "rate", "order"), "[horizon]")
    T = table.get("T", int, None)
    tau = table.get("tau", float, None)
    duration = table.get("duration", float, None)
    rate = table.get("rate", float, None)
    order = table.get("order", int, 2)
    if order not in (0, 1, 2):
        raise table.error("order", f"must be 0, 1 or 2 (the highest feature order), got {order}")
    for name, v in (("tau", tau), ("duration", duration), ("rate", rate)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise table.error(name, f"must be a finite number > 0, got {v}")
    if T is not None and T < 1:
        raise table.error("T", f"must be ≥ 1, got {T}")
    if tau is not None and rate is not None:
        raise table.error("rate", "give tau or rate, not both (rate = 1/tau)")
    step = "rate" if rate is not None else "tau"
    if rate is not None:
        tau = 1.0 / rate
        if not math.isfinite(tau):
            raise table.error("rate", f"{rate:g} Hz gives no finite time step (1/rate); raise it")
    if T is not None and tau is not None:
        if duration is not None and not math.isclose(duration, T * tau, rel_tol=1e-9):
            raise table.error("duration", f"T·tau = {T * tau:g} s differs from {duration:g} s")
        return _horizon(table, ("T", step), T, tau, order)
    if duration is None or (T is None and tau is None):
        raise table.error(None, "give T and tau (or rate), or duration with T, tau or rate")
    if T is not None:
        return _horizon(table, ("T", "duration"), T, duration / T, order)
    assert tau is not None
    steps = duration / tau
    if steps > MAX_T:
        return _horizon(table, ("duration", step), math.ceil(steps), tau, order)
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        lo, hi = math.floor(steps) * tau, max(math.ceil(steps), 1) * tau
        use = f"{lo:g} or {hi:g}" if math.floor(steps) >= 1 else f"{hi:g} (one step)"
        raise table.error(
            "duration",
            f"{duration:g} s is {steps:.6g} steps of {tau:g} s, not a whole number; use "
            f"duration = {use}",
        )
    return _horizon(table, ("duration", step), int(round(steps)), tau, order)


def _horizon(table: Table, keys: tuple[str, str], T: int, tau: float, order: int) -> Horizon:
    """The horizon, once its step is a usable number and it is at most :data:`MAX_T` steps
    (``keys``: the keys that gave ``T`` and ``tau``, for the error)."""
    if T > MAX_T:
        where = "" if keys[0] == "T" else f" of {tau:g} s"
        raise table.error(
            keys[0],
            f"{T} time steps{where} are more than a task may have (T ≤ {MAX_T}); use a "
            "shorter duration or a lower rate",
        )
    if not (math.isfinite(tau) and tau >= MIN_TAU):
        raise table.error(
            keys[1], f"gives a time step tau = {tau:g} s; a task's step is ≥ {MIN_TAU:g} s"
        )
    return Horizon(T, tau, order)


# ----------------------------------------------------------------------------- times
TIME_FORMS = (
    '"all", "final", a step t (1..T, negative counts from the end), a list of steps, '
    "{ from = a, to = b } (steps), { seconds = s } or { seconds = [a, b] }, "
    "{ phase = f } or { phase = [a, b] } (fractions of the horizon)"
)


def read_times(table: Table, name: str, horizon: Horizon) -> str | int | list[int]:
    """A time selection (:data:`TIME_FORMS`) as accepted by ``MotionProblem.resolve_times``."""
    T, tau = horizon.T, horizon.tau
    raw = table.data.get(name, "all")
    if isinstance(raw, str):
        if raw in ("all", "final"):
            return raw
        hint = suggest(raw, ["all", "final"])
        raise table.error(name, f"unknown time selection {raw!r}{hint}; times are {TIME_FORMS}")
    if isinstance(raw, int) and not isinstance(raw, bool):
        _step(table, name, raw, T)
        return raw  # negative steps count from the end (MotionProblem.resolve_times)
    if isinstance(raw, list):
        if not raw:
            raise table.error(name, "an empty list selects no time step")
        for i, v in enumerate(raw):
            _step(table, (name, i), v, T)
        return list(raw)
    if isinstance(raw, Mapping):
        steps = _mapped_times(Table(raw, table.source, (*table.key, name)), T, tau)
        if not steps:
            raise table.error(name, f"selects no time step of 1..{T} (τ = {tau:g} s)")
        return steps
    raise table.error(name, f"must be {TIME_FORMS}; got {raw!r}")


def _step(table: Table, key: str | tuple[str, int], v: object, T: int) -> int:
    where = table.key + (key if isinstance(key, tuple) else (key,))
    if not isinstance(v, int) or isinstance(v, bool):
        raise table.source.error(where, f"time steps are integers, got {v!r}")
    if not (1 <= v <= T or -T <= v <= -1):
        raise table.source.error(
            where, f"time step {v} is outside 1..T = 1..{T} (or -{T}..-1 from the end)"
        )
    return v if v > 0 else v + T + 1


def _mapped_times(t: Table, T: int, tau: float) -> list[int]:
    keys = set(t.data)
    forms = [{"from", "to"}, {"from"}, {"to"}, {"seconds"}, {"phase"}]
    if keys not in forms:
        raise t.error(None, f"a time table is one of {TIME_FORMS}; got keys {sorted(keys)}")
    steps = np.arange(1, T + 1)
    if "seconds" in keys or "phase" in keys:
        name = "seconds" if "seconds" in keys else "phase"
        unit = tau if name == "seconds" else 1.0 / T
        limit = T * tau if name == "seconds" else 1.0
        v = t.data[name]
        if is_number(v):
            step = int(round(float(v) / unit))
            if not 1 <= step <= T:
                raise t.error(name, f"{v} lies outside the horizon (0, {limit:g}]")
            return [step]
        if not (isinstance(v, list) and len(v) == 2 and all(is_number(e) for e in v)):
            raise t.error(name, f"must be a number or [start, end], got {v!r}")
        a, b = float(v[0]), float(v[1])
        if not 0 <= a <= b <= limit * (1 + 1e-12):
            raise t.error(name, f"[start, end] must satisfy 0 ≤ start ≤ end ≤ {limit:g}, got {v}")
        x = steps * unit
        tol = 1e-9 * limit
        return [int(s) for s in steps[(x >= a - tol) & (x <= b + tol)]]
    start = _step(t, "from", t.data.get("from", 1), T)
    end = _step(t, "to", t.data.get("to", T), T)
    if end < start:
        raise t.error("to", f"ends (step {end}) before it starts (step {start})")
    return list(range(start, end + 1))


# ----------------------------------------------------------------------------- environment
@dataclass(frozen=True)
class EnvValue:
    """A declared environment value.

    Attributes:
        name: its name (what features read).
        shape: its shape.
        default: the value when a scene gives none (``None``: every scene must give it).
        unit: unit label for reports (free text, e.g. ``"m"``).
        doc: what it is.
    """

    name: str
    shape: tuple[int, ...]
    default: NDArray[np.float64] | None = None
    unit: str = ""
    doc: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The ``[env.<name>]`` table."""
        d: dict[str, Any] = {"shape": list(self.shape)}
        if self.default is not None:
            d["default"] = self.default.tolist()
        if self.unit:
            d["unit"] = self.unit
        if self.doc:
            d["doc"] = self.doc
        return d


def read_env(table: Table) -> dict[str, EnvValue]:
    """``[env]``: ``[env.<name>]`` tables (``shape``, ``default``, ``unit``, ``doc``) or values."""
    out: dict[str, EnvValue] = {}
    for name, raw in table.data.items():
        if name in ("x0", "prefix"):
            raise table.error(name, "x0 and prefix name a scene's start; call the value otherwise")
        if not isinstance(raw, Mapping):  # shorthand: name = default
            arr = number_array(table, name)
            out[name] = EnvValue(name, arr.shape or (1,), arr.reshape(arr.shape or (1,)))
            continue
        t = Table(raw, table.source, (*table.key, name))
        t.only(("shape", "default", "unit", "doc"), f"[env.{name}]")
        shape = _shape(t) if "shape" in raw else None
        default = None
        if "default" in raw:
            default = number_array(t, "default", shape)
            shape = shape or (default.shape or (1,))
            default = default.reshape(shape)
        if shape is None:
            raise t.error(None, "give shape (e.g. shape = [3]) or a default value")
        out[name] = EnvValue(name, shape, default, t.get("unit", str, ""), t.get("doc", str, ""))
    return out


def _shape(t: Table) -> tuple[int, ...]:
    raw = t.data["shape"]
    items = [raw] if isinstance(raw, int) and not isinstance(raw, bool) else raw
    if (
        not isinstance(items, list)
        or not items
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in items)
    ):
        raise t.error("shape", f"must be a positive integer or a list of them, got {raw!r}")
    return tuple(items)
