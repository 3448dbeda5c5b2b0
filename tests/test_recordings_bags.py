"""ROS 2 bags (sqlite3, MCAP), ROS 1 bags and plain MCAP files → the same Demonstration as a CSV.

Every bag is written by the test with rosbags' writers: the reference Panda motion (x₀
included, ±0.5 ms stamp jitter, an extra gripper joint, joint names shuffled per message,
epoch header stamps). The equivalent CSV holds the same stamps (ns) and values.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.demos.recordings import RecordingError, read_bag, read_recording, to_demonstration
from recording_data import EPOCH_NS, GRIPPER, TAU, T, grid_motion, jittered_times, reach, write_bag
from recording_data import write_table as write_csv

pytest.importorskip("rosbags")

KINDS = ["ros2-sqlite3", "ros2-mcap", "ros1", "mcap-file"]
TOPIC = "/joint_states"


def _stamps() -> list[int]:
    return [EPOCH_NS + int(round(v * 1e9)) for v in jittered_times(T + 1, TAU, seed=11)]


def _messages(split_gripper: bool = False, zero_stamps: bool = False) -> list:
    """(log ns, stamp ns, names, positions) of the reference motion, names shuffled."""
    pb, _, _ = reach()
    _, X = grid_motion()
    names = [*pb.robot.joint_names, GRIPPER]
    rng = np.random.default_rng(5)
    out = []
    for i, stamp in enumerate(_stamps()):
        row = [*X[i], 0.04]
        order = rng.permutation(len(names))
        if split_gripper:  # the gripper on its own message, as separate drivers publish
            order = order[order != len(names) - 1]
            out.append((stamp + 700_000, 0 if zero_stamps else stamp, [GRIPPER], [0.04]))
        log_ns = stamp + 1_000_000  # the recorder sees each message 1 ms later
        out.append(
            (
                log_ns,
                0 if zero_stamps else stamp,
                [names[k] for k in order],
                [row[k] for k in order],
            )
        )
    return out


@pytest.fixture(scope="module")
def csv_demo(tmp_path_factory) -> ikkt.Demonstration:
    """The equivalent CSV: same ns stamps, same values, gripper column."""
    pb, y, sol = reach()
    _, X = grid_motion()
    head = ["timestamp", *pb.robot.joint_names, GRIPPER]
    cols = [_stamps(), *X.T, np.full(T + 1, 0.04)]
    path = write_csv(tmp_path_factory.mktemp("csv") / "same.csv", head, cols)
    demo = to_demonstration(read_recording(path), pb, y)
    np.testing.assert_allclose(demo.x, sol.x, rtol=0, atol=1e-9)
    return demo


@pytest.mark.parametrize("kind", KINDS)
def test_bag_imports_to_the_same_demonstration_as_the_csv(kind, csv_demo, tmp_path) -> None:
    pb, y, _ = reach()
    path = write_bag(tmp_path / "rec", kind, {TOPIC: _messages()})
    rec = read_recording(path)
    assert set(rec.joint_names) == {*pb.robot.joint_names, GRIPPER}  # first message's order
    assert rec.metadata["topic"] == TOPIC and rec.metadata["time_source"] == "header"
    assert rec.t_start == pytest.approx(EPOCH_NS * 1e-9 + jittered_times(1, TAU, seed=11)[0])
    demo = to_demonstration(rec, pb, y)
    demo.check(pb)
    np.testing.assert_allclose(demo.x, csv_demo.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(demo.prefix, csv_demo.prefix, rtol=0, atol=1e-12)
    meta = demo.metadata["recording"]
    assert meta["ignored_joints"] == [GRIPPER]
    (w,) = meta["warnings"]  # the model locks the fingers at 0 m; recorded at 0.04 m
    assert f"joint {GRIPPER} is locked at 0 " in w and "a difference of 0.04" in w, w
    expected = {
        "ros2-sqlite3": "rosbag2 (sqlite3)",
        "ros2-mcap": "rosbag2 (mcap)",
        "ros1": "rosbag1",
        "mcap-file": "mcap",
    }
    assert meta["format"] == expected[kind]
    back = ikkt.Demonstration.load(demo.save(tmp_path / "demo"), pb)  # metadata is JSON
    assert back.metadata["recording"]["topic"] == TOPIC
    np.testing.assert_array_equal(back.x, demo.x)


def test_robot_reads_its_locked_joints_for_their_check(csv_demo, tmp_path) -> None:
    """The Panda model locks its fingers at 0 m: with robot= the finger carried by every
    message is read after the arm's joints, and to_demonstration warns about its 0.04 m."""
    pb, y, _ = reach()
    path = write_bag(tmp_path / "rec", "ros2-mcap", {TOPIC: _messages()})
    rec = read_bag(path, robot=pb.robot)
    assert rec.joint_names == (*pb.robot.joint_names, GRIPPER) and rec.ignored_columns == ()
    demo = to_demonstration(rec, pb, y)
    np.testing.assert_allclose(demo.x, csv_demo.x, atol=1e-12)
    (w,) = demo.metadata["recording"]["warnings"]
    assert f"joint {GRIPPER} is locked at 0 " in w and "a difference of 0.04" in w, w


