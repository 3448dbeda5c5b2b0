"""Property tests of the CSV reader: round trips of random tables, and damaged files.

A damaged file must give a :class:`RecordingError` naming the file (or still read), never
another exception.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ikkt
from ikkt.demos.recordings import RecordingError, read_csv, time_column_unit, to_demonstration
from recording_data import fmt, grid_motion, reach

#: IKKT_HYPOTHESIS_EXAMPLES=3000 for a long hunt; 60 keeps the suite fast
SETTINGS = settings(
    max_examples=int(os.environ.get("IKKT_HYPOTHESIS_EXAMPLES", "60")),
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

#: time header → the unit its values are written in (seconds per file unit)
TIME_HEADERS = {
    "time": 1.0,
    "t": 1.0,
    "time_s": 1.0,
    "time_ms": 1e-3,
    "Time [ms]": 1e-3,
    "timestamp": 1.0,
    "stamp_us": 1e-6,
    "elapsed (ns)": 1e-9,
}


def _not_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return True
    return False


joint_name = st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True).filter(
    lambda s: not time_column_unit(s)[0] and _not_number(s)
)


@st.composite
def tables(draw: st.DrawFn) -> dict:
    names = draw(st.lists(joint_name, min_size=1, max_size=4, unique=True))
    K = draw(st.integers(1, 25))
    start = draw(st.floats(-100, 1e4))
    steps = draw(st.lists(st.floats(1e-3, 1.0), min_size=K - 1, max_size=K - 1))
    t = start + np.concatenate([[0.0], np.cumsum(steps)])
    q = draw(st.lists(st.floats(-6, 6), min_size=K * len(names), max_size=K * len(names)))
    delim = draw(st.sampled_from([",", ";", "\t", " "]))
    return {
        "names": names,
        "t": t,
        "q": np.array(q).reshape(K, len(names)),
        "delim": delim,
        "comma": delim == ";" and draw(st.booleans()),
        "time": draw(st.sampled_from(sorted(TIME_HEADERS))),
    }


def _write(folder: str, tab: dict) -> tuple[Path, np.ndarray]:
    scale = TIME_HEADERS[tab["time"]]
    vals = tab["t"] / scale
    d = tab["delim"]
    head = d.join([tab["time"].replace(" ", "_") if d == " " else tab["time"], *tab["names"]])
    lines = [head] + [
        d.join(fmt(v, tab["comma"]) for v in (vals[i], *tab["q"][i])) for i in range(len(vals))
    ]
    path = Path(folder) / "rt.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path, vals


@SETTINGS
@given(tables())
def test_random_tables_round_trip(tab: dict) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path, vals = _write(folder, tab)
        if np.any(np.diff(vals) <= 0):  # rounding of t/scale can merge two times
            return
        rec = read_csv(path)
    scale = TIME_HEADERS[tab["time"]]
    assert rec.joint_names == tuple(tab["names"])
    np.testing.assert_array_equal(rec.q, tab["q"])
    # the reader subtracts the first stamp exactly (on the text): an ulp from float's a − b
    np.testing.assert_allclose(
        rec.t, (vals - vals[0]) * scale, rtol=1e-15, atol=1e-12 * abs(vals[0] * scale) + 1e-15
    )
    assert rec.t_start == vals[0] * scale and rec.ignored_columns == () and rec.warnings == []


def _good_file() -> bytes:
    pb = reach()[0]
    t, X = grid_motion()
    lines = [",".join(["time", *pb.robot.joint_names])]
    lines += [",".join(fmt(v) for v in (t[i], *X[i])) for i in range(0, 101, 10)]
    return ("\n".join(lines) + "\n").encode()


GOOD = None
PIECES = [b",", b";", b"\t", b" ", b"\n", b"x", b"#", b"\xff", b"\xc3", b"-", b"e", b"1", b".", b""]


@SETTINGS
@given(st.lists(st.tuples(st.floats(0, 1), st.sampled_from(PIECES), st.booleans()), max_size=6))
def test_damaged_files_give_named_errors_only(edits: list) -> None:
    global GOOD
    GOOD = GOOD or _good_file()
    data = bytearray(GOOD)
    for where, piece, replace in edits:
        i = int(where * (len(data) - 1)) if data else 0
        data[i : i + (1 if replace else 0)] = piece
    pb = reach()[0]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "damaged.csv"
        path.write_bytes(bytes(data))
        try:
            rec = read_csv(path)
            to_demonstration(rec, pb)
        except RecordingError as exc:
            assert str(path) in str(exc)
        except ikkt.IkktError as exc:  # pragma: no cover - would be a finding
            raise AssertionError(f"{type(exc).__name__} instead of RecordingError: {exc}") from exc


@SETTINGS
@given(st.integers(0, 6), st.sampled_from(["rename", "delete", "blank", "duplicate"]), joint_name)
def test_header_mutations_name_the_column(j: int, how: str, suffix: str) -> None:
    pb = reach()[0]
    names = list(pb.robot.joint_names)
    t, X = grid_motion()
    cols = [t, *X.T]
    head = ["time", *names]
    target = names[j]
    if how == "rename":
        head[j + 1] = f"{target}_{suffix}"
    elif how == "delete":
        del head[j + 1], cols[j + 1]
    elif how == "blank":
        head[j + 1] = ""
    else:
        head[j + 1] = names[(j + 1) % 7]
        target = names[(j + 1) % 7]
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mutated.csv"
        lines = [",".join(head)] + [",".join(fmt(c[i]) for c in cols) for i in range(len(t))]
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        try:
            read_csv(path, robot=pb.robot)
        except RecordingError as exc:
            msg = str(exc)
            assert str(path) in msg
            assert (f"column {j + 2}" in msg) if how == "blank" else (repr(target) in msg), msg
        else:
            raise AssertionError(f"{how} of {target!r} was not reported")
