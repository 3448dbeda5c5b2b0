"""Demonstration files: the ``.npz`` + JSON-header format and CSV tables of joint values.

* ``.npz`` (numpy's zip of ``.npy`` arrays): array ``x`` ``(T, n)``, optional ``prefix``
  ``(k, n)``, one array ``env_<name>`` per environment value, and ``header``: a JSON string with
  ``format`` (``"ikkt-demonstration"``), ``version`` (1), ``name``, ``tau`` [s] or null,
  ``joint_names``, ``env`` (the names), ``units`` and ``metadata``. Any tool that writes numpy
  arrays and a JSON string can produce one.
* ``.csv`` for ``x`` only: a header row with the joint names, optionally a first column
  ``time`` [s] (uniformly spaced), then one row per time step.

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


def read_csv(p: Path) -> tuple[list[str], Array, float | None]:
    """Joint names, the ``(T, n)`` values and the time step (from a ``time`` column) of a CSV.

    Raises:
        DemonstrationError: missing file, no header row, non-numeric cells, a column count
            that differs from the header's, a non-uniform ``time`` column.
    """
    tau: float | None = None
    if not p.is_file():
        raise DemonstrationError(f"demonstration file {str(p)!r} does not exist")
    with open(p, encoding="utf-8") as fh:
        first = fh.readline().strip()
    names = [c.strip() for c in first.split(",")]
    if not first or any(_is_number(c) for c in names):
        raise DemonstrationError(
            f"{str(p)!r}: the first row must name the columns (joint names, optionally "
            "'time' first)"
        )
    try:
        data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise DemonstrationError(f"{str(p)!r}: non-numeric cell ({exc})") from exc
    if data.shape[1] != len(names):
        raise DemonstrationError(
            f"{str(p)!r}: {len(names)} column names but {data.shape[1]} columns"
        )
    if names[0].lower() == "time":
        times, data, names = data[:, 0], data[:, 1:], names[1:]
        dt = np.diff(times)
        if dt.size:
            if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * float(np.mean(dt)):
                raise DemonstrationError(
                    f"{str(p)!r}: the time column is not uniformly increasing; resample the "
                    "recording to a uniform time step"
                )
            tau = float(np.mean(dt))
    return names, data, tau


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True
