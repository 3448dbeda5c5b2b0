"""Demonstration files: the ``.npz`` + JSON-header format and CSV tables of joint values.

* ``.npz`` (numpy's zip of ``.npy`` arrays): array ``x`` ``(T, n)``, optional ``prefix``
  ``(k, n)``, one array ``env_<name>`` per environment value, and ``header``: a JSON string with
  ``format`` (``"ikkt-demonstration"``), ``version`` (1), ``name``, ``tau`` [s] or null,
  ``joint_names``, ``env`` (the names), ``units`` and ``metadata``. Any tool that writes numpy
  arrays and a JSON string can produce one.
* ``.csv`` for ``x`` only: a header row with the joint names, optionally a first column
  ``time`` [s] (uniformly spaced), then one row per time step (read by
  :func:`ikkt.demos.recordings.read_csv`, which also takes other delimiters and time units).

Writes are atomic (:mod:`ikkt.files`); reads raise
:class:`~ikkt.errors.DemonstrationError` naming the file and what is wrong.
"""

from __future__ import annotations

import functools
import io
import json
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DemonstrationError
from ..files import (
    check_header,
    header_field,
    not_a_file,
    to_jsonable,
    write_npz_atomic,
    write_text_atomic,
)

Array = NDArray[np.float64]

FORMAT = "ikkt-demonstration"
VERSION = 1
UNITS = {
    "x": "rad (revolute and continuous joints), m (prismatic joints)",
    "prefix": "as x",
    "tau": "s",
    "env": "as the features that read them use (positions m, angles rad)",
}


def write_npz(dest: Path, arrays: dict[str, Any], header: dict[str, Any]) -> Path:
    """Write ``arrays`` and the JSON ``header`` (format and version added) atomically."""
    full = {"format": FORMAT, "version": VERSION, **header, "units": UNITS}
    try:
        text = json.dumps(to_jsonable(full, nonfinite="keep"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise DemonstrationError(
            f"cannot save demonstration {header.get('name')!r}: its header (name, metadata) "
            f"must be JSON data ({exc})"
        ) from None
    return write_npz_atomic(dest, {**arrays, "header": np.array(text)})


def read_npz(p: Path) -> tuple[dict[str, Array], dict[str, Any]]:
    """The arrays and the checked header of a demonstration ``.npz`` file.

    Raises:
        DemonstrationError: missing or unreadable file, missing arrays, bad header (format,
            version, field types), a format version newer than this ikkt, or env names without
            arrays.
    """
    where = repr(str(p))
    if not p.is_file():
        raise DemonstrationError(f"demonstration file {where} {not_a_file(p)}")
    arrays = _load_arrays(p, where)
    if "header" not in arrays or "x" not in arrays:
        raise DemonstrationError(
            f"{where} is not an ikkt demonstration: it needs arrays 'x' and 'header' "
            f"(has {sorted(arrays)})"
        )
    raw = arrays["header"]
    if raw.dtype.kind != "U" or raw.ndim != 0:
        raise DemonstrationError(f"{where}: 'header' must be one JSON string")
    try:
        header = json.loads(str(raw))
    except json.JSONDecodeError as exc:
        raise DemonstrationError(f"{where}: header is not valid JSON ({exc})") from None
    header = check_header(
        header,
        fmt=FORMAT,
        version=VERSION,
        where=where,
        error=DemonstrationError,
        what="ikkt demonstration",
    )
    field = functools.partial(header_field, header, where=where, error=DemonstrationError)
    field("name", str, default="")
    field("tau", (int, float), default=None)
    field("joint_names", list, default=None, items=str)
    field("metadata", dict, default=None)
    env = field("env", list, default=[], items=str)
    missing = [k for k in env if f"env_{k}" not in arrays]
    if missing:
        raise DemonstrationError(f"{where}: header lists env {missing} without arrays")
    for k, arr in arrays.items():
        if k != "header" and arr.dtype.kind not in "fiub":
            raise DemonstrationError(f"{where}: array {k!r} must be numeric, got dtype {arr.dtype}")
    return arrays, header


#: how a file starts: a zip archive (an .npz), a single numpy array (.npy)
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_NPY_MAGIC = b"\x93NUMPY"


def _load_arrays(p: Path, where: str) -> dict[str, Array]:
    """The arrays of the ``.npz`` file ``p``; numeric data only (no pickled objects).

    Raises:
        DemonstrationError: the file is not a zip archive (named as such, never numpy's advice
            to load it with ``allow_pickle``), a damaged (truncated, corrupt) archive, or it
            holds Python objects.
    """
    try:
        with open(p, "rb") as fh:
            magic = fh.read(6)
    except OSError as exc:
        raise DemonstrationError(f"cannot read demonstration file {where}: {exc}") from None
    if not magic.startswith(_ZIP_MAGIC):
        what = (
            "it is empty"
            if not magic
            else "it holds a single .npy array"
            if magic == _NPY_MAGIC
            else "it is not a zip archive"
        )
        raise DemonstrationError(
            f"{where} is not an .npz file (a zip archive of numpy arrays): {what}"
        )
    try:
        with np.load(p, allow_pickle=False) as data:
            return {k: np.array(data[k]) for k in data.files}
    except ValueError as exc:
        if "allow_pickle" not in str(exc) and "pickled" not in str(exc):
            raise DemonstrationError(f"{where}: damaged .npz array ({exc})") from None
        raise DemonstrationError(
            f"{where}: an array holds Python objects (pickled data), which ikkt does not "
            "load; a demonstration holds numeric arrays and a JSON string header"
        ) from None
    except Exception as exc:  # noqa: BLE001 - zip, zlib, format or truncation errors of any kind
        known = isinstance(exc, (zipfile.BadZipFile, zlib.error, EOFError, OSError))
        detail = "" if "not a zip file" in str(exc) else f" ({exc})" if known else f" ({exc!r})"
        raise DemonstrationError(
            f"{where} is a damaged .npz (zip) archive, truncated or corrupt{detail}; write or "
            "copy it again"
        ) from None


def write_csv(path: str | Path, names: list[str], cols: Array, time_column: bool = False) -> Path:
    """Write a table with a header row of ``names`` atomically (17 significant digits; with
    ``time_column`` the first column [s] with 12, so ``3·0.05`` reads ``0.15``)."""
    buf = io.StringIO()
    fmt: str | list[str] = "%.17g"
    if time_column:
        fmt = ["%.12g"] + ["%.17g"] * (cols.shape[1] - 1)
    np.savetxt(buf, cols, delimiter=",", header=",".join(names), comments="", fmt=fmt)
    return write_text_atomic(path, buf.getvalue())
