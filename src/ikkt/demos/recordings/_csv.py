"""CSV/TSV recordings: a header row, a time column found by name, joint columns by name.

Rules (docs/recordings.md has them with examples):

* **Encoding**: UTF-8 (a BOM is allowed); UTF-16 with a BOM (Excel's "Unicode text") too.
  Other bytes give a :class:`RecordingError` naming the line.
* **Lines**: blank lines and lines starting with ``#`` are skipped. A ``# name,name,...``
  comment right before the first data row is used as the header when the file has no other
  (``numpy.savetxt`` writes headers that way).
* **Delimiter**: the first of tab, ``;``, ``,``, ``|`` that splits the header and the first
  data rows into the same number (≥ 2) of fields; else runs of whitespace. With ``;``, tab,
  ``|`` or whitespace a decimal comma (``1,5``) is read as ``1.5``.
* **Time column**: by name (case-insensitive): ``time``, ``t``, ``timestamp``, ``stamp``,
  ``sec``, ``seconds``, ``elapsed``, ``time_from_start``, ``header.stamp``, ``%time``, each
  optionally followed by a unit (``time_ms``, ``t_s``, ``timestamp_ns``, ``time [ms]``,
  ``time (us)``; units s, ms, us/µs, ns and their long forms), or a pair ``<p>sec`` +
  ``<p>nanosec``/``<p>nsec`` (ROS ``header.stamp.sec`` / ``header.stamp.nanosec``). The
  unit comes from ``time_unit``, else from the name, else from the first value's magnitude:
  ≥ 1e17 → ns, ≥ 1e14 → µs, ≥ 1e11 → ms (epoch clocks), otherwise seconds. A file without a
  time column needs ``rate`` [Hz].
"""

from __future__ import annotations

import codecs
import csv
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._base import (
    Array,
    Recording,
    RecordingError,
    Robot,
    degrees_error,
    locked_joints,
    log,
    order_samples,
)
from ._base import prismatic_mask as _prismatic_mask

UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
_UNIT_WORDS = {
    **dict.fromkeys(("s", "sec", "secs", "second", "seconds"), "s"),
    **dict.fromkeys(("ms", "msec", "msecs", "millis", "millisecond", "milliseconds"), "ms"),
    **dict.fromkeys(("us", "µs", "usec", "usecs", "micros", "microsecond", "microseconds"), "us"),
    **dict.fromkeys(("ns", "nsec", "nsecs", "nanos", "nanosecond", "nanoseconds"), "ns"),
}
_BASES = (
    "time_from_start|elapsed_time|header\\.stamp|header_stamp|timestamp|seconds|elapsed|"
    "stamp|%time|time|secs|sec|t"
)
_TIME_RE = re.compile(
    rf"^(?P<base>{_BASES})(?:\s*[_\-. ]?\s*[\[(]?\s*(?P<unit>{'|'.join(_UNIT_WORDS)})\s*[\])]?)?$"
)
_PAIR_SEC = re.compile(r"^(?P<p>.*?)(?:secs|sec)$")
_INT_RE = re.compile(r"^[+-]?\d+$")
_DELIMITERS = ("\t", ";", ",", "|")
_SNIFF_ROWS = 50
_DELIM_NAMES: dict[str | None, str | None] = {"\t": "tab", None: "whitespace"}


@dataclass
class _Table:
    names: list[str]
    rows: list[list[str]]
    lines: list[int]  # file line number of each row
    delimiter: str | None


def time_column_unit(name: str) -> tuple[bool, str | None]:
    """Whether ``name`` is a time column name, and the unit it states (``None``: unitless)."""
    m = _TIME_RE.match(name.strip().lower())
    if not m:
        return False, None
    unit = m.group("unit")
    return True, _UNIT_WORDS[unit] if unit else None