@pytest.mark.parametrize("kind", ["ros2-mcap", "ros1"])
def test_gripper_on_separate_messages_and_robot_joints(kind, csv_demo, tmp_path) -> None:
    pb, y, _ = reach()
    path = write_bag(tmp_path / "split", kind, {TOPIC: _messages(split_gripper=True)})
    rec = read_bag(path, robot=pb.robot)
    assert rec.joint_names == tuple(pb.robot.joint_names) and rec.ignored_columns == (GRIPPER,)
    assert any(f"skipped {T + 1} of {2 * (T + 1)}" in w for w in rec.warnings)
    np.testing.assert_allclose(to_demonstration(rec, pb, y).x, csv_demo.x, atol=1e-12)


def test_zero_header_stamps_fall_back_to_log_time(csv_demo, tmp_path) -> None:
    pb, y, _ = reach()
    path = write_bag(tmp_path / "nostamp", "ros2-sqlite3", {TOPIC: _messages(zero_stamps=True)})
    rec = read_bag(path)
    assert rec.metadata["time_source"] == "log"
    assert any("no header stamp; using log time" in w for w in rec.warnings)
    np.testing.assert_allclose(to_demonstration(rec, pb, y).x, csv_demo.x, atol=1e-12)
    with pytest.raises(RecordingError, match=rf"nostamp.*{TOPIC}.*time_source='log'"):
        read_bag(path, time_source="header")


def test_messages_out_of_stamp_order_are_sorted(csv_demo, tmp_path) -> None:
    pb, y, _ = reach()
    msgs = _messages()
    msgs[10], msgs[11] = (msgs[11][0] - 5, *msgs[10][1:]), (msgs[10][0], *msgs[11][1:])
    path = write_bag(tmp_path / "swap.bag", "ros1", {TOPIC: msgs})
    np.testing.assert_allclose(to_demonstration(read_bag(path), pb, y).x, csv_demo.x, atol=1e-12)


