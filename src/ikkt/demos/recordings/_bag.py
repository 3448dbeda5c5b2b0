"""ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage) and plain MCAP files.

``sensor_msgs/JointState`` messages are read with the pure-Python ``rosbags`` package, an
optional dependency (``pip install 'ikkt[bags]'``). Joints are matched by the messages'
``name`` field, so messages may list joints in any order and carry others (a gripper).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ...checks import did_you_mean
from ...optional import extra_hint
from ._base import (
    Array,
    Recording,
    RecordingError,
    Robot,
    degree_columns,
    degrees_error,
    locked_joints,
    order_samples,
    without_empty_rows,
)
from ._table import joint_renames, missing_columns_hint, near_columns

JOINT_STATE_TYPES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
TimeSource = Literal["auto", "header", "log"]


@dataclass
class _Msg:
    index: int  # position on the topic, for messages
    stamp_ns: int  # header stamp
    log_ns: int  # time the bag recorded it
    names: tuple[str, ...]
    position: Array


def _rosbags(src: str) -> tuple[Any, Any, Any]:
    """``(AnyReader, Stores, get_typestore)`` or a named error with the install command."""
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise RecordingError(
            f"{src}: reading ROS bags and MCAP files needs the optional package 'rosbags' "
            f"({exc}); install it with: {extra_hint('bags')}",
            path=src,
        ) from None
    return AnyReader, Stores, get_typestore


def bag_target(p: Path) -> Path:
    """What rosbags opens for ``p``: a ``.bag``/``.mcap``/``.db3`` file, a ROS 2 bag folder
    (with ``metadata.yaml``), or the single storage file in a folder without ``metadata.yaml``.

    Raises:
        RecordingError: nothing to open there.
    """
    src = str(p)
    if not p.exists():
        raise RecordingError(f"{src}: no such file or folder", path=src)
    if p.is_dir():
        if (p / "metadata.yaml").is_file():
            return p
        files = sorted(x for x in p.iterdir() if x.suffix.lower() in BAG_SUFFIXES)
        if len(files) == 1:
            return files[0]
        raise RecordingError(
            f"{src}: a folder without metadata.yaml holding {len(files)} bag files "
            f"({[f.name for f in files]}); give one file, or a ROS 2 bag folder",
            path=src,
        )
    if p.suffix.lower() in BAG_SUFFIXES:
        return p
    raise RecordingError(
        f"{src}: not a bag (suffix {p.suffix!r}); ROS 1 bags end in .bag, MCAP files in .mcap, "
        "ROS 2 bags are folders with metadata.yaml",
        path=src,
    )


def _format(target: Path) -> str:
    if target.is_dir():
        kinds = {x.suffix for x in target.iterdir()}
        return "rosbag2 (mcap)" if ".mcap" in kinds else "rosbag2 (sqlite3)"
    return {".bag": "rosbag1", ".mcap": "mcap", ".db3": "rosbag2 (sqlite3)"}[target.suffix.lower()]


def read_bag(
    path: str | Path,
    topic: str | None = None,
    joints: Sequence[str] | None = None,
    *,
    robot: Robot | None = None,
    time_source: TimeSource = "auto",
    degrees: bool | Sequence[str] = False,
) -> Recording:
    """Read ``sensor_msgs/JointState`` messages of one topic from a bag or MCAP file.

    Args:
        path: a ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or MCAP storage), a plain
            ``.mcap`` file (or a ``.db3`` file).
        topic: the JointState topic (default: the only one in the bag).
        joints: the joints to read, in this order (default: ``robot``'s joints when given,
            then those it locks if every message used carries them; else the name list that
            most messages carry). Messages that lack one of them are skipped (reported);
            other joints in the messages are ignored (reported).
        robot: the robot the recording is of (picks its joints; degree check).
        time_source: ``"header"`` (the messages' ``header.stamp``), ``"log"`` (the time the
            bag recorded each message) or ``"auto"``: the header stamps unless one of them is
            zero (a driver that does not stamp), then log time, with a warning.
        degrees: positions in degrees (a driver against REP 103): ``True`` converts the
            joints read (with ``robot``: but its prismatic and its locked joints), or the
            names listed.

    Returns:
        The :class:`Recording`, sorted by time (messages may be stored out of stamp order).

    Raises:
        RecordingError: ``rosbags`` not installed (the message has the install command), an
            unreadable file, no or several JointState topics (listed) or an unknown topic,
            no message with all joints, positions that do not match the names, repeated
            stamps with different values. Messages name the file and the topic.
    """
    p = Path(path)
    src = str(p)
    if time_source not in ("auto", "header", "log"):
        raise RecordingError(
            f"{src}: time_source must be 'auto', 'header' or 'log', got {time_source!r}", path=src
        )
    any_reader, stores, get_typestore = _rosbags(src)
    target = bag_target(p)
    store = stores.ROS1_NOETIC if target.suffix.lower() == ".bag" else stores.ROS2_HUMBLE
    try:
        with any_reader([target], default_typestore=get_typestore(store)) as reader:
            name, conns = _pick_topic(reader.topics, topic, src)
            msgs = _messages(reader, conns, src, name)
    except RecordingError:
        raise
    except Exception as exc:  # noqa: BLE001 - rosbags, sqlite3, yaml and struct errors alike
        raise RecordingError(
            f"{src}: cannot read it as a ROS bag or MCAP file ({type(exc).__name__}: {exc}); "
            "check that it is complete (a bag that was cut short may miss its index)",
            path=src,
        ) from None
    rec = _to_recording(msgs, src, name, joints, robot, time_source, degrees)
    rec.metadata["format"] = _format(target)
    return rec


def _pick_topic(topics: dict[str, Any], topic: str | None, src: str) -> tuple[str, list[Any]]:
    listing = "; ".join(
        f"{n} ({info.msgtype}, {info.msgcount} messages)" for n, info in sorted(topics.items())
    )
    js = sorted(n for n, info in topics.items() if info.msgtype in JOINT_STATE_TYPES)
    if topic is not None:
        if topic not in topics and "/" + topic in topics:  # a relative name: the global one
            topic = "/" + topic
        if topic not in topics:
            raise RecordingError(
                f"{src}: no topic {topic!r}{did_you_mean(topic, topics)}; topics: "
                f"{listing or 'none'}",
                path=src,
                topic=topic,
                hint="pick one with topic=",
                cli_hint="pick one with ikkt import --topic",
            )
        if topics[topic].msgtype not in JOINT_STATE_TYPES:
            raise RecordingError(
                f"{src}: topic {topic!r} has type {topics[topic].msgtype}, not "
                f"sensor_msgs/msg/JointState; JointState topics: {js or 'none'}",
                path=src,
                topic=topic,
            )
        return topic, list(topics[topic].connections)
    if len(js) == 1:
        return js[0], list(topics[js[0]].connections)
    if not js:
        raise RecordingError(
            f"{src}: no sensor_msgs/JointState topic; topics: {listing or 'none'}",
            path=src,
        )
    raise RecordingError(
        f"{src}: several JointState topics: {js}",
        path=src,
        topic=js[0],
        hint=f"pick one with topic= (e.g. topic={js[0]!r})",
        cli_hint=f"pick one with ikkt import --topic (e.g. --topic {js[0]})",
    )


def _messages(reader: Any, conns: list[Any], src: str, topic: str) -> list[_Msg]:
    out: list[_Msg] = []
    for i, (conn, log_ns, raw) in enumerate(reader.messages(connections=conns)):
        msg = reader.deserialize(raw, conn.msgtype)
        stamp = msg.header.stamp
        names = tuple(str(j) for j in msg.name)
        pos = np.asarray(msg.position, dtype=np.float64).ravel()
        if pos.size not in (0, len(names)):
            raise RecordingError(
                f"{src}: message {i} on {topic} has {len(names)} joint names but {pos.size} "
                "positions",
                path=src,
                topic=topic,
            )
        out.append(_Msg(i, int(stamp.sec) * 10**9 + int(stamp.nanosec), int(log_ns), names, pos))
    if not out:
        raise RecordingError(f"{src}: topic {topic} has no messages", path=src, topic=topic)
    return out


def _default_joints(msgs: list[_Msg]) -> list[str]:
    """The name list carried by most messages with positions (first seen wins a tie)."""
    counts = Counter(frozenset(m.names) for m in msgs if m.position.size)
    if not counts:
        return []
    best = max(counts.values())
    for m in msgs:
        if m.position.size and counts[frozenset(m.names)] == best:
            return list(m.names)
    return []  # pragma: no cover


def _wanted(msgs: list[_Msg], joints: Sequence[str] | None, robot: Robot | None) -> list[str]:
    """The joints to read: ``joints``, else ``robot``'s, else what most messages carry."""
    if isinstance(joints, str):
        return [joints]
    if joints is not None:
        return list(joints)
    return list(robot.joint_names) if robot is not None else _default_joints(msgs)


