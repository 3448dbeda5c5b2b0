"""CSV recordings → Demonstration: every variant imports to the same demonstration as a clean CSV.

The reference is a Panda reach solved by ikkt at 50 Hz (tests/recording_data.py). Where the
recorded samples lie on the problem's grid the import is exact (1e-9); elsewhere the error is
bounded by the interpolation error Δ²/8·max|ẍ| of the stated sampling step Δ.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.demos.recordings import (
    Recording,
    RecordingError,
    interpolation_matrix,
    read_csv,
    read_recording,
    split_motions,
    to_demonstration,
)
from ikkt.errors import DegreesError, TimeUnitError
from recording_data import (
    EPOCH_NS,
    GRIPPER,
    TAU,
    T,
    fmt,
    grid_motion,
    jittered_times,
    reach,
    truth,
    write_table,
)

EXACT = 1e-9


@pytest.fixture(scope="module")
def ref(tmp_path_factory: pytest.TempPathFactory) -> ikkt.Demonstration:
    """The clean CSV (ikkt's own to_csv: x_1..x_T, time τ..Tτ) imported."""
    pb, y, sol = reach()
    demo = ikkt.Demonstration.from_solution(pb, sol, y)
    path = demo.to_csv(tmp_path_factory.mktemp("clean") / "clean.csv")
    out = to_demonstration(read_csv(path), pb, y)
    np.testing.assert_allclose(out.x, sol.x, rtol=0, atol=1e-12)
    assert out.prefix is not None
    np.testing.assert_array_equal(out.prefix, sol.prefix)
    assert out.metadata["recording"]["start"] == "x1 after problem.x0"
    return out


def names() -> list[str]:
    return list(reach()[0].robot.joint_names)


def _variant(kind: str, tmp: Path) -> tuple[Path, dict]:
    """Write one CSV variant of the reference motion; returns (path, read_csv kwargs)."""
    t, X = grid_motion()
    cols = [X[:, j] for j in range(X.shape[1])]
    J = names()
    if kind == "x0_included":
        return write_table(tmp / "a.csv", ["time", *J], [t, *cols]), {}
    if kind == "jitter_0.5ms":
        return write_table(tmp / "a.csv", ["t", *J], [jittered_times(T + 1, TAU), *cols]), {}
    if kind == "time_ms":
        return write_table(tmp / "a.csv", ["time_ms", *J], [t * 1e3, *cols]), {}
    if kind == "time_bracket_ms":
        return write_table(tmp / "a.csv", ["Time [ms]", *J], [t * 1e3 + 5e5, *cols]), {}
    if kind == "timestamp_epoch_ns":
        ns = [EPOCH_NS + int(round(v * 1e9)) for v in jittered_times(T + 1, TAU, seed=3)]
        return write_table(tmp / "a.csv", ["timestamp", *J], [ns, *cols]), {}
    if kind == "sec_nanosec":
        ns = [EPOCH_NS + int(round(v * 1e9)) for v in t]
        sec, nsec = [v // 10**9 for v in ns], [v % 10**9 for v in ns]
        head = ["header.stamp.sec", "header.stamp.nanosec", *J]
        return write_table(tmp / "a.csv", head, [sec, nsec, *cols]), {}
    if kind == "semicolon_decimal_comma":
        return write_table(tmp / "a.csv", ["time", *J], [t, *cols], ";", decimal_comma=True), {}
    if kind == "tab":
        return write_table(tmp / "a.tsv", ["time", *J], [t, *cols], "\t"), {}
    if kind == "whitespace":
        return write_table(tmp / "a.txt", ["time", *J], [t, *cols], "  "), {}
    if kind == "numpy_savetxt":
        path = tmp / "a.csv"
        np.savetxt(path, np.column_stack([t, X]), delimiter=",", header=",".join(["time", *J]))
        return path, {}
    if kind == "extra_columns_shuffled":
        grip = np.full(T + 1, 0.04)
        head = [J[3], "phase", GRIPPER, *J[:3], "time", *J[4:]]
        data = [cols[3], ["reach"] * (T + 1), grip, *cols[:3], t, *cols[4:]]
        return write_table(tmp / "a.csv", head, data), {}
    if kind == "rest_before_and_after":
        n0, n1 = 25, 20
        tt = 1000.0 + np.arange(T + 1 + n0 + n1) * TAU
        XX = np.vstack([np.tile(X[0], (n0, 1)), X, np.tile(X[-1], (n1, 1))])
        return write_table(tmp / "a.csv", ["time", *J], [tt, *XX.T]), {}
    if kind == "degrees":
        return write_table(tmp / "a.csv", ["time", *J], [t, *np.rad2deg(X).T]), {"degrees": True}
    raise AssertionError(kind)


VARIANTS = [
    "x0_included",
    "jitter_0.5ms",
    "time_ms",
    "time_bracket_ms",
    "timestamp_epoch_ns",
    "sec_nanosec",
    "semicolon_decimal_comma",
    "tab",
    "whitespace",
    "numpy_savetxt",
    "extra_columns_shuffled",
    "rest_before_and_after",
    "degrees",
]


@pytest.mark.parametrize("kind", VARIANTS)
def test_csv_variant_imports_to_the_clean_demonstration(kind: str, ref, tmp_path) -> None:
    pb, y, _ = reach()
    path, kw = _variant(kind, tmp_path)
    rec = read_recording(path, **kw)
    demo = to_demonstration(rec, pb, y)
    demo.check(pb)
    np.testing.assert_allclose(demo.x, ref.x, rtol=0, atol=EXACT)
    np.testing.assert_allclose(demo.prefix, ref.prefix, rtol=0, atol=EXACT)
    assert demo.tau == pb.tau and demo.joint_names == pb.robot.joint_names
    meta = demo.metadata["recording"]
    assert meta["source"] == str(path) and meta["time_scale"] == pytest.approx(1, abs=1e-3)
    if kind == "extra_columns_shuffled":
        assert set(rec.ignored_columns) == {"phase"}  # text column: not a joint
        assert meta["ignored_joints"] == [GRIPPER]
        # the Panda model locks its fingers closed (0 m); the recording has them at 0.04 m
        (w,) = meta["warnings"]
        assert f"joint {GRIPPER} is locked at 0 " in w and "a difference of 0.04" in w, w
    else:
        assert not meta["warnings"], meta["warnings"]
    if kind == "rest_before_and_after":
        assert (meta["trimmed_start"], meta["trimmed_end"]) == (25, 20)
        assert meta["start"] == "task's x0 (the leading rest's mean of 13 samples equals it)"
        assert meta["trim"].startswith("rest ends where a joint leaves it by more than")
    else:
        assert meta["trim"].startswith("kept: the recording spans the horizon"), meta["trim"]
    if kind == "jitter_0.5ms":
        assert meta["timing"] == "uniform" and 2e-4 < meta["jitter_s"] <= 1e-3


def test_robot_selects_joint_columns_and_reports_the_rest(tmp_path) -> None:
    path, _ = _variant("extra_columns_shuffled", tmp_path)
    rec = read_csv(path, robot=reach()[0].robot)
    # the robot's joints, then the columns of joints it locks (to_demonstration checks them)
    assert rec.joint_names == (*names(), GRIPPER)
    assert set(rec.ignored_columns) == {"phase"}
    rec2 = read_csv(path, joints=[names()[2], GRIPPER])
    assert rec2.joint_names == (names()[2], GRIPPER) and rec2.q[0, 1] == 0.04


def test_degrees_without_the_flag_warn(tmp_path, caplog) -> None:
    pb, y, _ = reach()
    path, _ = _variant("degrees", tmp_path)
    with caplog.at_level(logging.WARNING, logger="ikkt.demos.recordings"):
        rec = read_csv(path)
    assert any("degrees=True" in w and "panda_joint4" in w for w in rec.warnings)
    assert any("degrees=True" in r.getMessage() for r in caplog.records)
    demo = to_demonstration(rec, pb, y, duration="scale")
    assert any("degrees" in w for w in demo.metadata["recording"]["warnings"])
    assert read_csv(path, degrees=True).warnings == []


def _degrees_said(records) -> list[str]:
    return [
        r.getMessage()
        for r in records
        if isinstance(r.args, tuple) and any(isinstance(a, DegreesError) for a in r.args)
    ]


def test_the_degrees_warning_is_said_once_by_the_reader_not_again(tmp_path, caplog) -> None:
    """The reader's degrees warning is a fact of the recording (its kind), not a phrase: the
    conversion, which checks the same values in the robot's order, does not say it again,
    whatever the reader's words, nor for a motion split from the recording."""
    pb, y, _ = reach()
    path, _ = _variant("degrees", tmp_path)
    with caplog.at_level(logging.WARNING, logger="ikkt.demos.recordings"):
        rec = read_csv(path)
        assert rec.warned(DegreesError) and not rec.warned(TimeUnitError)
        to_demonstration(rec, pb, y, duration="scale")
    assert len(_degrees_said(caplog.records)) == 1, caplog.records
    # a reader of one's own that words it otherwise: the kind says it, not the words
    own = Recording(rec.t, rec.q, rec.joint_names, source="own.csv")
    own.warn(DegreesError("own.csv: these are in °"))
    for piece in (own, *split_motions(own)[:1]):
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="ikkt.demos.recordings"):
            demo = to_demonstration(piece, pb, y, duration="scale")
        assert _degrees_said(caplog.records) == [], caplog.records
        assert demo.metadata["recording"]["warnings"][0] == "own.csv: these are in °"
    # a recording nobody warned about: the conversion says it
    bare = Recording(rec.t, rec.q, rec.joint_names, source="bare.csv")
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="ikkt.demos.recordings"):
        to_demonstration(bare, pb, y, duration="scale")
    assert len(_degrees_said(caplog.records)) == 1


