"""The cells of a CSV/TSV recording: its text decoded, its lines split into a header and rows,
its columns as numbers (rules: :mod:`._csv`'s docstring, docs/recordings.md)."""

from __future__ import annotations

import codecs
import csv
import difflib
import math
import re
from collections.abc import Iterator, Mapping, Sequence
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
    for k, (r, no) in enumerate(zip(rows, lines, strict=True)):
        if len(r) != len(header):
            msg = (
                f"{src}: line {no} has {len(r)} fields but the header has {len(header)} "
                f"(delimiter {DELIM_NAMES.get(delim, delim)!r})"
            )
            if k == len(rows) - 1 and k > 0 and len(r) < len(header):  # only the last line
                fix = "delete the cut-off last line"
                msg += "; it is the last line: was the file cut off while it was written?"
                raise RecordingError(msg, path=src, hint=fix, cli_hint=fix)
            raise RecordingError(
                msg,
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


def decimal_text(cell: str, decimal_comma: bool = False) -> str:
    """The cell's number as Python reads it: stripped, a decimal comma (one ``,`` and no
    ``.``, with ``decimal_comma``) made a point."""
    s = cell.strip()
    if decimal_comma and s.count(",") == 1 and "." not in s:
        s = s.replace(",", ".")
    return s


def _to_float(cell: str, decimal_comma: bool = False) -> float | None:
    s = decimal_text(cell, decimal_comma)
    if not s:
        return None
    try:
        return float(s)
    except ValueError:
        return None


# ---------------------------------------------------------------------------------- columns
#: what a column that is not all numbers holds: no finite number (a label such as
#: ``IDLE``/``MOVING``, perhaps with ``nan`` for a missing one), or numbers and text
TEXT, MIXED = "text", "mixed"


class Columns(Mapping[str, "Array | str"]):
    """The table's columns, each parsed when first read: float values (NaN where empty), or
    :data:`TEXT` when no cell is a finite number, or :data:`MIXED` when some cells are
    numbers and others text. Only the columns a recording uses are parsed, so a status
    column of text and numbers (``0``, ``MOVING``) blocks nothing unless it is read."""

    def __init__(self, table: Table) -> None:
        self._table = table
        self._parsed: dict[str, Array | str] = {}

    def __getitem__(self, name: str) -> Array | str:
        if name not in self._parsed:
            if name not in self._table.names:
                raise KeyError(name)
            c = self._table.names.index(name)
            self._parsed[name] = _parse_column([r[c] for r in self._table.rows], self._table)
        return self._parsed[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._table.names)

    def __len__(self) -> int:
        return len(self._table.names)

    def numeric(self, name: str) -> bool:
        """Whether every cell of column ``name`` is a number (or empty)."""
        return not isinstance(self[name], str)

    def mixed(self, name: str) -> bool:
        """Whether column ``name`` holds numbers and text."""
        col = self[name]
        return isinstance(col, str) and col == MIXED


def parse_columns(table: Table, src: str = "") -> Columns:
    """The table's columns, parsed when read (:class:`Columns`)."""
    return Columns(table)


def _parse_column(cells: list[str], table: Table) -> Array | str:
    comma = table.delimiter != ","
    if not comma or not any("," in x for x in cells):
        try:  # fast path: every cell a number
            return np.array(cells, dtype=np.float64)
        except ValueError:
            pass
    vals = [_to_float(x, comma) for x in cells]
    if all(v is not None or not x.strip() for x, v in zip(cells, vals, strict=True)):
        return np.array([math.nan if v is None else v for v in vals], dtype=np.float64)
    return MIXED if any(v is not None and math.isfinite(v) for v in vals) else TEXT


def _first_text(table: Table, name: str) -> tuple[int, str]:
    """The first cell of column ``name`` that is not a number: ``(its line, its text)``."""
    c, comma = table.names.index(name), table.delimiter != ","
    for row, line in zip(table.rows, table.lines, strict=True):
        if row[c].strip() and _to_float(row[c], comma) is None:
            return line, row[c]
    return table.lines[0], table.rows[0][c]


def mixed_note(columns: Columns, table: Table, src: str, names: Sequence[str]) -> str | None:
    """The warning about the columns ``names`` that mix numbers and text, left out when every
    numeric column is read as a joint (a status column, or a joint column with a bad cell)."""
    mixed = [c for c in names if columns.mixed(c)]
    if not mixed:
        return None
    cells = [(c, *_first_text(table, c)) for c in mixed]
    said = ", ".join(f"{c!r} (line {line}: {cell!r})" for c, line, cell in cells)
    return (
        f"{src}: column(s) {said} hold numbers and text: not read as joints (without "
        "joints= or robot=, the numeric columns are); if one is a joint, fix its cells"
    )


def empty_cells_option(value: object, src: str) -> bool:
    if value not in ("skip", "error"):
        raise RecordingError(
            f"{src}: empty_cells must be 'skip' or 'error', got {value!r}", path=src
        )
    return value == "skip"


def numeric_column(
    columns: Mapping[str, Array | str], table: Table, name: str, src: str, gaps: bool = False
) -> Array:
    """The numbers of column ``name``; a cell that is not a number, or an empty, NaN or
    infinite one, is an error (``gaps``: empty and NaN cells stay NaN, samples not
    recorded)."""
    col = columns[name]
    if isinstance(col, str):
        line, cell = _first_text(table, name)
        said = (
            f"column {name!r} holds text, not numbers (line {line}: {cell!r}); choose numeric "
            "joint columns"
            if col == TEXT
            else f"line {line}, column {name!r}: {cell!r} is not a number; fix the cell or cut "
            "the row"
        )
        raise RecordingError(f"{src}: {said}", path=src, column=name)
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
    a namespace, a path or a prefix (``arm/panda_joint1``, ``/joint_states/panda_joint1/
    position``, a tf_prefix's ``ur10_shoulder_pan_joint``): a joint that no column is named
    exactly like is the column with it as one of its parts (split at ``/``, ``.`` and ``:``),
    or with a part that is it after a prefix and ``_``, when there is exactly one such column
    (no part a velocity or an effort, no column named like another joint). Returns the table
    and ``{column: joint}`` of the renamed.

    Raises:
        RecordingError: a joint that several such columns could be.
    """
    renamed = joint_renames(table.names, joints, src)
    if not renamed:
        return table, {}
    names = [renamed.get(c, c) for c in table.names]
    return Table(names, table.rows, table.lines, table.delimiter), renamed


def joint_renames(names: Sequence[str], joints: Sequence[str], src: str) -> dict[str, str]:
    """``{recorded name: joint}`` for the ``joints`` that no recorded name is exactly, each
    from the one name that holds it (:func:`with_joint_names`: a CSV's columns, the names in
    a bag's messages).

    Raises:
        RecordingError: a joint that several recorded names could be.
    """
    renamed: dict[str, str] = {}
    for j in joints:
        if j in names:
            continue
        found = [c for c in names if c not in joints and _holds(c, j)]
        if len(found) > 1:
            raise RecordingError(
                f"{src}: joint {j!r} could be any of the columns {found}",
                path=src,
                column=j,
                hint="read the one it is with joints=[...] and name it with to_demonstration's "
                f"joint_map={{{found[0]!r}: {j!r}}} (or rename the header)",
                cli_hint=f"map the one it is onto the joint with ikkt import --joint-map "
                f"COLUMN={j} (e.g. --joint-map {found[0]}={j})",
            )
        if found and found[0] not in renamed:
            renamed[found[0]] = j
    return renamed


def _holds(column: str, joint: str) -> bool:
    """Whether ``column``'s name says it holds ``joint``'s positions (:func:`with_joint_names`)."""
    parts = re.split(r"[/.:]", column)
    if set(parts) & _NOT_POSITION:
        return False
    for p in parts:
        if p == joint:
            return True
        head = p[: -len(joint) - 1] if p.endswith("_" + joint) else ""
        if head and not set(head.split("_")) & _NOT_POSITION:
            return True
    return False


def near_columns(missing: Sequence[str], names: Sequence[str]) -> dict[str, str]:
    """``{missing name: the column among names that is likely it}``: a column that ends
    with it (a prefix), else a close match (a typo)."""
    out: dict[str, str] = {}
    for m in missing:
        near = [c for c in names if c.endswith(m) and c != m]
        near += difflib.get_close_matches(m, [c for c in names if c not in near], n=1, cutoff=0.75)
        if near:
            out[m] = near[0]
    return out


def missing_columns_hint(missing: Sequence[str], names: Sequence[str]) -> str:
    """``" (did you mean 'ur10_shoulder_pan_joint' for 'shoulder_pan_joint'?)"`` for the
    columns close to the ``missing`` ones among ``names`` (up to three), else ``""``."""
    said = [f"{c!r} for {m!r}" for m, c in near_columns(missing, names).items()]
    return f" (did you mean {', '.join(said[:3])}?)" if said else ""