def _to_recording(
    msgs: list[_Msg],
    src: str,
    topic: str,
    joints: Sequence[str] | None,
    robot: Robot | None,
    time_source: TimeSource,
    degrees: bool | Sequence[str] = False,
) -> Recording:
    renamed: dict[str, str] = {}
    if joints is None and robot is not None:  # a tf_prefix or namespace on the names
        msgs, renamed = _robot_names(msgs, robot, src)
    want = _wanted(msgs, joints, robot)
    seen: dict[str, None] = {}
    for m in msgs:
        seen.update(dict.fromkeys(m.names))
    rows = [m for m in msgs if m.position.size and set(want) <= set(m.names)]
    if not want or not rows:
        raise _no_message(src, topic, want, list(seen), robot if joints is None else None)
    asked = list(want)
    if joints is None and robot is not None:  # its locked joints too, as recorded (checked)
        locked = [j for j in locked_joints(robot) if j not in want]
        want += [j for j in locked if all(j in m.names for m in rows)]
    q = np.array([[m.position[m.names.index(j)] for j in want] for m in rows])
    converted = degree_columns(asked, robot, degrees, src)  # never the locked joints
    if converted:
        cols = [want.index(j) for j in converted]
        q[:, cols] = np.radians(q[:, cols])
    zero = sum(1 for m in rows if m.stamp_ns == 0)
    if time_source == "header" and zero:
        raise RecordingError(
            f"{src}: {zero} message(s) on {topic} have a zero header stamp; use "
            "time_source='log' (the bag's record time)",
            path=src,
            topic=topic,
        )
    use_log = time_source == "log" or (time_source == "auto" and zero > 0)
    ns = [m.log_ns if use_log else m.stamp_ns for m in rows]
    t0 = min(ns)
    rel = np.array([v - t0 for v in ns], dtype=np.float64) * 1e-9
    skipped = len(msgs) - len(rows)  # without all the joints
    rel, q, rows, unrecorded = without_empty_rows(
        rel, q, rows, want, src, lambda m: f"message {m.index} on {topic}"
    )
    t, q, dropped = order_samples(
        rel, q, src, lambda i: f"message {rows[i].index} on {topic}", sort=True
    )
    rec = Recording(
        t,
        q,
        tuple(want),
        source=src,
        t_start=t0 * 1e-9,
        ignored_columns=tuple(j for j in seen if j not in want),
        metadata={
            "topic": topic,
            "messages": len(msgs),
            "time_source": "log" if use_log else "header",
            "degrees_converted": converted,
            **({"columns_renamed": renamed} if renamed else {}),
        },
    )
    if renamed:
        rec.warn(f"{src}: joint names on {topic} read as the robot's joints: {renamed}")
    if time_source == "auto" and zero:
        rec.warn(f"{src}: {zero} message(s) on {topic} have no header stamp; using log time")
    _skipped(rec, topic, len(msgs), skipped, asked)
    if unrecorded:
        rec.warn(unrecorded)
    if dropped:
        rec.warn(f"{src}: dropped {dropped} repeated message(s) on {topic} (same stamp, values)")
    deg = None if converted else degrees_error(rec.q, rec.joint_names, src, robot)
    if deg is not None:
        rec.warn(deg)
    return rec