def read_csv(
    path: str | Path,
    joints: Sequence[str] | None = None,
    *,
    robot: Robot | None = None,
    time_column: str | None = None,
    time_unit: str | None = None,
    delimiter: str | None = None,
    degrees: bool | Sequence[str] = False,
    rate: float | None = None,
) -> Recording:
    """Read a recording from a CSV/TSV file with a header row (rules: the module docstring).

    Args:
        path: the file.
        joints: the joint columns to read, in this order. Default: the columns named like
            ``robot``'s joints when ``robot`` is given, else every numeric column that is not
            the time column. Other columns are ignored and listed in ``ignored_columns``.
        robot: the robot the recording is of: picks its joints' columns (all must be there),
            then those of joints it locks, if present and as recorded (for their check), and
            tells revolute from prismatic joints for the degree rules.
        time_column: the time column's name (default: found by name).
        time_unit: ``"s"``, ``"ms"``, ``"us"`` or ``"ns"`` (default: from the name or values).
        delimiter: a one-character delimiter or ``"whitespace"`` (default: sniffed).
        degrees: ``True``: the joint columns are in degrees (with ``robot``: all but its
            prismatic joints); or the names of the columns in degrees.
        rate: sampling rate [Hz] of a file without a time column (rows evenly spaced).

    Returns:
        The :class:`Recording` (times relative to the first row, values in rad/m).

    Raises:
        RecordingError: the file is missing, not text, has no header or no rows, a row with
            the wrong number of fields, a missing/ambiguous time column, a missing joint
            column, a non-numeric, empty or NaN cell in a used column, or times that go
            backwards. The message names the file, the line and the column and says the fix.
    """
    p = Path(path)
    src = str(p)
    if time_unit is not None and time_unit not in UNITS:
        raise RecordingError(
            f"{src}: time_unit must be one of {sorted(UNITS)}, got {time_unit!r}", path=src
        )
    table = _load_table(p, delimiter)
    columns = _parse_columns(table, src)
    time_names, t_rel, t_start, unit = _time_axis(table, columns, src, time_column, time_unit, rate)
    used = _joint_columns(table, columns, src, joints, robot, set(time_names))
    converted = _degree_columns(used, robot, degrees, src)
    used += _locked_columns(table, columns, joints, robot, used, time_names)
    q = np.column_stack([_numeric(columns, table, c, src) for c in used])
    ignored = tuple(c for c in table.names if c not in used and c not in time_names)
    for c in converted:
        q[:, used.index(c)] = np.deg2rad(q[:, used.index(c)])
    t, q, dropped = order_samples(t_rel, q, src, lambda i: f"line {table.lines[i]}")
    rec = Recording(
        t,
        q,
        tuple(used),
        source=src,
        t_start=t_start,
        ignored_columns=ignored,
        metadata={
            "format": "csv",
            "delimiter": _DELIM_NAMES.get(table.delimiter, table.delimiter),
            "time_column": "+".join(time_names) if time_names else None,
            "time_unit": unit,
            "degrees_converted": converted,
        },
    )
    if ignored:
        log.info("%s: columns not read as joints: %s", src, list(ignored))
    if dropped:
        rec.warn(f"{src}: dropped {dropped} repeated row(s) (same time, same values)")
    if time_names:
        _check_time_steps(rec, time_names, unit)
    if not converted:
        deg = degrees_error(rec.q, rec.joint_names, src, robot)
        if deg is not None:
            rec.warn(deg)
    return rec


def csv_columns(path: str | Path, delimiter: str | None = None) -> list[str]:
    """The column names of a CSV file, found as :func:`read_csv` finds them (a BOM, ``#``
    comment lines and a ``# name,...`` header line; the module docstring).

    Raises:
        RecordingError: as :func:`read_csv` for a file it cannot read as a table.
    """
    return _load_table(Path(path), delimiter).names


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


def _load_table(p: Path, delimiter: str | None) -> _Table:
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
                f"(delimiter {_DELIM_NAMES.get(delim, delim)!r})",
                path=src,
                hint="fix the line or give delimiter=",
                cli_hint="fix the line or give ikkt import --delimiter",
            )
    if not rows:
        raise RecordingError(
            f"{src}: no data rows after the header; the recording is empty", path=src
        )
    return _Table(header, rows, lines, delim)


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
def _parse_columns(table: _Table, src: str) -> dict[str, Array | str]:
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