def test_20hz_recording_for_a_50hz_problem(ref, tmp_path) -> None:
    """Samples every 0.05 s: exact where they meet the grid (every 0.1 s), else within Δ²/8·|ẍ|.

    The continuous truth here is a cubic spline, which favours method="cubic"; the unbiased
    comparison (analytic motion) is benchmarks/bench_recordings.py.
    """
    pb, y, _ = reach()
    s = truth()
    t = np.arange(41) * 0.05
    path = write_table(tmp_path / "slow.csv", ["time", *names()], [t, *s(t).T])
    rec = read_csv(path)
    auto = to_demonstration(rec, pb, y)  # no start= or resample() needed
    assert auto.metadata["recording"]["method"] == "cubic"  # coarser than the grid
    lin = to_demonstration(rec, pb, y, method="linear")
    cub = to_demonstration(rec, pb, y, method="cubic")
    np.testing.assert_array_equal(auto.x, cub.x)
    for d in (lin, cub):
        np.testing.assert_allclose(d.x[4::5], ref.x[4::5], rtol=0, atol=EXACT)  # t = 0.1 s, ...
    acc = float(np.max(np.abs(s(np.linspace(0, 2, 4001), 2))))
    bound = 0.05**2 / 8 * acc
    err_lin = float(np.max(np.abs(lin.x - ref.x)))
    err_cub = float(np.max(np.abs(cub.x - ref.x)))
    assert 0 < err_lin <= bound * 1.001
    assert err_cub < err_lin / 4
    assert any("method='cubic'" in w for w in lin.metadata["recording"]["warnings"])
    assert not cub.metadata["recording"]["warnings"]