def test_bad_bags_raise_named_errors(tmp_path) -> None:
    pb, _, _ = reach()
    two = write_bag(
        tmp_path / "two", "ros2-mcap", {TOPIC: _messages()[:5], "/arm2": _messages()[:5]}
    )
    with pytest.raises(RecordingError, match=r"two: several JointState topics: \['/arm2', "):
        read_bag(two)
    assert read_bag(two, topic="/arm2").K == 5
    with pytest.raises(RecordingError, match=r"two: no topic '/nope'; topics: /arm2 .*/joint_st"):
        read_bag(two, topic="/nope")
    other = write_bag(tmp_path / "other.bag", "ros1", {TOPIC: _messages()[:3]}, ["/chatter"])
    with pytest.raises(RecordingError, match=r"other\.bag: topic '/chatter' has type std_msgs"):
        read_bag(other, topic="/chatter")
    none = write_bag(tmp_path / "none", "ros2-sqlite3", {}, ["/chatter"])
    with pytest.raises(RecordingError, match=r"none: no sensor_msgs/JointState topic.*/chatter"):
        read_bag(none)
    lacking = _without(_messages()[:5], "panda_joint7")
    path = write_bag(tmp_path / "lack.mcap", "mcap-file", {TOPIC: lacking})
    with pytest.raises(
        RecordingError,
        match=rf"lack\.mcap: no message on {TOPIC}.*never seen: "
        r"\['panda_joint7'\]",
    ) as err:
        read_bag(path, robot=pb.robot)
    assert err.value.topic == TOPIC and err.value.column == "panda_joint7"
    with pytest.raises(RecordingError, match=r"lack\.mcap.*\['wrist'\].*never seen: \['wrist'\]"):
        read_bag(path, joints=["wrist"])
    (tmp_path / "junk.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)))
    with pytest.raises(RecordingError, match=r"junk\.bag: cannot read it as a ROS bag"):
        read_bag(tmp_path / "junk.bag")
    with pytest.raises(RecordingError, match=r"nothing\.bag: no such file"):
        read_bag(tmp_path / "nothing.bag")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(RecordingError, match=r"empty_dir: a folder without metadata\.yaml"):
        read_recording(tmp_path / "empty_dir")
    with pytest.raises(RecordingError, match=r"\['time_unit'\] do not apply to bags"):
        read_recording(two, time_unit="ms")  # (degrees do: a driver against REP 103)


def _without(msgs: list, joint: str) -> list:
    """The messages with one joint removed from names and positions."""
    out = []
    for log_ns, stamp, names, pos in msgs:
        keep = [k for k, j in enumerate(names) if j != joint]
        out.append((log_ns, stamp, [names[k] for k in keep], [pos[k] for k in keep]))
    return out


def test_missing_joint_in_bag_is_named_by_to_demonstration(tmp_path) -> None:
    pb, y, _ = reach()
    path = write_bag(
        tmp_path / "no4", "ros2-sqlite3", {TOPIC: _without(_messages(), "panda_joint4")}
    )
    with pytest.raises(RecordingError, match=r"no4: joint\(s\) \['panda_joint4'\] of robot"):
        to_demonstration(read_bag(path), pb, y)
    with pytest.raises(RecordingError, match=r"no4: no message on /joint_states.*panda_joint4"):
        read_bag(path, robot=pb.robot)


def test_missing_rosbags_extra_names_the_install_command(tmp_path, monkeypatch) -> None:
    path = write_bag(tmp_path / "x", "ros2-sqlite3", {TOPIC: _messages()[:3]})
    for mod in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.setitem(sys.modules, mod, None)
    monkeypatch.setitem(sys.modules, "rosbags", None)
    with pytest.raises(
        RecordingError, match=r"x: reading ROS bags .*\[bags\]' \(or: pip install 'rosbags"
    ):
        read_recording(path)
    assert Path(path).is_dir()


def test_a_message_with_a_nan_position_is_a_sample_not_recorded(csv_demo, tmp_path) -> None:
    """A driver that publishes NaN for a joint it could not read: that message is left out
    with a warning naming it, the others import as before (the timing finds the lost tick)."""
    pb, y, _ = reach()
    msgs = _messages()
    log_ns, stamp, names, pos = msgs[7]
    msgs[7] = (log_ns, stamp, names, [np.nan, *pos[1:]])
    rec = read_bag(write_bag(tmp_path / "nan.bag", "ros1", {TOPIC: msgs}))
    assert rec.K == len(msgs) - 1
    assert any("left out 1 of" in w and "message 7 on /joint_states" in w for w in rec.warnings)
    demo = to_demonstration(rec, pb, y)
    assert demo.metadata["recording"]["lost_samples"] == 1
    np.testing.assert_allclose(demo.x, csv_demo.x, atol=2e-3)  # linear across the lost step


def _renamed(rename, convert=lambda v: v) -> list:
    """The reference messages with the arm's joint names and positions changed."""
    pb, _, _ = reach()
    arm = set(pb.robot.joint_names)
    return [
        (log, stamp, [rename(n) if n in arm else n for n in names],
         [convert(v) if n in arm else v for n, v in zip(names, pos, strict=True)])
        for log, stamp, names, pos in _messages()
    ]  # fmt: skip


def test_a_bag_in_degrees_imports_with_degrees(csv_demo, tmp_path) -> None:
    """A driver that publishes degrees (against REP 103): the import's error said "import it
    with --degrees" and --degrees was refused for bags; read_bag(degrees=True) converts the
    robot's joints (its locked finger, recorded in m, stays as recorded)."""
    pb, y, _ = reach()
    path = write_bag(tmp_path / "deg", "ros2-mcap", {TOPIC: _renamed(str, np.degrees)})
    assert "look like degrees" in " ".join(read_bag(path, robot=pb.robot).warnings)
    rec = read_recording(path, robot=pb.robot, degrees=True)
    assert rec.metadata["degrees_converted"] == list(pb.robot.joint_names)
    assert not any("degrees" in w for w in rec.warnings), rec.warnings
    demo = to_demonstration(rec, pb, y)
    np.testing.assert_allclose(demo.x, csv_demo.x, atol=1e-12)
    assert rec.q[0, -1] == pytest.approx(0.04)  # the finger: not converted


def test_a_bag_with_prefixed_joint_names_reads_them_as_the_robots(csv_demo, tmp_path) -> None:
    """A tf_prefix on every name (``z1_joint1`` for ``joint1``, here ``arm_panda_joint1``):
    read as the robot's joints as a CSV's columns are, with a warning (it was an error whose
    hint, --joints, cannot rename)."""
    pb, y, _ = reach()
    path = write_bag(tmp_path / "pre", "ros2-sqlite3", {TOPIC: _renamed(lambda n: "arm_" + n)})
    rec = read_bag(path, robot=pb.robot)
    assert rec.joint_names[: pb.robot.n] == pb.robot.joint_names
    assert rec.metadata["columns_renamed"]["arm_panda_joint1"] == "panda_joint1"
    assert any("read as the robot's joints" in w for w in rec.warnings), rec.warnings
    np.testing.assert_allclose(to_demonstration(rec, pb, y).x, csv_demo.x, atol=1e-12)
    typo = write_bag(tmp_path / "typo", "ros2-sqlite3", {TOPIC: _renamed(
        lambda n: n.replace("joint4", "jiont4"))})  # fmt: skip
    with pytest.raises(RecordingError) as err:
        read_bag(typo, robot=pb.robot)
    assert "joint_map" in str(err.value) and "panda_jiont4" in str(err.value), err.value
    assert "--joint-map panda_jiont4=panda_joint4" in err.value.cli_message(), err.value
    chosen = [*pb.robot.joint_names[:3], "panda_joint44", *pb.robot.joint_names[4:]]
    with pytest.raises(RecordingError) as err:  # names the caller chose: a typo of theirs
        read_bag(path, joints=chosen, robot=pb.robot)
    assert err.value.cli_message().endswith("choose them with ikkt import --joints"), err.value


def test_a_topic_given_without_its_slash_is_the_global_one(csv_demo, tmp_path) -> None:
    """``--topic joint_states`` (a relative name, as ``ros2 bag record joint_states`` takes it)
    is the bag's ``/joint_states``; a misspelt one names the close topic."""
    pb, _, _ = reach()
    path = write_bag(tmp_path / "rel", "ros2-sqlite3", {TOPIC: _messages()})
    rec = read_bag(path, topic="joint_states", robot=pb.robot)
    assert rec.metadata["topic"] == TOPIC
    with pytest.raises(
        RecordingError, match=r"no topic '/joint_state'.*did you mean '/joint_states'"
    ):
        read_bag(path, topic="/joint_state")
