"""Demonstration files: the ``.npz`` + JSON-header format and CSV tables of joint values.

* ``.npz`` (numpy's zip of ``.npy`` arrays): array ``x`` ``(T, n)``, optional ``prefix``
  ``(k, n)``, one array ``env_<name>`` per environment value, and ``header``: a JSON string with
  ``format`` (``"ikkt-demonstration"``), ``version`` (1), ``name``, ``tau`` [s] or null,
  ``joint_names``, ``env`` (the names), ``units`` and ``metadata``. Any tool that writes numpy
  arrays and a JSON string can produce one.
* ``.csv`` for ``x`` only: a header row with the joint names, optionally a first column
  ``time`` [s] (uniformly spaced), then one row per time step (read by
  :func:`ikkt.demos.recordings.read_csv`, which also takes other delimiters and time units).

Writes are atomic (:func:`ikkt.files.write_atomic`); reads raise
:class:`~ikkt.errors.DemonstrationError` naming the file and what is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import DemonstrationError
from ..files import write_atomic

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
    payload = {**arrays, "header": np.array(json.dumps(full))}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, **payload)

    return write_atomic(dest, write, ".npz")


def read_npz(p: Path) -> tuple[dict[str, Array], dict[str, Any]]:
    """The arrays and the checked header of a demonstration ``.npz`` file.

    Raises:
        DemonstrationError: missing or unreadable file, missing arrays, bad header, a format
            version newer than this ikkt, or env names without arrays.
    """
    if not p.is_file():
        raise DemonstrationError(f"demonstration file {str(p)!r} does not exist")
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: np.array(data[k]) for k in data.files}
    except Exception as exc:  # zip, pickle or format errors
        raise DemonstrationError(f"cannot read demonstration file {str(p)!r}: {exc}") from exc
    if "header" not in arrays or "x" not in arrays:
        raise DemonstrationError(
            f"{str(p)!r} is not an ikkt demonstration: it needs arrays 'x' and 'header' "
            f"(has {sorted(arrays)})"
        )
    try:
        header = json.loads(str(arrays["header"]))
    except json.JSONDecodeError as exc:
        raise DemonstrationError(f"{str(p)!r}: header is not valid JSON ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise DemonstrationError(f"{str(p)!r}: header format is not {FORMAT!r}")
    if int(header.get("version", -1)) > VERSION:
        raise DemonstrationError(
            f"{str(p)!r}: demonstration format version {header.get('version')} is newer "
            f"than this ikkt supports ({VERSION}); update ikkt"
        )
    missing = [k for k in header.get("env", []) if f"env_{k}" not in arrays]
    if missing:
        raise DemonstrationError(f"{str(p)!r}: header lists env {missing} without arrays")
    return arrays, header


def write_csv(path: str | Path, names: list[str], cols: Array) -> Path:
    """Write a table with a header row of ``names`` atomically (17 significant digits)."""

    def write(tmp: str) -> None:
        np.savetxt(tmp, cols, delimiter=",", header=",".join(names), comments="", fmt="%.17g")

    return write_atomic(path, write, ".csv")


def csv_header(p: Path) -> list[str]:
    """The column names of a CSV file's first row (any of ``,;|`` or tab as delimiter).

    Raises:
        DemonstrationError: missing or unreadable file.
    """
    if not p.is_file():
        raise DemonstrationError(f"demonstration file {str(p)!r} does not exist")
    try:
        with open(p, encoding="utf-8", errors="replace") as fh:
            first = fh.readline().strip().lstrip("#").strip()
    except OSError as exc:
        raise DemonstrationError(f"cannot read {str(p)!r}: {exc}") from exc
    for sep in ("\t", ";", ",", "|"):
        if sep in first:
            return [c.strip() for c in first.split(sep)]
    return first.split()