def test_a_sparse_recording_records_where_its_samples_lie(ref, tmp_path) -> None:
    """A recording with fewer samples than the grid records ``sample_steps`` (the kept samples'
    grid positions, 0 = x₀), and the import's interpolation matrix at them turns the samples
    into the grid values (robust learning recovers the samples this way); a dense one not."""
    pb, y, _ = reach()
    t = np.arange(41) * 0.05
    q = truth()(t)
    demo = to_demonstration(read_csv(write_table(tmp_path / "slow.csv", ["time", *names()],
                                                 [t, *q.T])), pb, y)  # fmt: skip
    meta = demo.metadata["recording"]
    kept = q[meta["trimmed_start"] : q.shape[0] - meta["trimmed_end"]]
    steps = np.asarray(meta["sample_steps"])
    np.testing.assert_allclose(steps, np.linspace(0, pb.T, kept.shape[0]), rtol=0, atol=1e-9)
    A = interpolation_matrix(steps, np.arange(pb.T + 1.0), meta["method"])
    np.testing.assert_allclose(A @ kept, np.vstack([demo.prefix[-1], demo.x]), atol=EXACT)
    assert "sample_steps" not in ref.metadata["recording"]  # one sample per grid step


def test_auto_method_is_linear_for_dense_recordings(ref, tmp_path) -> None:
    """A 200 Hz recording (4 samples per grid step) is interpolated linearly."""
    pb, y, _ = reach()
    t = np.arange(401) * 0.005 + 0.0013
    t[0], t[-1] = 0.0, 2.0
    path = write_table(tmp_path / "dense.csv", ["time", *names()], [t, *truth()(t).T])
    demo = to_demonstration(read_csv(path), pb, y)
    assert demo.metadata["recording"]["method"] == "linear"
    acc = float(np.max(np.abs(truth()(np.linspace(0, 2, 4001), 2))))
    assert np.max(np.abs(demo.x - ref.x)) <= np.max(np.diff(t)) ** 2 / 8 * acc


