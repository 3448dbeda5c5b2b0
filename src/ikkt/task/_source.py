"""Task and scene files as text: parsing (TOML or JSON), key paths and their line numbers.

Errors about a file name the file, the key path (``terms[3].args.frame``, 0-based indices) and,
where the text shows it, the line: ``wipe.toml:31: terms[3].args.frame: ...``.
"""

from __future__ import annotations

import difflib
import json
import re
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..demos.io import FORMAT as DEMONSTRATION_FORMAT
from ..errors import TaskError
from ..files import read_text
from ..learning.model_io import MODEL_FORMAT

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

Key = tuple[str | int, ...]

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")
_KEY_PART = r"""(?:[A-Za-z0-9_-]+|"[^"]*"|'[^']*')"""
_DOTTED = rf"{_KEY_PART}(?:\s*\.\s*{_KEY_PART})*"
_AOT = re.compile(rf"^\s*\[\[\s*({_DOTTED})\s*\]\]\s*(?:#.*)?$")
_TABLE = re.compile(rf"^\s*\[\s*({_DOTTED})\s*\]\s*(?:#.*)?$")
_KEYVAL = re.compile(rf"^\s*({_DOTTED})\s*=\s*(.*)$")
_INLINE_KEY = re.compile(r"(?:^|[{,])\s*([A-Za-z0-9_-]+)\s*=")
_STRING = re.compile(r"""("(?:[^"\\]|\\.)*"|'[^']*')""")
_TOML_LINE = re.compile(r"at line (\d+)")


def format_key(key: Key) -> str:
    """``("terms", 3, "args", "frame")`` → ``"terms[3].args.frame"``."""
    out = ""
    for part in key:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            text = part if _BARE.match(part) else json.dumps(part)
            out += f".{text}" if out else text
    return out


def suggest(word: str, choices: Iterable[str]) -> str:
    """``" (did you mean X?)"`` for a close match among ``choices``, else ``""``."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=3, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


class Source:
    """Where a file's content came from, to locate keys in error messages.

    Args:
        path: the file (``None`` for content built in code).
        text: its text (line numbers come from it; ``None``: no line numbers).
        prefix: key path of this content inside the file (a scene inside ``scenes``).
    """

    def __init__(self, path: Path | None = None, text: str | None = None, prefix: Key = ()):
        self.path = path
        self.prefix = prefix
        self._lines = key_lines(text) if text else {}

    def at(self, prefix: Key) -> Source:
        """The same file, for content found at ``prefix``."""
        src = Source(self.path, None, self.prefix + prefix)
        src._lines = self._lines
        return src

    def line(self, key: Key) -> int | None:
        """The line of ``key`` (or of its closest enclosing key), if known."""
        full = self.prefix + key
        for i in range(len(full), 0, -1):
            if full[:i] in self._lines:
                return self._lines[full[:i]]
        return None

    def error(self, key: Key, message: str) -> TaskError:
        """A :class:`TaskError` ``file:line: key: message``."""
        return self._error(key, message)

    def _error(self, key: Key, message: str) -> TaskError:
        full = self.prefix + key
        line = self.line(key)
        where = [] if self.path is None else [str(self.path) + (f":{line}" if line else "")]
        if full:
            where.append(format_key(full))
        text = ": ".join([*where, message])
        return TaskError(
            text,
            path=None if self.path is None else str(self.path),
            key=format_key(full) if full else None,
            line=line,
        )


def read_file(path: str | Path, what: str) -> tuple[dict[str, Any], Source]:
    """Parse a TOML (or ``.json``) file into a dict and its :class:`Source`.

    Raises:
        TaskError: missing or unreadable file, invalid syntax (with the line), not a table.
    """
    p = Path(path)
    if not p.is_file():
        hint = " (it is a folder)" if p.is_dir() else ""
        raise TaskError(f"{what} {str(p)!r} does not exist{hint}", path=str(p))
    try:
        text = read_text(p)  # a BOM (Windows editors write one) is not a TOML statement
    except UnicodeDecodeError as exc:
        binary = _binary_kind(p)
        raise TaskError(
            f"{str(p)!r} is not a {what} (TOML text): it is {binary} ({exc.reason} at byte "
            f"{exc.start})",
            path=str(p),
        ) from exc
    except OSError as exc:
        raise TaskError(f"cannot read {what} {str(p)!r}: {exc}", path=str(p)) from exc
    if p.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TaskError(
                f"{p}:{exc.lineno}: invalid JSON: {exc.msg}", path=str(p), line=exc.lineno
            ) from None
        if not isinstance(data, dict):
            raise TaskError(f"{p}: a {what} must be a JSON object", path=str(p))
        return data, Source(p)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_LINE.search(str(exc))
        line = int(m.group(1)) if m else None
        where = f"{p}:{line}" if line else str(p)
        raise TaskError(
            f"{where}: invalid TOML: {exc}; a TOML file holds `key = value` lines (strings in "
            'quotes: frame = "tool0") under [table] headers',
            path=str(p),
            line=line,
        ) from None
    return data, Source(p, text)


def _binary_kind(path: Path) -> str:
    """What a file that is not UTF-8 text looks like, in words."""
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(b"PK"):
        return "a zip archive (an .npz demonstration or plan?)"
    if head.startswith(b"#ROSBAG") or head.startswith(b"\x89MCAP"):
        return "a recording (a ROS bag or MCAP file)"
    return "a binary file"


#: the ``format`` of an ``ikkt evaluate --plans`` file: ``ikkt.experiments.evaluation_figures``'s
#: ``FORMAT``, which the core may not import (tests/test_bad_input.py checks they are the same)
EVALUATION_FORMAT = "ikkt-evaluation"

#: the ``format`` of the other JSON files ikkt writes, and what they are
OTHER_FORMATS = {
    MODEL_FORMAT: "a model file (ikkt learn -o; ikkt plan and ikkt inspect read it)",
    EVALUATION_FORMAT: "an ikkt evaluate --plans file (ikkt plot and ikkt inspect read it)",
    DEMONSTRATION_FORMAT: "a demonstration's header",
}


def refuse_other_kinds(data: dict[str, Any], source: Source, what: str) -> None:
    """A :class:`TaskError` for a file ikkt writes for something else (a model, an
    evaluation) or a scene file given as a task file, which would fail on its first key with
    "unknown key in a task file"."""
    p = source.path
    fmt = data.get("format")
    if isinstance(fmt, str) and fmt in OTHER_FORMATS:
        raise TaskError(
            f"{p} is {OTHER_FORMATS[fmt]}, not a {what}; give the task file (TOML)", path=str(p)
        )
    if "robot" in data or "terms" in data:
        return
    values = [v for k, v in data.items() if k != "scenes"]
    if "scenes" in data or (values and all(_scene_value(v) for v in values)):
        holds = "[scenes.*] tables" if "scenes" in data else "environment values only"
        raise TaskError(
            f"{p} looks like a scene file ({holds}), not a {what} ([robot], [horizon] and "
            "[[terms]]); a scene file is given with --env",
            path=str(p),
        )


def _scene_value(v: Any) -> bool:
    """A scene file's value: a number or an array of numbers (nested for a matrix)."""
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return isinstance(v, list) and bool(v) and all(_scene_value(x) for x in v)


