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
* **Empty cells**: a row with an empty or NaN joint cell is a sample not recorded, left out
  with a warning (``empty_cells="error"`` refuses it).
* **``rostopic echo -p`` tables** of a ``JointState`` topic are read as its messages
  (:mod:`._rostopic`).
"""

from __future__ import annotations

import decimal
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import TimeUnitError
from ._base import (
    Array,
    Recording,
    RecordingError,
    Robot,
    degree_columns,
    degrees_error,
    locked_joints,
    log,
    order_samples,
    without_empty_rows,
)
from ._rostopic import joint_state_table
from ._table import (
    DELIM_NAMES,
    Columns,
    Table,
    decimal_text,
    empty_cells_option,
    load_table,
    missing_columns_hint,
    mixed_note,
    near_columns,
    numeric_column,
    parse_columns,
    with_joint_names,
)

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
    empty_cells: str = "skip",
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
        empty_cells: ``"skip"``: a row with an empty or NaN cell in a joint column is a
            sample the recorder did not record (a row of another topic in a CSV that joins
            several, as PlotJuggler exports them; a missed value): left out, with a warning
            naming how many and the first lines; ``"error"``: refused.

    Returns:
        The :class:`Recording` (times relative to the first row, values in rad/m).

    Raises:
        RecordingError: the file is missing, not text, has no header or no rows, a row with
            the wrong number of fields, a missing/ambiguous time column, a missing joint
            column, a non-numeric or infinite cell in a used column, an empty or NaN time or
            (``empty_cells="error"``, or every row) joint cell, or times that go backwards.
            The message names the file, the line and the column and says the fix.
    """
    p = Path(path)
    src = str(p)
    if time_unit is not None and time_unit not in UNITS:
        raise RecordingError(
            f"{src}: time_unit must be one of {sorted(UNITS)}, got {time_unit!r}", path=src
        )
    table, layout = _layout(load_table(p, delimiter), joints, robot, src)
    columns = parse_columns(table, src)
    time_names, t_rel, t_start, unit = _time_axis(table, columns, src, time_column, time_unit, rate)
    used = _joint_columns(table, columns, src, joints, robot, set(time_names))
    converted = degree_columns(used, robot, degrees, src)
    used += _locked_columns(table, columns, joints, robot, used, time_names)
    skip = empty_cells_option(empty_cells, src)
    t, q, dropped, missing = _samples(table, columns, src, used, converted, t_rel, skip)
    unread = tuple(c for c in table.names if c not in used and c not in time_names)
    ignored = unread + tuple(layout.ignored)
    meta = {
        "format": layout.format,
        "delimiter": DELIM_NAMES.get(table.delimiter, table.delimiter),
        "time_column": "+".join(time_names) if time_names else None,
        "time_unit": unit,
        "degrees_converted": converted,
        **({"columns_renamed": layout.renamed} if layout.renamed else {}),
    }
    rec = Recording(t, q, tuple(used), src, t_start, ignored, metadata=meta)
    if ignored:
        log.info("%s: columns not read as joints: %s", src, list(ignored))
    default = joints is None and robot is None  # every numeric column is read as a joint
    notes = [
        f"{src}: dropped {dropped} repeated row(s) (same time, same values)" if dropped else None,
        missing + _EVERY_COLUMN if missing and default else missing,
        mixed_note(columns, table, src, unread) if default else None,
        *layout.notes,
    ]
    return _checked(rec, [n for n in notes if n], time_names, unit, bool(converted), robot)


_EVERY_COLUMN = (
    "; without joints= or robot= every numeric column is read as a joint: name the joints to "
    "leave the others out"
)


@dataclass(frozen=True)
class _Layout:
    """How the table's columns were laid out: its format, columns not read, names changed."""

    format: str = "csv"
    ignored: tuple[str, ...] = ()
    renamed: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


def _layout(
    table: Table, joints: Sequence[str] | None, robot: Robot | None, src: str
) -> tuple[Table, _Layout]:
    """``table`` with one column per joint: an echoed JointState topic's
    (:func:`~._rostopic.joint_state_table`), namespaced columns renamed to ``robot``'s joints
    (:func:`~._table.with_joint_names`, when no ``joints`` are given)."""
    fmt: str = "csv"
    ignored: tuple[str, ...] = ()
    notes: list[str] = []
    echoed = joint_state_table(table)  # rostopic echo -p of a JointState topic
    if echoed is not None:
        table, fmt, ignored = echoed[0], "csv (rostopic echo -p)", tuple(echoed[1])
        notes += [f"{src}: {echoed[2]}"] if echoed[2] else []
    renamed: dict[str, str] = {}
    if joints is None and robot is not None:  # namespaced columns: arm/j1, /joint_states/j1/…
        table, renamed = with_joint_names(table, list(robot.joint_names), src)
        notes += [f"{src}: columns read as the robot's joints: {renamed}"] if renamed else []
    return table, _Layout(fmt, ignored, renamed, tuple(notes))