def test_irregular_sampling_uses_the_stamps(ref, tmp_path) -> None:
    pb, y, _ = reach()
    rng = np.random.default_rng(7)
    steps = rng.uniform(0.01, 0.03, 200)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    t = t[t < 2.0 - 0.005]
    t = np.append(t, 2.0)
    path = write_table(tmp_path / "irr.csv", ["time", *names()], [t, *truth()(t).T])
    demo = to_demonstration(read_csv(path), pb, y)
    assert demo.metadata["recording"]["timing"] == "stamps"
    acc = float(np.max(np.abs(truth()(np.linspace(0, 2, 4001), 2))))
    assert np.max(np.abs(demo.x - ref.x)) <= np.max(np.diff(t)) ** 2 / 8 * acc


def test_duration_mismatch_scales_with_a_warning_or_errors(ref, tmp_path) -> None:
    pb, y, _ = reach()
    t, X = grid_motion()
    path = write_table(tmp_path / "fast.csv", ["time", *names()], [0.8 * t, *X.T])
    rec = read_csv(path)
    demo = to_demonstration(rec, pb, y)
    np.testing.assert_allclose(demo.x, ref.x, rtol=0, atol=EXACT)
    meta = demo.metadata["recording"]
    assert meta["time_scale"] == pytest.approx(1.25)
    assert any("time-scaled by 1.25" in w for w in meta["warnings"])
    with pytest.raises(RecordingError, match=r"fast\.csv.*1\.6 s.*2 s.*T = 80"):
        to_demonstration(rec, pb, y, duration="error")


def test_recording_cut_while_moving_extrapolates_the_prefix(tmp_path) -> None:
    _, _, sol = reach()
    pb70, y70, _ = reach(70, 70 * TAU)
    X = sol.x[29:]  # x_30..x_100, moving at the first row
    path = write_table(tmp_path / "cut.csv", ["time", *names()], [np.arange(71) * TAU, *X.T])
    rec = read_csv(path)
    rest = to_demonstration(rec, pb70, y70)
    assert any("prefix='extrapolate'" in w for w in rest.metadata["recording"]["warnings"])
    np.testing.assert_allclose(rest.prefix, np.tile(X[0], (2, 1)), atol=EXACT)
    moving = to_demonstration(rec, pb70, y70, prefix="extrapolate")
    np.testing.assert_allclose(moving.x, X[1:], atol=EXACT)
    np.testing.assert_allclose(moving.prefix, [2 * X[0] - X[1], X[0]], atol=EXACT)


def test_joint_names_mapped_or_missing(tmp_path) -> None:
    pb, y, _ = reach()
    t, X = grid_motion()
    short = [j.replace("panda_", "") for j in names()]
    path = write_table(tmp_path / "short.csv", ["time", *short], [t, *X.T])
    rec = read_csv(path)
    with pytest.raises(RecordingError, match=r"short\.csv.*'panda_joint1'.*joint_map") as err:
        to_demonstration(rec, pb, y)
    assert err.value.column == "panda_joint1" and err.value.path == str(path)
    demo = to_demonstration(rec, pb, y, joint_map=dict(zip(short, names(), strict=True)))
    np.testing.assert_allclose(demo.x, reach()[2].x, atol=EXACT)


