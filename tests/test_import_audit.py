"""``ikkt import`` / ``ikkt inspect`` on the recordings of a user audit (a UR10 logger's CSVs,
here a Panda reach written the same ways): columns the import does not use block nothing, the
reader reads only the mapped joints, a wrong time unit, ``-o X.npz`` with several recordings
and demonstrations inside a constraint are refused or named, and the messages say what is so.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ikkt.cli import main
from ikkt.demos.recordings import RecordingError, read_csv
from ikkt.task import load_task
from test_cli_workflow import TASK, THETA

J = [f"panda_joint{i}" for i in range(1, 8)]
OWN = [f"a{i}" for i in range(1, 8)]  # the logger's own names for them
MAP = ",".join(f"{o}={j}" for o, j in zip(OWN, J, strict=True))


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The reach simulated at 50 Hz (time in ms) for scenes a and b."""
    d = tmp_path_factory.mktemp("audit")
    (d / "task.toml").write_text(TASK)
    (d / "scenes.toml").write_text(
        "[scenes.a]\ntarget = [0.45, 0.25, 0.35]\n[scenes.b]\ntarget = [0.5, 0.0, 0.3]\n"
        "height = 0.3\n"
    )
    theta = ",".join(f"{k}={v}" for k, v in THETA.items())
    argv = ["simulate", str(d / "task.toml"), "--env", str(d / "scenes.toml"), "--theta", theta]
    assert main([*argv, "--rate", "50", "--time-unit", "ms", "-o", str(d / "rec")]) == 0
    return d


def _rows(folder: Path, scene: str = "a") -> tuple[list[str], list[list[str]]]:
    lines = (folder / "rec" / f"{scene}.csv").read_text().split()
    return lines[0].split(","), [line.split(",") for line in lines[1:]]


def _logger_csv(folder: Path, name: str, status: list[str], force: list[str]) -> Path:
    """The recording with the logger's joint names and a ``status`` and ``tcp_force`` column."""
    head, rows = _rows(folder)
    out = [",".join(["time_ms", *OWN, "status", "tcp_force"])]
    out += [",".join([*r, s, f]) for r, s, f in zip(rows, status, force, strict=True)]
    path = folder / f"{name}.csv"
    path.write_text("\n".join(out) + "\n")
    return path


def _import(folder: Path, *argv: str, out: str = "demos") -> list[str]:
    return ["import", *argv, "--task", str(folder / "task.toml"), "-o", str(folder / out)]


def test_a_status_column_of_numbers_and_text_blocks_nothing(folder: Path, capsys) -> None:
    """``status`` holding ``0`` and ``MOVING`` refused the import and the inspect ("line 12,
    column 'status': 'MOVING' is not a number ... --joints"), whatever columns were read;
    now only a column that is read is parsed."""
    k = len(_rows(folder)[1])
    status = ["0" if i < 10 else "MOVING" for i in range(k)]
    path = _logger_csv(folder, "status", status, ["2.0"] * k)
    code, out, err = run(capsys, *_import(folder, str(path), "--joint-map", MAP))
    assert code == 0 and "is not a number" not in out + err, err
    assert "ignored: status, tcp_force" in out, out
    code, out, err = run(capsys, "inspect", str(path))
    assert code == 0 and "ignored columns: status" in out, err
    assert "'status' (line 12: 'MOVING') hold numbers and text: not read as joints" in out
    # read, it is an error naming its first text cell
    with pytest.raises(RecordingError, match=r"line 12, column 'status': 'MOVING' is not a num"):
        read_csv(path, joints=["a1", "status"])
    # a text column with one 'nan' (pandas' missing label) is text, as without it
    status[5] = "nan"
    path = _logger_csv(folder, "status_nan", ["IDLE" if s == "0" else s for s in status], ["2"] * k)
    rec = read_csv(path)
    assert "status" in rec.ignored_columns and not rec.warnings, rec.warnings
    with pytest.raises(RecordingError, match=r"column 'status' holds text.*line 2: 'IDLE'"):
        read_csv(path, joints=["status"])


