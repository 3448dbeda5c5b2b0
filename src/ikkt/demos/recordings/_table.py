"""The cells of a CSV/TSV recording: its text decoded, its lines split into a header and rows,
its columns as numbers (rules: :mod:`._csv`'s docstring, docs/recordings.md)."""

from __future__ import annotations

import codecs
import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._base import Array, RecordingError

_DELIMITERS = ("\t", ";", ",", "|")
_SNIFF_ROWS = 50
DELIM_NAMES: dict[str | None, str | None] = {"\t": "tab", None: "whitespace"}


@dataclass
class Table:
    names: list[str]
    rows: list[list[str]]
    lines: list[int]  # file line number of each row
    delimiter: str | None


def csv_columns(path: str | Path, delimiter: str | None = None) -> list[str]:
    """The column names of a CSV file, found as :func:`read_csv` finds them (a BOM, ``#``
    comment lines and a ``# name,...`` header line; the module docstring).

    Raises:
        RecordingError: as :func:`read_csv` for a file it cannot read as a table.
    """
    return load_table(Path(path), delimiter).names


# ---------------------------------------------------------------------------------- text
def _decode(p: Path) -> str:
    src = str(p)
    if not p.exists():
        raise RecordingError(f"{src}: no such file", path=src)
    if p.is_dir():
        raise RecordingError(
            f"{src} is a folder, not a CSV file (a ROS 2 bag folder is read with read_bag)",
            path=src,
        )
    data = p.read_bytes()
    enc = "utf-16" if data[:2] in (codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE) else "utf-8-sig"
    try:
        return data.decode(enc)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise RecordingError(
            f"{src}: line {line} is not valid {'UTF-16' if enc == 'utf-16' else 'UTF-8'} "
            f"text (byte {data[exc.start]:#04x} at offset {exc.start}); save the file as "
            "UTF-8 (e.g. `iconv -f latin1 -t utf-8`)",
            path=src,
        ) from None


def _split(line: str, delimiter: str | None) -> list[str]:
    return _split_all([line], delimiter)[0]


def _split_all(lines: list[str], delimiter: str | None) -> list[list[str]]:
    """Fields of each line (``None``: runs of whitespace); quotes as in the csv module."""
    if delimiter is None:
        return [line.split() for line in lines]
    quoted = any('"' in line for line in lines)
    if not quoted:  # the common case, much faster than csv.reader
        return [[c.strip() for c in line.split(delimiter)] for line in lines]
    return [[c.strip() for c in next(csv.reader([line], delimiter=delimiter))] for line in lines]


