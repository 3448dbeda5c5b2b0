"""``rostopic echo -p`` tables: ROS 1's CSV of a message stream, one row per message.

A ``sensor_msgs/JointState`` topic echoed so (``rostopic echo -b run.bag -p /joint_states >
run.csv``) has columns ``%time`` (the receive time, ns), ``field.header.stamp`` (ns),
``field.name0 …`` (the joint names, text) and ``field.position0 …`` (and ``field.velocity*``,
``field.effort*``): the position of joint ``field.name<i>`` is in ``field.position<i>``, and a
driver may order the names differently from message to message. :func:`joint_state_table`
turns such a table into one column per joint, named by the joint, and the time column
``header.stamp`` (``%time`` when the driver does not stamp), as a bag's messages are read
(:func:`~._bag.read_bag`).
"""

from __future__ import annotations

import re

from ._table import Table

_NAME = re.compile(r"^field\.name(\d+)$")
_POSITION = re.compile(r"^field\.position(\d+)$")


def joint_state_table(table: Table) -> tuple[Table, list[str], str | None] | None:
    """``table`` as one column per joint (module docstring), the other columns it had (not
    read), and a note when the receive time stands in for missing stamps; ``None`` when it is
    not an echoed ``JointState`` table."""
    col = {c: i for i, c in enumerate(table.names)}
    names = {int(m.group(1)): i for c, i in col.items() if (m := _NAME.match(c))}
    positions = {int(m.group(1)): i for c, i in col.items() if (m := _POSITION.match(c))}
    if not names or set(names) != set(positions):
        return None
    slots = sorted(names)
    joints = list(
        dict.fromkeys(r[names[k]].strip() for r in table.rows for k in slots if r[names[k]].strip())
    )
    stamp, note = _time_column(table, col)
    rows = []
    for r in table.rows:
        at = {r[names[k]].strip(): r[positions[k]] for k in slots}
        rows.append([r[col[stamp]], *(at.get(j, "") for j in joints)])
    used = {
        stamp,
        *(table.names[names[k]] for k in slots),
        *(table.names[positions[k]] for k in slots),
    }
    rest = [c for c in table.names if c not in used and not c.startswith("field.name")]
    out = Table(
        ["header.stamp" if stamp != "%time" else "%time", *joints],
        rows,
        table.lines,
        table.delimiter,
    )
    return out, rest, note


def _time_column(table: Table, col: dict[str, int]) -> tuple[str, str | None]:
    """``field.header.stamp`` unless some message has none (0), then ``%time`` (with a note)."""
    if "field.header.stamp" in col:
        cells = [r[col["field.header.stamp"]].strip() for r in table.rows]
        if all(c not in ("", "0") for c in cells):
            return "field.header.stamp", None
    if "%time" not in col:
        return "field.header.stamp", None  # the time axis names what is wrong with it
    return "%time", "messages without a header stamp: the receive time %time is used"