def _checked(
    rec: Recording,
    notes: list[str],
    time_names: list[str],
    unit: str | None,
    converted: bool,
    robot: Robot | None,
) -> Recording:
    """``rec`` with the reader's ``notes`` and the checks of its time steps and (unless
    ``converted`` from degrees) of values that look like degrees, as warnings."""
    for note in notes:
        rec.warn(note)
    if time_names:
        _check_time_steps(rec, time_names, unit)
    if not converted:
        deg = degrees_error(rec.q, rec.joint_names, rec.source, robot)
        if deg is not None:
            rec.warn(deg)
    return rec


def _samples(
    table: Table,
    columns: Columns,
    src: str,
    used: list[str],
    converted: list[str],
    t_rel: Array,
    skip: bool,
) -> tuple[Array, Array, int, str | None]:
    """The joint values of the ``used`` columns (``converted`` from degrees) in time order:
    ``(t, q, rows dropped as repeated, the warning about rows left out as not recorded)``."""
    q = np.column_stack([numeric_column(columns, table, c, src, gaps=skip) for c in used])
    for c in converted:
        q[:, used.index(c)] = np.deg2rad(q[:, used.index(c)])
    t_rel, q, lines, missing = without_empty_rows(
        t_rel, q, table.lines, used, src, lambda v: f"line {v}"
    )
    t, q, dropped = order_samples(t_rel, q, src, lambda i: f"line {lines[i]}")
    return t, q, dropped, missing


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
    table: Table,
    columns: Columns,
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
    vals = [numeric_column(columns, table, c, src) for c in names]
    idx = [table.names.index(c) for c in names]
    comma = table.delimiter != ","  # a decimal comma is read as the reader's floats are
    cells = [[decimal_text(r[i], comma) for r in table.rows] for i in idx]
    if unit == "pair":
        exact = _exact_relative(cells, 10**9)
        if exact is not None:
            return names, exact[0] * 1e-9, exact[1] * 1e-9, "s+ns"
        sec = vals[0] + 1e-9 * vals[1]
        return names, sec - sec[0], float(sec[0]), "s+ns"
    unit = time_unit or unit or _unit_from_magnitude(abs(float(vals[0][0])))
    scale = UNITS[unit]
    exact = _exact_relative(cells)
    if exact is not None:
        return names, exact[0] * scale, exact[1] * scale, unit
    return names, (vals[0] - vals[0][0]) * scale, float(vals[0][0]) * scale, unit


def _exact_relative(cells: list[list[str]], per_second: int = 1) -> tuple[Array, float] | None:
    """The time cells as decimal numbers minus the first row's, exactly, then as floats; and
    the first row's value. One column, or a pair of seconds and nanoseconds (``per_second``
    = 10⁹: ``sec·10⁹ + nanosec``). ``None`` when a cell is no decimal number.

    Stamps since the epoch are far larger than their intervals: as float64, nanoseconds near
    1.7e18 are 256 ns apart and seconds near 1.7e9 238 ns apart — a stamp read so is off by up
    to half that, which at 1 rad/s is an error of 1e-7 rad in every moving reading. Their
    differences to the first stamp, taken before rounding to float64, are exact to the
    recorder's own digits."""
    try:
        with decimal.localcontext() as ctx:
            ctx.prec, ctx.traps[decimal.Inexact] = 60, True
            cols = [[decimal.Decimal(x) for x in col] for col in cells]
            vals = [
                sum(v * per_second ** (len(row) - 1 - k) for k, v in enumerate(row))
                for row in zip(*cols, strict=True)
            ]
            first = vals[0]
            rel = np.array([float(v - first) for v in vals], dtype=np.float64)
    except (decimal.DecimalException, ValueError):
        return None
    return rel, float(first)


def _unit_from_magnitude(first: float) -> str:
    """Unit of a time column whose name states none, from its first value (epoch clocks)."""
    if first >= 1e17:
        return "ns"
    if first >= 1e14:
        return "us"
    if first >= 1e11:
        return "ms"
    return "s"


#: median sampling steps of joint recordings [s] (1 Hz to 100 kHz)
STEP_RANGE = (1e-5, 1.0)
#: a motion this many times longer or shorter than the horizon points at a wrong time unit
UNIT_FACTOR = 5.0


