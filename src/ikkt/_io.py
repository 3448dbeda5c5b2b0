"""Atomic file writing: a crash or a full disk never leaves half a file behind."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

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
    """Serialise ``obj`` as JSON (numpy arrays and scalars allowed; no NaN) atomically."""
    text = json.dumps(obj, indent=indent, allow_nan=False, default=_default)
    return write_text_atomic(path, text + "\n")


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    raise TypeError(f"cannot serialise {type(o).__name__} to JSON")
