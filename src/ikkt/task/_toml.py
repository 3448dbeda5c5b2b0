"""A small TOML writer for task and scene files (tables, arrays of tables, inline values).

Task files hold strings, numbers, booleans, (nested) arrays and tables only, so a writer of
~80 lines covers them and saves a dependency. ``tomllib.loads(dumps(d)) == d`` for every such
``d`` (tested). Values that TOML cannot hold (``None``, NaN, inf) raise ``ValueError``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from ._source import Key, format_key


def dumps(data: Mapping[str, Any], header: str = "") -> str:
    """``data`` as TOML text; ``header`` lines are written first as ``#`` comments."""
    lines = [f"# {h}".rstrip() for h in header.splitlines()] if header else []
    _table(lines, data, ())
    return "\n".join(lines).strip("\n") + "\n"


def _is_table_array(value: object) -> bool:
    return (
        isinstance(value, Sequence)
        and not isinstance(value, str)
        and len(value) > 0
        and all(isinstance(v, Mapping) for v in value)
    )


#: sub-tables of array-of-tables entries are written inline when this short
INLINE_WIDTH = 88


def _inline_ok(k: str, v: Any, path: Key, item: bool) -> bool:
    if not (item and isinstance(v, Mapping)):
        return False
    if any(isinstance(e, Mapping) or _is_table_array(e) for e in v.values()):
        return False
    return len(f"{_key(k)} = {value(v, (*path, k))}") <= INLINE_WIDTH


def _table(lines: list[str], data: Mapping[str, Any], path: Key, item: bool = False) -> None:
    simple = {
        k: v
        for k, v in data.items()
        if (not isinstance(v, Mapping) and not _is_table_array(v)) or _inline_ok(k, v, path, item)
    }
    for k, v in simple.items():
        lines.append(f"{_key(k)} = {value(v, (*path, k))}")
    for k, v in data.items():
        if k in simple:
            continue
        sub = (*path, k)
        if isinstance(v, Mapping):
            scalars = any(not isinstance(e, Mapping) for e in v.values())
            if scalars or not v:
                lines += ["", f"[{_dotted(sub)}]"]
            _table(lines, v, sub)
        else:
            for entry in v:
                lines += ["", f"[[{_dotted(sub)}]]"]
                _table(lines, entry, sub, item=True)


def _key(k: object) -> str:
    s = str(k)
    return s if s and all(c.isalnum() or c in "_-" for c in s) and s.isascii() else json.dumps(s)


def _dotted(path: Key) -> str:
    return ".".join(_key(p) for p in path)


def value(v: Any, where: Key = ()) -> str:
    """One TOML value (arrays and tables inline)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{format_key(where)}: TOML cannot hold {v}")
        text = repr(v)
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, Mapping):
        inner = ", ".join(f"{_key(k)} = {value(e, (*where, k))}" for k, e in v.items())
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(v, Sequence):
        return "[" + ", ".join(value(e, (*where, i)) for i, e in enumerate(v)) + "]"
    if hasattr(v, "tolist"):  # numpy arrays and scalars
        return value(v.tolist(), where)
    raise ValueError(f"{format_key(where)}: TOML cannot hold {type(v).__name__} {v!r}")