def _robot_names(msgs: list[_Msg], robot: Robot, src: str) -> tuple[list[_Msg], dict[str, str]]:
    """The messages with the names that hold a joint of ``robot`` under another name (a
    tf_prefix's ``z1_joint1``, ``arm/joint1``: :func:`~._table.joint_renames`, as a CSV's
    columns) renamed to it, and ``{recorded: joint}``."""
    names: dict[str, None] = {}
    for m in msgs:
        names.update(dict.fromkeys(m.names))
    renamed = joint_renames(list(names), list(robot.joint_names), src)
    if not renamed:
        return msgs, {}
    out = [replace(m, names=tuple(renamed.get(n, n) for n in m.names)) for m in msgs]
    return out, renamed


def _no_message(
    src: str, topic: str, want: list[str], seen: list[str], robot: Robot | None
) -> RecordingError:
    """No message carries every joint of ``want``: the names near the missing ones, and, for
    the joints of ``robot`` (``None``: names the caller chose), the joint map that reads them
    (``joints`` only chooses names, it does not rename them)."""
    missing = [j for j in want if j not in seen]
    others = [n for n in seen if n not in want]
    near = missing_columns_hint(missing, others)
    guess = near_columns(missing[:1], others).get(missing[0], "RECORDED") if missing else ""
    text = (
        f"{src}: no message on {topic} has positions for all of the joints {want}"
        + (f" (never seen: {missing}){near}" if missing else "")
        + f"; joints on the topic: {seen}"
    )
    if robot is None or not missing:
        return RecordingError(
            text,
            path=src,
            topic=topic,
            column=missing[0] if missing else None,
            hint="choose them with joints=[...]",
            cli_hint="choose them with ikkt import --joints",
        )
    return RecordingError(
        text,
        path=src,
        topic=topic,
        column=missing[0],
        hint="read the recorded names with joints=[...] and name them with to_demonstration's "
        "joint_map={'recorded_name': 'robot_joint'}",
        cli_hint="map the recorded names onto the robot's joints with ikkt import --joint-map "
        f"{guess}={missing[0]},... (a pair for each joint named otherwise)",
    )


def _skipped(rec: Recording, topic: str, total: int, skipped: int, asked: list[str]) -> None:
    """Warn about the messages skipped for lacking one of the ``asked`` joints."""
    if skipped > 0:
        rec.warn(
            f"{rec.source}: skipped {skipped} of {total} message(s) on {topic} without "
            f"positions for all of {asked} (e.g. a gripper published separately)"
        )