def fitting_time_unit(
    step_s: float,
    unit: str | None,
    duration_s: float | None = None,
    horizon_s: float | None = None,
) -> tuple[str, float] | None:
    """The time unit that makes a recording read in ``unit`` (median step ``step_s`` [s], a
    motion of ``duration_s`` for a horizon of ``horizon_s``) look like a joint recording, and
    the factor it multiplies the times by, when ``unit`` does not: a step in
    :data:`STEP_RANGE` and, with the durations, a motion within :data:`UNIT_FACTOR` times
    the horizon. ``None`` when ``unit`` fits, or no other unit does (or ``unit`` is no
    scale: ``None``, ``"s+ns"``)."""
    if unit not in UNITS or not step_s > 0:
        return None

    def fits(f: float) -> bool:
        step = STEP_RANGE[0] <= step_s * f <= STEP_RANGE[1]
        if duration_s is None or horizon_s is None or not duration_s > 0:
            return step
        return step and 1 / UNIT_FACTOR < horizon_s / (duration_s * f) < UNIT_FACTOR

    if fits(1.0):
        return None
    other = [(u, UNITS[u] / UNITS[unit]) for u in UNITS if u != unit]
    good = [(abs(math.log10(step_s * f / 1e-2)), u, f) for u, f in other if fits(f)]
    return (min(good)[1], min(good)[2]) if good else None


def _check_time_steps(rec: Recording, names: list[str], unit: str | None) -> None:
    if rec.K < 2:
        return
    step = float(np.median(np.diff(rec.t)))
    if step > STEP_RANGE[1] or step < STEP_RANGE[0]:
        fit = fitting_time_unit(step, unit)
        better = (
            f"read in {fit[0]} it gives {step * fit[1]:.4g} s ({1 / (step * fit[1]):.4g} Hz): "
            f"give that unit (time_unit={fit[0]!r} in Python, ikkt import --time-unit {fit[0]})"
            if fit is not None
            else "if the unit is wrong, give its unit (time_unit='ms' in Python, ikkt import "
            "--time-unit ms; or 's', 'us', 'ns')"
        )
        rec.warn(
            TimeUnitError(
                f"{rec.source}: time column {names[0]!r} read in {unit} gives a median step of "
                f"{step:.4g} s ({1 / step:.4g} Hz), unusual for a joint recording; {better} or "
                "name the column e.g. time_ms",
                path=rec.source,
                column=names[0],
            )
        )


def _joint_columns(
    table: Table,
    columns: Columns,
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
            others = [c for c in table.names if c not in want]  # the columns it could be
            raise _missing_columns(src, missing, others, table.names, joints is None, robot)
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
    used = [c for c in table.names if c not in time_names and columns.numeric(c)]
    if not used:
        raise RecordingError(
            f"{src}: no numeric joint column besides the time column; columns: {table.names}",
            path=src,
        )
    return used


def _missing_columns(
    src: str,
    missing: list[str],
    others: list[str],
    names: list[str],
    robots: bool,
    robot: Robot | None,
) -> RecordingError:
    """The error for joint columns not in the file (``names``): the robot's (``robots``), or
    those asked for, suggesting ``others`` that are near; renaming them takes a joint map
    (``--joints`` only chooses columns)."""
    whose = f" of robot {robot.name!r}" if robots and robot is not None else ""
    near = missing_columns_hint(missing, others)
    guess = near_columns(missing[:1], others)
    example = f"{guess.get(missing[0], 'RECORDED')}={missing[0]}"
    if not robots:
        return RecordingError(
            f"{src}: joint column(s) {missing} not in the file{near}; columns: {names}",
            path=src,
            column=missing[0],
            hint="name the file's columns in joints=[...]",
            cli_hint="--joints and the recorded names of --joint-map name the file's columns (a "
            "robot joint that --joint-map does not map is read from the column of its name)",
        )
    return RecordingError(
        f"{src}: joint column(s) {missing}{whose} not in the file{near}; columns: {names}",
        path=src,
        column=missing[0],
        hint="rename the header, or read the columns with joints=[...] and name them with "
        "to_demonstration's joint_map={'recorded_name': 'robot_joint'}",
        cli_hint="map the recorded names onto the robot's joints with ikkt import --joint-map "
        f"{example},... (a pair for each joint named otherwise), or rename the header",
    )


def _locked_columns(
    table: Table,
    columns: Columns,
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
        if j in table.names and j not in used and j not in time_names and columns.numeric(j)
    ]