def test_continuous_joint_wrapping_is_unwrapped() -> None:
    robot = ikkt.robots.pr2_right_arm()
    pb = ikkt.MotionProblem(robot, T=20, tau=0.05)
    j = int(np.flatnonzero(robot.continuous)[0])
    t = np.arange(21) * 0.05
    q = np.tile(pb.x0, (21, 1))
    q[:, j] = 3.0 + 0.02 * np.arange(21)  # passes π
    wrapped = q.copy()
    wrapped[:, j] = (q[:, j] + math.pi) % (2 * math.pi) - math.pi
    rec = Recording(t, wrapped, robot.joint_names, source="wrap.csv")
    demo = to_demonstration(rec, pb, includes_start=True)
    np.testing.assert_allclose(demo.x[:, j], q[1:, j], atol=1e-12)
    assert any("unwrapped" in w for w in demo.metadata["recording"]["warnings"])


def test_repeated_rows_are_dropped_with_a_warning(ref, tmp_path) -> None:
    pb, y, _ = reach()
    t, X = grid_motion()
    t2, X2 = np.insert(t, 10, t[10]), np.insert(X, 10, X[10], axis=0)
    path = write_table(tmp_path / "dup.csv", ["time", *names()], [t2, *X2.T])
    rec = read_csv(path)
    assert rec.K == T + 1 and any("repeated" in w for w in rec.warnings)
    np.testing.assert_allclose(to_demonstration(rec, pb, y).x, ref.x, atol=EXACT)


def test_rate_for_a_file_without_time(ref, tmp_path) -> None:
    pb, y, _ = reach()
    _, X = grid_motion()
    path = write_table(tmp_path / "notime.csv", names(), list(X.T))
    with pytest.raises(RecordingError, match=r"notime\.csv.*no time column.*rate="):
        read_csv(path)
    demo = to_demonstration(read_csv(path, rate=50), pb, y)
    np.testing.assert_allclose(demo.x, ref.x, atol=EXACT)


# ------------------------------------------------------------------------------ bad input
def _good_lines() -> list[str]:
    t, X = grid_motion()
    return [",".join(["time", *names()])] + [
        ",".join(fmt(v) for v in (t[i], *X[i])) for i in range(6)
    ]


def _bad(kind: str) -> tuple[bytes, list[str], dict]:
    """(file bytes, substrings the message must hold besides the file name, read kwargs)."""
    L = _good_lines()
    J = names()

    def cells(i: int) -> list[str]:
        return L[i].split(",")

    def with_cell(i: int, c: int, v: str) -> str:
        r = cells(i)
        r[c] = v
        return ",".join(r)

    text = "\n".join
    cases: dict[str, tuple[str | bytes, list[str], dict]] = {
        "empty": ("", ["empty"], {}),
        "only_comments": ("# nothing\n# here\n", ["empty"], {}),
        "no_header": (text(L[1:]), ["line 1", "header"], {}),
        "header_only": (L[0], ["no data rows"], {}),
        "nan_cell": (
            text([*L[:3], with_cell(3, 3, "nan"), *L[4:]]),
            ["line 4", repr(J[2])],
            {"empty_cells": "error"},
        ),
        "empty_cell": (
            text([*L[:3], with_cell(3, 3, ""), *L[4:]]),
            ["line 4", repr(J[2])],
            {"empty_cells": "error"},
        ),
        # a joint column used (the robot's) with a text cell; without robot= or joints= it is
        # left out with a warning (test_import_audit.py)
        "text_cell": (
            text([*L[:2], with_cell(2, 5, "oops"), *L[3:]]),
            ["line 3", repr(J[4]), "'oops' is not a number"],
            {"robot": True},
        ),
        "time_backwards": (text([L[0], L[1], L[3], L[2], *L[4:]]), ["backwards", "line 4"], {}),
        "same_time": (text([*L[:3], with_cell(3, 0, cells(2)[0]), *L[4:]]), ["same time"], {}),
        "short_row": (text([*L[:3], ",".join(cells(3)[:-1]), *L[4:]]), ["line 4 has 7"], {}),
        "duplicate_name": (text([L[0].replace(J[1], J[0]), *L[1:]]), [repr(J[0]), "more than"], {}),
        "blank_name": (text([L[0].replace(J[1], ""), *L[1:]]), ["column 3", "no name"], {}),
        "no_time": (text([L[0].replace("time", "clock"), *L[1:]]), ["no time column"], {}),
        "two_times": (text([L[0].replace(J[0], "t_ms"), *L[1:]]), ["several", "'t_ms'"], {}),
        "missing_joint": (
            text([L[0].replace(J[6], "elbow"), *L[1:]]),
            [repr(J[6]), "panda"],
            {"robot": True},
        ),
        "joints_missing": (text(L), ["'wrist'"], {"joints": ["wrist"]}),
        "bad_unit": (text(L), ["time_unit", "'min'"], {"time_unit": "min"}),
        "time_nan": (text([*L[:2], with_cell(2, 0, "nan"), *L[3:]]), ["line 3", "'time'"], {}),
    }
    if kind == "non_utf8":
        raw = (text(L[:2]) + "\n").encode() + "Gelenk_ß,".encode("latin-1") + text(L[2:]).encode()
        return raw, ["line 3", "UTF-8", "0xdf"], {}
    content, must, kw = cases[kind]
    data = content.encode() if isinstance(content, str) else content
    return data, must, kw