def _numeric(columns: dict[str, Array | str], table: _Table, name: str, src: str) -> Array:
    col = columns[name]
    if isinstance(col, str):
        raise RecordingError(
            f"{src}: column {name!r} holds text, not numbers (line {table.lines[0]}: "
            f"{table.rows[0][table.names.index(name)]!r}); choose numeric joint columns",
            path=src,
            column=name,
        )
    bad = np.flatnonzero(~np.isfinite(col))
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


def _find_time(names: list[str], src: str) -> tuple[list[str], str | None]:
    """Time column name(s) and the unit the name states (``"pair"``: seconds + nanoseconds)."""
    lower = {c.strip().lower(): c for c in names}
    for low, c in lower.items():
        m = _PAIR_SEC.match(low)
        if m is None:
            continue
        for ns in ("nanosec", "nsec", "nsecs"):
            other = m.group("p") + ns
            if other in lower:
                return [c, lower[other]], "pair"
    found = [c for c in names if time_column_unit(c)[0]]
    if len(found) > 1:
        raise RecordingError(
            f"{src}: several columns look like time: {found}",
            path=src,
            column=found[0],
            hint="pick one with time_column=",
            cli_hint="pick one with ikkt import --time-column",
        )
    if found:
        return found, time_column_unit(found[0])[1]
    return [], None


def _time_axis(
    table: _Table,
    columns: dict[str, Array | str],
    src: str,
    time_column: str | None,
    time_unit: str | None,
    rate: float | None,
) -> tuple[list[str], Array, float, str | None]:
    """``(time column names, times relative to the first row [s], first time [s], unit)``."""
    if time_column is not None:
        if time_column not in table.names:
            raise RecordingError(
                f"{src}: time_column {time_column!r} is not a column; columns: {table.names}",
                path=src,
                column=time_column,
            )
        names, unit = [time_column], time_column_unit(time_column)[1]
    else:
        names, unit = _find_time(table.names, src)
    if not names:
        if rate is None:
            raise RecordingError(
                f"{src}: no time column among {table.names} (looked for names like time, t, "
                "time_s, time_ms, timestamp, stamp, sec)",
                path=src,
                hint="name it so, pass time_column=..., or give rate=... [Hz] for evenly "
                "sampled rows",
                cli_hint="name it so, give ikkt import --time-column NAME, or --rate HZ for "
                "evenly sampled rows",
            )
        if not rate > 0 or not math.isfinite(rate):
            raise RecordingError(f"{src}: rate must be > 0 [Hz], got {rate!r}", path=src)
        k = len(table.rows)
        return [], np.arange(k) / float(rate), 0.0, None
    if rate is not None:
        raise RecordingError(
            f"{src}: the file has a time column {names[0]!r} and a rate ({rate:g} Hz) was given",
            path=src,
            hint="drop rate= (or the column)",
            cli_hint="drop --rate (or the column)",
        )
    vals = [_numeric(columns, table, c, src) for c in names]
    idx = [table.names.index(c) for c in names]
    cells = [[r[i].strip() for r in table.rows] for i in idx]
    exact = all(_INT_RE.match(x) for col in cells for x in col)
    if unit == "pair":
        if exact:
            ns = [int(a) * 10**9 + int(b) for a, b in zip(cells[0], cells[1], strict=True)]
            rel = np.array([v - ns[0] for v in ns], dtype=np.float64) * 1e-9
            return names, rel, ns[0] * 1e-9, "s+ns"
        sec = vals[0] + 1e-9 * vals[1]
        return names, sec - sec[0], float(sec[0]), "s+ns"
    unit = time_unit or unit or _unit_from_magnitude(abs(float(vals[0][0])))
    scale = UNITS[unit]
    if exact:
        ints = [int(x) for x in cells[0]]
        rel = np.array([v - ints[0] for v in ints], dtype=np.float64) * scale
        return names, rel, ints[0] * scale, unit
    return names, (vals[0] - vals[0][0]) * scale, float(vals[0][0]) * scale, unit


