"""``rostopic echo -p /joint_states`` CSV (ROS 1's way of getting a bag's topic into a table).

Its joint positions sit in ``field.position<i>`` with the names in ``field.name<i>``, ordered
per message; before this release the reader found no column named like the robot's joints and
refused the file ("missing joint"), unless each was renamed by hand — which silently mixed up
joints wherever a driver reordered its names. Now the table is read as a bag's messages are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ikkt.demos.recordings import read_csv, read_recording, to_demonstration
from recording_data import EPOCH_NS, GRIPPER, TAU, T, grid_motion, jittered_times, reach
from recording_data import write_table as write_csv


def _stamps() -> list[int]:
    return [EPOCH_NS + int(round(v * 1e9)) for v in jittered_times(T + 1, TAU, seed=11)]


def _echoed(path: Path, zero_stamps: bool = False, nan_at: int | None = None) -> Path:
    """The reference motion as ``rostopic echo -p`` writes it: names shuffled per message,
    a gripper, velocities and efforts, the receive time 1 ms after the stamp."""
    pb, _, _ = reach()
    _, X = grid_motion()
    names = [*pb.robot.joint_names, GRIPPER]
    m = len(names)
    rng = np.random.default_rng(5)
    header = ["%time", "field.header.seq", "field.header.stamp", "field.header.frame_id"]
    header += [f"field.name{i}" for i in range(m)] + [f"field.position{i}" for i in range(m)]
    header += [f"field.velocity{i}" for i in range(m)] + [f"field.effort{i}" for i in range(m)]
    rows = []
    for k, stamp in enumerate(_stamps()):
        order = rng.permutation(m)
        pos = [*X[k], 0.04]
        if nan_at == k:
            pos[0] = float("nan")
        rows.append(
            [stamp + 1_000_000, k, 0 if zero_stamps else stamp, ""]
            + [names[i] for i in order]
            + [pos[i] for i in order]
            + [0.0] * m
            + [0.0] * m
        )
    return write_csv(path, header, list(zip(*rows, strict=True)))


@pytest.fixture(scope="module")
def plain(tmp_path_factory: pytest.TempPathFactory):
    """The same motion as a plain CSV (ns stamps, one column per joint)."""
    pb, y, _ = reach()
    _, X = grid_motion()
    cols = [_stamps(), *X.T, np.full(T + 1, 0.04)]
    path = write_csv(
        tmp_path_factory.mktemp("plain") / "same.csv",
        ["timestamp", *pb.robot.joint_names, GRIPPER],
        cols,
    )
    return to_demonstration(read_recording(path), pb, y)


def test_an_echoed_joint_state_table_reads_as_the_bag_would(plain, tmp_path: Path) -> None:
    pb, y, _ = reach()
    rec = read_csv(_echoed(tmp_path / "echo.csv"), robot=pb.robot)
    assert rec.joint_names[: pb.n] == pb.robot.joint_names
    assert rec.metadata["format"] == "csv (rostopic echo -p)"
    assert rec.metadata["time_column"] == "header.stamp"
    assert "field.velocity0" in rec.ignored_columns and "%time" in rec.ignored_columns
    demo = to_demonstration(rec, pb, y)
    np.testing.assert_allclose(demo.x, plain.x, atol=1e-12)
    # without a robot: every joint named in the messages, in the first message's order
    assert set(read_csv(tmp_path / "echo.csv").joint_names) == {*pb.robot.joint_names, GRIPPER}


def test_messages_without_stamps_use_the_receive_time(plain, tmp_path: Path) -> None:
    pb, y, _ = reach()
    rec = read_csv(_echoed(tmp_path / "nostamp.csv", zero_stamps=True), robot=pb.robot)
    assert rec.metadata["time_column"] == "%time"
    assert any("the receive time %time is used" in w for w in rec.warnings)
    np.testing.assert_allclose(to_demonstration(rec, pb, y).x, plain.x, atol=1e-12)


def test_a_nan_position_in_an_echoed_table_is_a_sample_not_recorded(tmp_path: Path) -> None:
    pb, y, _ = reach()
    rec = read_csv(_echoed(tmp_path / "nan.csv", nan_at=9), robot=pb.robot)
    assert rec.K == T and any("left out 1 of" in w for w in rec.warnings)
    assert to_demonstration(rec, pb, y).metadata["recording"]["lost_samples"] == 1


def test_namespaced_columns_are_read_as_the_robots_joints(plain, tmp_path: Path) -> None:
    """Columns named with a namespace or a path (``arm/panda_joint1``, PlotJuggler's
    ``/joint_states/panda_joint1/position`` beside ``…/velocity``) are the robot's joints when
    exactly one position-like column has the joint's name as a part; several candidates are an
    error naming them."""
    from ikkt.demos.recordings import RecordingError

    pb, y, _ = reach()
    _, X = grid_motion()
    J = pb.robot.joint_names
    head = ["timestamp", *(f"/joint_states/{j}/position" for j in J)]
    head += [f"/joint_states/{j}/velocity" for j in J]
    cols = [_stamps(), *X.T, *np.zeros_like(X).T]
    rec = read_csv(write_csv(tmp_path / "pj.csv", head, cols), robot=pb.robot)
    assert rec.joint_names[: pb.n] == J
    assert rec.metadata["columns_renamed"][f"/joint_states/{J[0]}/position"] == J[0]
    assert any("columns read as the robot's joints" in w for w in rec.warnings)
    np.testing.assert_allclose(to_demonstration(rec, pb, y).x, plain.x, atol=1e-12)
    both = ["timestamp", *(f"left/{j}" for j in J), *(f"right/{j}" for j in J)]
    path = write_csv(tmp_path / "two.csv", both, [_stamps(), *X.T, *X.T])
    with pytest.raises(RecordingError, match=rf"joint '{J[0]}' could be any of the columns"):
        read_csv(path, robot=pb.robot)
    # named columns are read by their names (joints= chooses), without renaming
    assert read_csv(path, joints=[f"left/{j}" for j in J]).joint_names[0] == f"left/{J[0]}"