BAD = [
    "empty",
    "only_comments",
    "no_header",
    "header_only",
    "nan_cell",
    "empty_cell",
    "text_cell",
    "time_backwards",
    "same_time",
    "short_row",
    "duplicate_name",
    "blank_name",
    "no_time",
    "two_times",
    "missing_joint",
    "joints_missing",
    "bad_unit",
    "time_nan",
    "non_utf8",
]


@pytest.mark.parametrize("kind", BAD)
def test_bad_csv_raises_a_named_error(kind: str, tmp_path) -> None:
    data, must, kw = _bad(kind)
    path = tmp_path / f"bad_{kind}.csv"
    path.write_bytes(data)
    if kw.get("robot"):
        kw = {**kw, "robot": reach()[0].robot}
    with pytest.raises(RecordingError) as err:
        read_recording(path, **kw)
    msg = str(err.value)
    assert str(path) in msg
    for m in must:
        assert m in msg, (m, msg)
    assert isinstance(err.value, ikkt.IkktError) and isinstance(err.value, ikkt.DemonstrationError)


def test_paths_that_are_not_recordings(tmp_path) -> None:
    for name, must in (("demo.npz", "Demonstration.load"), ("x.json", "unknown recording")):
        (tmp_path / name).write_text("{}")
        with pytest.raises(RecordingError, match=must):
            read_recording(tmp_path / name)
    with pytest.raises(RecordingError, match=r"missing\.csv: no such file"):
        read_recording(tmp_path / "missing.csv")
    (tmp_path / "a.csv").write_text("time,j\n0,1\n1,2\n")
    with pytest.raises(RecordingError, match=r"\['topic'\] do not apply to CSV"):
        read_recording(tmp_path / "a.csv", topic="/joint_states")


def test_no_motion_and_too_few_samples(tmp_path) -> None:
    pb, _, _ = reach()
    still = Recording(np.arange(5) * 0.1, np.tile(pb.x0, (5, 1)), names(), source="still.csv")
    with pytest.raises(RecordingError, match=r"still\.csv: no joint moves.*trim_rest=False"):
        to_demonstration(still, pb)
    demo = to_demonstration(still, pb, trim_rest=False)
    np.testing.assert_allclose(demo.x, np.tile(pb.x0, (T, 1)))
    one = Recording([0.0], pb.x0[None], names(), source="one.csv")
    with pytest.raises(RecordingError, match=r"one\.csv: 1 sample"):
        to_demonstration(one, pb)
    with pytest.raises(ikkt.InvalidInputError, match="method"):
        to_demonstration(still, pb, method="quadratic")  # type: ignore[arg-type]
    with pytest.raises(RecordingError, match=r"r\.csv: times must strictly increase"):
        Recording([0.0, 0.2, 0.1], np.zeros((3, 1)), ["j"], source="r.csv")