def _unit_from_magnitude(first: float) -> str:
    """Unit of a time column whose name states none, from its first value (epoch clocks)."""
    if first >= 1e17:
        return "ns"
    if first >= 1e14:
        return "us"
    if first >= 1e11:
        return "ms"
    return "s"


def _check_time_steps(rec: Recording, names: list[str], unit: str | None) -> None:
    if rec.K < 2:
        return
    step = float(np.median(np.diff(rec.t)))
    if step > 1.0 or step < 1e-5:
        rec.warn(
            f"{rec.source}: time column {names[0]!r} read in {unit} gives a median step of "
            f"{step:.4g} s ({1 / step:.4g} Hz), unusual for a joint recording; if the unit is "
            "wrong, give its unit (time_unit='ms' in Python, ikkt import --time-unit ms; or 's', "
            "'us', 'ns') or name the column e.g. time_ms"
        )


def _joint_columns(
    table: _Table,
    columns: dict[str, Array | str],
    src: str,
    joints: Sequence[str] | None,
    robot: Robot | None,
    time_names: set[str],
) -> list[str]:
    if isinstance(joints, str):
        joints = [joints]
    want = list(joints) if joints is not None else None
    if want is None and robot is not None:
        want = list(robot.joint_names)
    if want is not None:
        if not want:
            raise RecordingError(f"{src}: joints= is empty; name at least one column", path=src)
        missing = [j for j in want if j not in table.names]
        if missing:
            whose = "" if joints is not None or robot is None else f" of robot {robot.name!r}"
            raise RecordingError(
                f"{src}: joint column(s) {missing}{whose} not in the file; columns: {table.names}",
                path=src,
                column=missing[0],
                hint="rename the header, or choose the columns with joints=[...]",
                cli_hint="rename the header, or choose the columns with ikkt import --joints "
                "(or map the names with --joint-map)",
            )
        clash = [j for j in want if j in time_names]
        if clash:
            raise RecordingError(
                f"{src}: column {clash[0]!r} is both the time column and a joint",
                path=src,
                column=clash[0],
                hint="give time_column= for the real time column",
                cli_hint="give ikkt import --time-column for the real time column",
            )
        return want
    used = [c for c in table.names if c not in time_names and not isinstance(columns[c], str)]
    if not used:
        raise RecordingError(
            f"{src}: no numeric joint column besides the time column; columns: {table.names}",
            path=src,
        )
    return used


def _locked_columns(
    table: _Table,
    columns: dict[str, Array | str],
    joints: Sequence[str] | None,
    robot: Robot | None,
    used: list[str],
    time_names: Sequence[str],
) -> list[str]:
    """With ``robot`` (and no ``joints``), the numeric columns named like joints the robot
    locks: read as recorded (never from degrees) for ``to_demonstration``'s check."""
    if joints is not None or robot is None:
        return []
    return [
        j
        for j in locked_joints(robot)
        if j in table.names and j not in used and j not in time_names
        and not isinstance(columns[j], str)
    ]  # fmt: skip


def _degree_columns(
    used: list[str], robot: Robot | None, degrees: bool | Sequence[str], src: str
) -> list[str]:
    if degrees is False:
        return []
    if degrees is True:
        if robot is None:
            return list(used)
        prism = dict(zip(robot.joint_names, _prismatic_mask(robot), strict=True))
        return [c for c in used if not prism.get(c, False)]
    listed = [degrees] if isinstance(degrees, str) else list(degrees)
    unknown = [c for c in listed if c not in used]
    if unknown:
        raise RecordingError(
            f"{src}: degrees= names {unknown}, which are not joint columns read ({used})",
            path=src,
            column=unknown[0],
        )
    return listed