def test_a_nan_in_a_column_not_mapped_drops_no_sample(folder: Path, capsys) -> None:
    """With --joint-map the reader read every numeric column as a joint: a NaN force dropped
    its sample, as "an empty or NaN joint value"; it reads the mapped columns only."""
    k = len(_rows(folder)[1])
    force = ["2.0"] * k
    force[7] = "nan"
    path = _logger_csv(folder, "force", ["IDLE"] * k, force)
    code, data = _json(capsys, *_import(folder, str(path), "--joint-map", MAP))
    row = data["demonstrations"][0]
    assert code == 0 and row["samples"] == k and not row["warnings"], row
    rec = read_csv(path)  # without joints or a robot: every numeric column, and it says which
    said = " ".join(rec.warnings)
    assert rec.K == k - 1 and "(of 'tcp_force': line 9)" in said, said
    assert "every numeric column is read as a joint" in said


def _json(capsys, *argv: str) -> tuple[int, dict]:
    code, out, err = run(capsys, *argv, "--json")
    assert out, err
    return code, json.loads(out)


def test_joint_map_typos_are_named(folder: Path, capsys) -> None:
    path = _logger_csv(folder, "typo", *[["1"] * len(_rows(folder)[1])] * 2)
    code, _, err = run(capsys, *_import(folder, str(path), "--joint-map", MAP + "x"))
    assert code == 2 and "'panda_joint7x' is not a joint of robot" in err, err
    assert "did you mean 'panda_joint7'" in err
    code, _, err = run(capsys, *_import(folder, str(path), "--joint-map", "a11=" + MAP[3:]))
    assert code == 2 and "joint column(s) ['a11'] not in the file (did you mean 'a1'" in err, err
    two = MAP.replace("a2=panda_joint2", "a2=panda_joint1")
    code, _, err = run(capsys, *_import(folder, str(path), "--joint-map", two))
    assert code == 2 and "maps 'a1' and 'a2' onto the same joint 'panda_joint1'" in err, err


def test_missing_joint_columns_point_to_the_joint_map(folder: Path, capsys) -> None:
    """--joints was offered to fix columns named otherwise; it selects columns, it does not
    rename them ("joint(s) ... are not in the recording" next)."""
    path = _logger_csv(folder, "named", *[["1"] * len(_rows(folder)[1])] * 2)
    code, _, err = run(capsys, *_import(folder, str(path)))
    assert code == 2 and "ikkt import --joint-map RECORDED=panda_joint1," in err, err
    assert "--joints" not in err


def test_a_tf_prefix_is_read_and_a_near_name_suggested(folder: Path, capsys) -> None:
    """Columns named with a tf_prefix (``arm_panda_joint1``) were not matched or suggested:
    read when each joint has one such column (``columns_renamed``), named when two have."""
    head, rows = _rows(folder)
    robot = load_task(folder / "task.toml").robot

    def write(names: list[str], extra: list[str] | None = None) -> Path:
        path = folder / "prefix.csv"
        body = [",".join([*r, *([] if extra is None else ["0"])]) for r in rows]
        path.write_text("\n".join([",".join([head[0], *names, *(extra or [])]), *body]) + "\n")
        return path

    path = write([f"arm_{j}" for j in J])
    code, out, err = run(capsys, *_import(folder, str(path), out="prefix.npz"))
    assert code == 0, err
    rec = read_csv(path, robot=robot)
    assert rec.joint_names == tuple(J)
    assert rec.metadata["columns_renamed"] == {f"arm_{j}": j for j in J}
    path = write([f"right_{J[0]}", *J[1:]], [f"left_{J[0]}"])  # two hold it: named
    with pytest.raises(RecordingError, match="could be any of the columns") as err:
        read_csv(path, robot=robot)
    assert f"--joint-map right_{J[0]}={J[0]}" in err.value.cli_message()
    path = write(["arm_panda_jiont1", *J[1:]])  # a typo: suggested
    with pytest.raises(RecordingError, match="did you mean 'arm_panda_jiont1' for 'panda_j"):
        read_csv(path, robot=robot)
    code, _, err = run(capsys, *_import(folder, str(path), out="prefix.npz"))
    assert code == 2 and "--joint-map arm_panda_jiont1=panda_joint1,... (a pair" in err, err