def _split_dotted(text: str) -> list[str]:
    parts = re.findall(_KEY_PART, text)
    return [p[1:-1] if p[:1] in "\"'" else p for p in parts]


def _depth(text: str) -> int:
    """Net count of opening brackets in ``text`` outside strings and comments."""
    bare = _STRING.sub('""', text).split("#", 1)[0]
    return bare.count("[") + bare.count("{") - bare.count("]") - bare.count("}")


def key_lines(text: str) -> dict[Key, int]:
    """The line (1-based) of every table header and ``key = value`` of a TOML text.

    Arrays of tables get their 0-based indices (``[[terms]]`` → ``("terms", 0)``, ...); keys
    of one-line inline tables share their line. Values spanning lines are skipped over.
    """
    lines: dict[Key, int] = {}
    counts: dict[Key, int] = {}
    current: Key = ()
    depth = 0
    for no, raw in enumerate(text.splitlines(), 1):
        if depth > 0:
            depth += _depth(raw)
            continue
        if m := _AOT.match(raw):
            parts = _split_dotted(m.group(1))
            path = (*_resolve(parts[:-1], counts), parts[-1])
            counts[path] = counts.get(path, 0) + 1
            current = (*path, counts[path] - 1)
            lines[current] = no
        elif m := _TABLE.match(raw):
            current = _resolve(_split_dotted(m.group(1)), counts)
            lines.setdefault(current, no)
        elif m := _KEYVAL.match(raw):
            key = (*current, *_split_dotted(m.group(1)))
            lines[key] = no
            value = _STRING.sub('""', m.group(2)).split("#", 1)[0]
            if value.lstrip().startswith("{"):
                for k in _INLINE_KEY.findall(value):
                    lines.setdefault((*key, k), no)
            depth = _depth(m.group(2))
    return lines


def _resolve(parts: list[str], counts: dict[Key, int]) -> Key:
    """A header's dotted path with the current index of each array of tables in it."""
    out: Key = ()
    for part in parts:
        out = (*out, part)
        if out in counts:
            out = (*out, counts[out] - 1)
    return out
