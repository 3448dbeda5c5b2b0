"""Atomic file writing for every file ikkt writes: a crash never leaves half a file."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import IkktError


def write_atomic(path: str | Path, write: Callable[[str], object], suffix: str = ".tmp") -> Path:
    """Create ``path`` through a temporary file in the same folder and ``os.replace``.

    Readers see either the old content or the new one, never half a file.

    Args:
        path: destination (its folder is created if missing).
        write: ``write(tmp_path)`` creates the temporary file.
        suffix: suffix of the temporary file (numpy's ``savez`` adds ``.npz`` when missing).

    Raises:
        IkktError: the folder or file cannot be written (the message names the path).
    """
    dest = Path(path)
    folder = dest.parent if str(dest.parent) else Path(".")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=suffix, dir=folder)
        os.close(fd)
    except OSError as exc:
        raise IkktError(f"cannot write {dest}: {exc}") from exc
    try:
        write(tmp)
        os.replace(tmp, dest)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise IkktError(f"cannot write {dest}: {exc}") from exc
        raise
    return dest


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically."""
    return write_atomic(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def write_json_atomic(path: str | Path, obj: Any, indent: int = 2) -> Path:
    """Serialise ``obj`` as JSON atomically (see :func:`to_jsonable`; non-finite floats fail)."""
    text = json.dumps(to_jsonable(obj, nonfinite="keep"), indent=indent, allow_nan=False)
    return write_text_atomic(path, text + "\n")


def to_jsonable(obj: Any, nonfinite: str = "null") -> Any:
    """``obj`` with numpy arrays/scalars, tuples and ranges converted for :func:`json.dumps`.

    Args:
        obj: nested mappings, sequences, numpy values and JSON scalars.
        nonfinite: ``"null"`` turns NaN and ±inf into ``None``; ``"keep"`` leaves them (so
            ``json.dumps(..., allow_nan=False)`` refuses them).
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v, nonfinite) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, range)):
        return [to_jsonable(v, nonfinite) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), nonfinite)
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item(), nonfinite)
    if isinstance(obj, float) and not math.isfinite(obj) and nonfinite == "null":
        return None
    return obj