def test_a_wrong_time_unit_is_refused_naming_the_one_that_fits(folder: Path, capsys) -> None:
    """--time-unit s on a column in ms gave 0.05 Hz, a motion of 800 s time-scaled by 1e-3,
    two warnings, exit 0 and a file; refused as a degrees mistake is, naming ms."""
    rec = folder / "rec" / "a.csv"
    code, out, err = run(capsys, *_import(folder, str(rec), "--time-unit", "s", out="unit"))
    assert code == 2 and not (folder / "unit").exists(), out
    said = err.strip().splitlines()[-1]
    assert "read in s, its time column 'time_ms' gives 0.05 Hz and a motion of 800 s" in said
    assert "read in ms it gives 50 Hz and 0.8 s: import it with --time-unit ms" in said, said
    # the error alone: the held warnings of the step and the time scale said it before it
    assert "warning" not in err and len(err.strip().splitlines()) == 1, err
    code, out, err = run(capsys, *_import(folder, str(rec), "--time-unit", "ms", out="unit"))
    assert code == 0, err
    warned = read_csv(rec, time_unit="s").warnings  # in Python: a warning naming the unit
    assert any("read in ms it gives 0.02 s (50 Hz)" in w for w in warned), warned


def test_the_time_unit_warnings_carry_their_kind(folder: Path, caplog) -> None:
    """The reader's step warning and the time scale's (a factor far from 1) are logged with a
    TimeUnitError, as a degrees warning with a DegreesError: ``ikkt import``'s refusal of a
    wrong time unit (a TimeUnitError) leaves out the warnings of its kind (it matched copied
    phrases), and the others still print."""
    pb = load_task(folder / "task.toml").problem()
    with caplog.at_level("WARNING", logger="ikkt.recordings"):
        rec = read_csv(folder / "rec" / "a.csv", time_unit="s")
        demo = rec.to_demonstration(pb, duration="scale")
    kinds = {
        r.getMessage(): type(r.args[0]).__name__
        for r in caplog.records
        if isinstance(r.args, tuple) and r.args
    }
    step = [m for m in kinds if "unusual for a joint recording" in m]
    scale = [m for m in kinds if "often means a wrong time unit" in m]
    assert step and scale, kinds
    assert {kinds[m] for m in step + scale} == {"TimeUnitError"}, kinds
    assert set(step + scale) <= set(demo.metadata["recording"]["warnings"])  # the same text


def test_one_npz_for_several_recordings_is_refused(folder: Path, capsys) -> None:
    """``-o one.npz`` with two recordings made a folder one.npz of demonstrations (``ikkt
    learn one.npz``: "not a file")."""
    a, b = (str(folder / "rec" / f"{s}.csv") for s in "ab")
    argv = _import(folder, a, b, out="one.npz")
    code, _, err = run(capsys, *argv, "--env", str(folder / "scenes.toml"))
    assert code == 2 and "2 recordings give one demonstration file each; give a folder" in err
    assert not (folder / "one.npz").exists()


def test_a_demonstration_inside_a_constraint_warns(folder: Path, capsys) -> None:
    """Scene a's recording given a scene whose height is 5 cm off: the import ended its line
    with "max constraint violation 5.00e-02", no warning, no term."""
    (folder / "high.toml").write_text("[scenes.a]\ntarget = [0.45, 0.25, 0.35]\nheight = 0.4\n")
    argv = _import(folder, str(folder / "rec" / "a.csv"), out="high")
    code, out, _ = run(capsys, *argv, "--env", str(folder / "high.toml"))
    said = "warning: " + str(folder / "rec" / "a.csv") + ": the demonstration violates "
    assert code == 0 and said + "constraint 'height' (eq) by 0.05 at step t=20 (0.8 s)" in out
    assert "check the joint order (--joint-map) and the units" in out, out
    code, out, _ = run(capsys, *argv, "--env", str(folder / "scenes.toml"))
    assert code == 0 and "violates" not in out, out


