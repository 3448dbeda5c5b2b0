"""Time stamps since the epoch are read exactly: their differences to the first stamp are taken
on the decimal text, before rounding to float64.

As float64, seconds since the epoch (~1.7e9 s) are 238 ns apart and nanoseconds (~1.7e18) 256
ns apart. A CSV time column of decimal seconds with nine digits (``1734512345.123456789``) was
parsed as float64 first: each stamp was off by up to 119 ns, the times (their differences to the
first) by up to 2.2e-7 s measured here, which at 1 rad/s is an error of 2e-7 rad in a moving
reading — above the resolution of a reading
printed to 1e-6 degrees (1.7e-8 rad). Integer stamps (ns, µs, ms, or ``sec`` + ``nanosec``) were
already read exactly, and so are bag stamps (rosbags' integer nanoseconds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ikkt.demos.recordings import read_csv, to_demonstration
from recording_data import EPOCH_NS, reach, truth, write_table

#: a polling loop's uneven sampling (7–13 ms), stamped in integer nanoseconds since the epoch
RNG = np.random.default_rng(22)
STAMPS = EPOCH_NS + np.cumsum(RNG.integers(7_000_000, 13_000_000, 240))
EXACT = (STAMPS - STAMPS[0]).astype(np.float64) * 1e-9


def _cells(kind: str) -> tuple[list[str], list[list[str]]]:
    """The time column(s) of the stamps written in ``kind``'s unit and digits."""
    ns = [int(v) for v in STAMPS]
    if kind == "ns":
        return ["stamp_ns"], [[str(v) for v in ns]]
    if kind == "s":
        return ["time"], [[f"{v // 10**9}.{v % 10**9:09d}" for v in ns]]
    if kind == "ms":
        return ["time_ms"], [[f"{v // 10**6}.{v % 10**6:06d}" for v in ns]]
    if kind == "sci":  # 1.734512345123456789e9 s
        return ["time"], [[f"{v // 10**18}.{v % 10**18:018d}e9" for v in ns]]
    return ["header.stamp.sec", "header.stamp.nanosec"], [
        [str(v // 10**9) for v in ns],
        [str(v % 10**9) for v in ns],
    ]


def _write(path: Path, kind: str, q: np.ndarray, joints: list[str]) -> Path:
    names, cols = _cells(kind)
    return write_table(path, [*names, *joints], [*cols, *q.T])


@pytest.mark.parametrize("kind", ["ns", "s", "ms", "sci", "pair"])
def test_epoch_stamps_are_read_exactly(kind: str, tmp_path: Path) -> None:
    q = np.linspace(0.0, 1.0, STAMPS.size)[:, None]
    rec = read_csv(_write(tmp_path / "rec.csv", kind, q, ["j1"]))
    # before: decimal seconds off by up to 2.2e-7 s, decimal milliseconds 1.5e-7 s
    np.testing.assert_allclose(rec.t, EXACT, rtol=0, atol=1e-12)
    assert rec.t_start == pytest.approx(STAMPS[0] * 1e-9, rel=1e-15)


def test_noise_free_epoch_stamps_import_to_the_same_motion_in_any_unit(tmp_path: Path) -> None:
    """A noise-free polling recording imported at its stamps: decimal seconds give the
    demonstration of integer nanoseconds (before: 9.4e-8 rad apart)."""
    pb, y, _ = reach()
    t = EXACT + 0.004  # the motion after the first recorded sample
    q = truth()(np.clip(t, 0.0, truth().x[-1]))
    joints = list(pb.robot.joint_names)
    demos = [
        to_demonstration(read_csv(_write(tmp_path / f"{k}.csv", k, q, joints)), pb, y)
        for k in ("ns", "s")
    ]
    assert demos[0].metadata["recording"]["timing"] == "stamps"
    np.testing.assert_allclose(demos[1].x, demos[0].x, rtol=0, atol=1e-12)


def test_decimal_comma_stamps_are_read_exactly(tmp_path: Path) -> None:
    names, cols = _cells("s")
    path = tmp_path / "rec.csv"
    q = np.linspace(0.0, 1.0, STAMPS.size)
    rows = [f"{c};{float(v)!r}".replace(".", ",") for c, v in zip(cols[0], q, strict=True)]
    path.write_text("\n".join(["time;j1", *rows]) + "\n", encoding="utf-8")
    np.testing.assert_allclose(read_csv(path).t, EXACT, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", ["ros2-mcap", "ros1"])
def test_bag_stamps_are_read_exactly(kind: str, tmp_path: Path) -> None:
    """rosbags' integer nanoseconds minus the first, then float (a guard: already so)."""
    pytest.importorskip("rosbags")
    from ikkt.demos.recordings import read_bag
    from recording_data import write_bag

    msgs = [(int(s) + 1000, int(s), ["j1"], [0.01 * i]) for i, s in enumerate(STAMPS)]
    rec = read_bag(write_bag(tmp_path / "rec", kind, {"/joint_states": msgs}))
    np.testing.assert_allclose(rec.t, EXACT, rtol=0, atol=1e-12)