def load_table(p: Path, delimiter: str | None) -> Table:
    src = str(p)
    entries: list[tuple[int, str]] = []
    comment: tuple[int, str] | None = None
    for no, raw in enumerate(_decode(p).splitlines(), 1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            if not entries:
                comment = (no, s[1:].strip())
            continue
        entries.append((no, raw))
    if not entries:
        raise RecordingError(
            f"{src}: the file is empty (no header row, no data); a recording needs a header "
            "row naming the columns (time, then joints) and one row per sample",
            path=src,
        )
    delim = _pick_delimiter(src, entries, delimiter)
    header = _split(entries[0][1], delim)
    body = entries[1:]
    if all(_is_number(c) for c in header):
        if comment is not None and len(_split(comment[1], delim)) == len(header):
            cand = _split(comment[1], delim)
            if not all(_is_number(c) for c in cand):
                header, body = cand, entries
        if body is not entries:
            raise RecordingError(
                f"{src}: line {entries[0][0]} holds numbers, not column names; the first row "
                "must be a header naming the columns (e.g. time,joint1,joint2,...)",
                path=src,
            )
    rows = _split_all([raw for _, raw in body], delim)
    lines = [no for no, _ in body]
    if header and header[-1] == "" and all(r and r[-1] == "" for r in rows):
        header, rows = header[:-1], [r[:-1] for r in rows]  # trailing delimiter on every line
    for i, name in enumerate(header):
        if not name:
            raise RecordingError(
                f"{src}: column {i + 1} of the header (line {entries[0][0]}) has no name; name "
                "every column",
                path=src,
            )
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise RecordingError(
            f"{src}: column name(s) {dup} appear more than once in the header; rename them",
            path=src,
            column=dup[0],
        )
    for r, no in zip(rows, lines, strict=True):
        if len(r) != len(header):
            raise RecordingError(
                f"{src}: line {no} has {len(r)} fields but the header has {len(header)} "
                f"(delimiter {DELIM_NAMES.get(delim, delim)!r})",
                path=src,
                hint="fix the line or give delimiter=",
                cli_hint="fix the line or give ikkt import --delimiter",
            )
    if not rows:
        raise RecordingError(
            f"{src}: no data rows after the header; the recording is empty", path=src
        )
    return Table(header, rows, lines, delim)


def _pick_delimiter(src: str, entries: list[tuple[int, str]], given: str | None) -> str | None:
    if given is not None:
        if given in ("whitespace", " "):
            return None
        if len(given) != 1:
            raise RecordingError(
                f"{src}: delimiter must be one character or 'whitespace', got {given!r}", path=src
            )
        return given
    sample = [raw for _, raw in entries[: _SNIFF_ROWS + 1]]
    for d in (*_DELIMITERS, None):
        counts = {len(_split(raw, d)) for raw in sample}
        if len(counts) == 1 and counts.pop() >= 2:
            return d
    for d in (*_DELIMITERS, None):  # one column, or inconsistent lines: the header's split
        if len(_split(sample[0], d)) >= 2:
            return d
    return ","


def _is_number(cell: str) -> bool:
    return _to_float(cell) is not None


def _to_float(cell: str, decimal_comma: bool = False) -> float | None:
    s = cell.strip()
    if decimal_comma and s.count(",") == 1 and "." not in s:
        s = s.replace(",", ".")
    if not s:
        return None
    try:
        return float(s)
    except ValueError:
        return None


# ---------------------------------------------------------------------------------- columns
def parse_columns(table: Table, src: str) -> dict[str, Array | str]:
    """Per column: float values (NaN where empty), or ``"text"`` when no cell is a number."""
    out: dict[str, Array | str] = {}
    comma = table.delimiter != ","
    for c, name in enumerate(table.names):
        cells = [r[c] for r in table.rows]
        if not comma or not any("," in x for x in cells):
            try:  # fast path: every cell a number
                out[name] = np.array(cells, dtype=np.float64)
                continue
            except ValueError:
                pass
        vals = [_to_float(x, comma) for x in cells]
        if all(v is None for v in vals) and any(x.strip() for x in cells):
            out[name] = "text"
            continue
        for i, (x, v) in enumerate(zip(cells, vals, strict=True)):
            if v is None and x.strip():
                raise RecordingError(
                    f"{src}: line {table.lines[i]}, column {name!r}: {x!r} is not a number",
                    path=src,
                    column=name,
                    hint="fix the cell, or choose the joint columns with joints=[...]",
                    cli_hint="fix the cell, or choose the joint columns with ikkt import --joints",
                )
        out[name] = np.array([math.nan if v is None else v for v in vals], dtype=np.float64)
    return out


def empty_cells_option(value: object, src: str) -> bool:
    if value not in ("skip", "error"):
        raise RecordingError(
            f"{src}: empty_cells must be 'skip' or 'error', got {value!r}", path=src
        )
    return value == "skip"


def numeric_column(
    columns: dict[str, Array | str], table: Table, name: str, src: str, gaps: bool = False
) -> Array:
    """The numbers of column ``name``; an empty, NaN or infinite cell is an error (``gaps``:
    empty and NaN cells stay NaN, samples not recorded)."""
    col = columns[name]
    if isinstance(col, str):
        raise RecordingError(
            f"{src}: column {name!r} holds text, not numbers (line {table.lines[0]}: "
            f"{table.rows[0][table.names.index(name)]!r}); choose numeric joint columns",
            path=src,
            column=name,
        )
    bad = np.flatnonzero(np.isinf(col) if gaps else ~np.isfinite(col))
    if bad.size:
        i = int(bad[0])
        cell = table.rows[i][table.names.index(name)]
        what = "is empty" if not cell.strip() else f"is {cell!r}"
        raise RecordingError(
            f"{src}: line {table.lines[i]}, column {name!r} {what} (NaN/inf); fill the gap or "
            "cut the rows, a recording needs every value",
            path=src,
            column=name,
        )
    return col


#: name parts of columns that hold no positions (PlotJuggler's ``/joint_states/j1/velocity``)
_NOT_POSITION = {"velocity", "velocities", "vel", "effort", "efforts", "eff", "torque"}


def with_joint_names(table: Table, joints: list[str], src: str) -> tuple[Table, dict[str, str]]:
    """``table`` with columns renamed to the ``joints`` they hold when the file names them with
    a namespace or a path (``arm/panda_joint1``, ``/joint_states/panda_joint1/position``): a
    joint that no column is named exactly like is the column with it as one of its parts
    (split at ``/``, ``.`` and ``:``; no part a velocity or an effort), when there is exactly
    one such column. Returns the table and ``{column: joint}`` of the renamed.

    Raises:
        RecordingError: a joint that several such columns could be.
    """
    renamed: dict[str, str] = {}
    for j in joints:
        if j in table.names:
            continue
        found = [
            c
            for c in table.names
            if j in (parts := set(re.split(r"[/.:]", c))) and not parts & _NOT_POSITION
        ]
        if len(found) > 1:
            raise RecordingError(
                f"{src}: joint {j!r} could be any of the columns {found}; choose them with "
                "joints=[...] (or rename the header)",
                path=src,
                column=j,
                cli_hint="choose them with ikkt import --joints, or map one with --joint-map",
            )
        if found and found[0] not in renamed:
            renamed[found[0]] = j
    if not renamed:
        return table, {}
    names = [renamed.get(c, c) for c in table.names]
    return Table(names, table.rows, table.lines, table.delimiter), renamed