def test_radians_read_as_degrees_are_named_at_the_start(folder: Path, capsys) -> None:
    code, out, _ = run(capsys, *_import(folder, str(folder / "rec" / "a.csv"), "--degrees"))
    assert code == 0 and "starts 2.32 rad from the task's x0 at panda_joint4" in out, out
    assert "it is the task's x0 times π/180 (1/57.3): radians read as degrees?" in out


def test_inspect_says_each_warning_once_in_the_command_s_words(folder: Path, capsys) -> None:
    head, rows = _rows(folder)
    deg = [[r[0], *(f"{math.degrees(float(v)):.6f}" for v in r[1:])] for r in rows]
    path = folder / "deg.csv"
    path.write_text("\n".join([",".join(head), *map(",".join, deg)]) + "\n")
    code, out, err = run(capsys, "inspect", str(path))
    assert code == 0 and "look like degrees" in out and "import it with --degrees" in out
    assert "degrees=True" not in out and "degrees" not in err, err
    # the JSON in the command's words too (it said degrees=True); Python keeps its own
    code, out, _ = run(capsys, "inspect", str(path), "--json")
    said = json.loads(out)["warnings"]
    assert code == 0 and any("import it with --degrees" in w for w in said), said
    assert not any("degrees=True" in w for w in said), said
    assert any("degrees=True" in w for w in read_csv(path).warnings)


def test_a_saved_demonstration_keeps_the_command_s_words(folder: Path, capsys) -> None:
    """Degrees of degrees imported with --degrees still look like degrees: ``ikkt import``
    printed that warning in its words but saved it in the file's metadata in Python's
    (``degrees=True``), and ``ikkt inspect FILE.npz --json`` listed it so."""
    head, rows = _rows(folder)
    twice = [[r[0], *(f"{math.degrees(math.degrees(float(v))):.6f}" for v in r[1:])] for r in rows]
    (folder / "twice").mkdir(exist_ok=True)
    path = folder / "twice" / "a.csv"
    path.write_text("\n".join([",".join(head), *map(",".join, twice)]) + "\n")
    code, out, err = run(capsys, *_import(folder, str(path), "--degrees", out="twice_demos"))
    assert code == 0 and "look like degrees" in out, (out, err)
    code, out, _ = run(capsys, "inspect", str(folder / "twice_demos" / "a.npz"), "--json")
    said = json.dumps(json.loads(out), ensure_ascii=False)
    assert code == 0 and "look like degrees" in said and "degrees=True" not in said, said


def test_a_polling_loop_s_stamps_are_not_called_jitter(folder: Path, capsys) -> None:
    """Stamps read as the sample times (a polling loop) drift from a line by tens of ms: the
    import called that "jitter 25 ms"."""
    rng = np.random.default_rng(3)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.007, 0.013, 150))])
    s = np.clip((t - 0.3) / 0.8, 0.0, 1.0)
    x0 = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
    q = x0 + np.outer(10 * s**3 - 15 * s**4 + 6 * s**5, [0.3, 0.2, -0.1, 0.3, 0.1, 0.2, 0.1])
    path = folder / "poll.csv"
    lines = [",".join(["time", *J])]
    lines += [",".join(f"{v:.9f}" for v in [ti, *qi]) for ti, qi in zip(t, q, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    code, out, err = run(capsys, *_import(folder, str(path), out="poll"))
    assert code == 0 and "(stamps timing, the stamps up to " in out, err
    assert "ms off an even clock)" in out and "jitter" not in out.split("\n")[0], out


def test_a_single_output_names_the_recording_s_stem(folder: Path, capsys) -> None:
    """``-o reimp.npz`` and a one-scene file: the line said "none is named 'reimp'"; scenes
    are matched by the recording's name."""
    (folder / "new.toml").write_text("target = [0.5, 0.15, 0.3]\nheight = 0.3\n")
    argv = _import(folder, str(folder / "rec" / "a.csv"), out="reimp.npz")
    code, out, _ = run(capsys, *argv, "--env", str(folder / "new.toml"))
    assert code == 0 and "the scene file's only scene (none is named 'a')" in out, out
