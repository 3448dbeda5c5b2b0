"""Test data for the recording readers: a motion made by ikkt itself, written as files.

The reference motion is a Panda reach solved by ``ikkt.optimize`` at 50 Hz (T = 100, τ = 0.02 s),
starting at rest at ``problem.x0``. Writers produce CSV text and ROS 1 / ROS 2 / MCAP files with
rosbags' own writers, so the tests read only files they wrote themselves.
"""

from __future__ import annotations

import functools
import shutil
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

import ikkt

T, DURATION = 100, 2.0
TAU = DURATION / T
GRIPPER = "panda_finger_joint1"
EPOCH_NS = 1_700_000_000_123_456_789  # a header stamp origin like a real ROS clock


@functools.lru_cache(maxsize=4)
def reach(
    T_: int = T, duration: float = DURATION
) -> tuple[ikkt.MotionProblem, dict, ikkt.Solution]:
    """The Panda reaching problem, its scene and its solution (cached per session)."""
    # ikkt internals (re-point after the refactor: ikkt/tasks → ikkt/experiments)
    from ikkt.experiments.reach import reach_problem

    pb, y = reach_problem(T=T_, duration=duration)
    sol = ikkt.optimize(pb, y=y)
    assert sol.converged
    return pb, y, sol


def grid_motion() -> tuple[np.ndarray, np.ndarray]:
    """``(t, X)``: times ``0..T·τ`` and ``x_0..x_T`` (``(T+1, n)``) of the reference motion."""
    pb, _, sol = reach()
    return np.arange(T + 1) * TAU, np.vstack([pb.x0, sol.x])


def truth() -> CubicSpline:
    """A smooth continuous motion through the grid samples (for off-grid sampling)."""
    t, X = grid_motion()
    return CubicSpline(t, X, axis=0)


def fmt(v: float, decimal_comma: bool = False) -> str:
    s = repr(float(v))
    return s.replace(".", ",") if decimal_comma else s


def write_table(
    path: Path,
    header: Sequence[str],
    columns: Sequence[Sequence[object]],
    delimiter: str = ",",
    decimal_comma: bool = False,
    prefix_lines: Sequence[str] = (),
) -> Path:
    """A CSV with ``header`` and the given columns (ints written as ints, floats by repr)."""
    rows = zip(*columns, strict=True)
    out = [*prefix_lines, delimiter.join(header)]
    for r in rows:
        cells = [str(c) if isinstance(c, (int, str)) else fmt(c, decimal_comma) for c in r]
        out.append(delimiter.join(cells))
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    return path


def jittered_times(K: int, step: float, seed: int = 0, amp: float = 5e-4) -> np.ndarray:
    """``i·step`` plus uniform jitter in ``±amp`` [s]."""
    return np.arange(K) * step + np.random.default_rng(seed).uniform(-amp, amp, K)


# ------------------------------------------------------------------------------------- bags
def _typestore(ros1: bool):  # noqa: ANN202 - rosbags typestore
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)


def joint_state(ts, ros1: bool, stamp_ns: int, names: Sequence[str], pos: Sequence[float]):  # noqa: ANN001, ANN201
    """A ``sensor_msgs/msg/JointState`` message of typestore ``ts``."""
    Time = ts.types["builtin_interfaces/msg/Time"]
    Header = ts.types["std_msgs/msg/Header"]
    stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    header = Header(seq=0, stamp=stamp, frame_id="") if ros1 else Header(stamp=stamp, frame_id="")
    return ts.types["sensor_msgs/msg/JointState"](
        header=header,
        name=list(names),
        position=np.asarray(pos, dtype=np.float64),
        velocity=np.zeros(0),
        effort=np.zeros(0),
    )


Message = tuple[int, int, Sequence[str], Sequence[float]]  # (log ns, stamp ns, names, positions)


def write_bag(
    path: Path,
    kind: str,
    topics: dict[str, list[Message]],
    other_topics: Sequence[str] = (),
) -> Path:
    """Write ``topics`` (name → messages) as ``kind``: ``ros2-sqlite3``, ``ros2-mcap``,
    ``ros1`` or ``mcap-file`` (a plain .mcap file). ``other_topics`` get one String message.
    Returns the path to read (the folder, the .bag or the .mcap file)."""
    ros1 = kind == "ros1"
    ts = _typestore(ros1)
    final = path.with_suffix(".bag" if ros1 else ".mcap" if kind == "mcap-file" else path.suffix)
    if ros1:
        path = final
    elif kind == "mcap-file":
        path = path.with_name(path.stem + "_staging")
    msgtype = "sensor_msgs/msg/JointState"
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        writer = Writer1(path)
        add = lambda topic, typ: writer.add_connection(topic, typ, typestore=ts)  # noqa: E731
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.SQLITE3 if kind == "ros2-sqlite3" else StoragePlugin.MCAP
        writer = Writer(path, version=9, storage_plugin=plugin)
        add = lambda topic, typ: writer.add_connection(topic, typ, typestore=ts)  # noqa: E731
        ser = ts.serialize_cdr
    with writer:
        for topic, msgs in topics.items():
            conn = add(topic, msgtype)
            for log_ns, stamp_ns, names, pos in msgs:
                writer.write(
                    conn, log_ns, ser(joint_state(ts, ros1, stamp_ns, names, pos), msgtype)
                )
        for topic in other_topics:
            conn = add(topic, "std_msgs/msg/String")
            msg = ts.types["std_msgs/msg/String"](data="hello")
            writer.write(conn, EPOCH_NS, ser(msg, "std_msgs/msg/String"))
    if kind != "mcap-file":
        return path
    (inner,) = path.glob("*.mcap")
    shutil.move(str(inner), final)
    shutil.rmtree(path)
    return final
