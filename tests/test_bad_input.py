"""Bad input found by the s23 audit: each gets a named ikkt error (or a right answer), and no
file is written for it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ikkt.cli import main

P = pytest.param


def _cli_error(argv: list[str], capsys: Any) -> str:
    """The one ``error:`` line of a command that fails with status 2."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert "internal error" not in err, err
    return err


# ------------------------------------------------------------------------------ ikkt init
INIT_CASES = [
    # an option name the bundled robot does not take: was "internal error (TypeError ...)"
    P(
        ["--robot", "panda", "--option", "finger_widht=0.04"],
        "did you mean 'finger_width'",
        id="opt-name",
    ),
    # a value that is not a number: was "internal error (ValueError ...)"
    P(
        ["--robot", "panda", "--option", "finger_width=wide"],
        "finger_width='wide' is not a number",
        id="opt-value",
    ),
    # ignored without a word before
    P(
        ["--robot", "panda", "--joints", "panda_joint1"],
        "--joints is for --urdf",
        id="joints-bundled",
    ),
    P(
        ["--urdf", "{urdf}", "--option", "finger_width=0.04"],
        "is for a bundled robot",
        id="option-urdf",
    ),
    # TOML was written to the .json path, then read back as JSON: error, and the file left
    P(["--robot", "panda", "-o", "{dir}/t.json"], "give a path ending in .toml", id="json-path"),
    P(["--robot", "panda", "-o", "{dir}/t.npz"], "give a path ending in .toml", id="npz-path"),
]


@pytest.mark.parametrize("argv,fragment", INIT_CASES)
def test_init_refuses_options_it_would_ignore_or_crash_on(
    argv: list[str], fragment: str, tmp_path: Path, capsys: Any
) -> None:
    from ikkt import robots

    urdf = robots.robots_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    argv = ["init", *(a.format(urdf=urdf, dir=tmp_path) for a in argv)]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "t.toml")]
    err = _cli_error(argv, capsys)
    assert fragment in err, err
    assert not any(tmp_path.iterdir())  # nothing written


def test_init_takes_a_bundled_robots_option(tmp_path: Path, capsys: Any) -> None:
    dest = tmp_path / "p.toml"
    assert main(["init", "--robot", "panda", "--option", "finger_width=0.04", "-o", str(dest)]) == 0
    assert "finger_width" in dest.read_text()


# ------------------------------------------------------------------------- robust learning
@pytest.fixture(scope="module")
def reach() -> tuple[Any, list[Any]]:
    """A short Panda reach and 3 demonstrations of it, joint 7 10× noisier than the others."""
    import ikkt
    from ikkt.features import FramePosition, JointAcceleration, JointVelocity

    robot = ikkt.robots.panda()
    pb = ikkt.MotionProblem(robot, T=20, tau=0.05)
    pb.add_cost(JointAcceleration(robot), "all", param="transition")
    pb.add_cost(JointVelocity(robot), "all", param="velocity")
    pb.add_eq(FramePosition(robot, "panda_hand_tcp", target="target"), "final", name="reach")
    rng = np.random.default_rng(0)
    sigma = np.array([1e-5] * 6 + [1e-4])
    demos = []
    for i, t in enumerate([[0.45, 0.35, 0.25], [0.5, 0.2, 0.3], [0.4, 0.3, 0.35]]):
        y = {"target": t}
        sol = ikkt.optimize(pb, {"transition": 1.0, "velocity": 3.0}, y)
        d = ikkt.Demonstration.from_solution(pb, sol, y, name=f"d{i}")
        demos.append(d.copy(x=d.x + rng.normal(size=d.x.shape) * sigma))
    return pb, demos


def test_robust_learning_refuses_a_demonstration_of_another_robot(reach: Any) -> None:
    import ikkt

    pb, demos = reach
    other = ikkt.Demonstration(demos[0].x[:, :3], demos[0].y, name="three")
    # was ValueError "shapes of a (3, 3) and b (7, 7) are incompatible" from scipy
    with pytest.raises(ikkt.DemonstrationError, match="x has 3 columns but robot 'panda'"):
        ikkt.learn_robust(pb, [other])
    with pytest.raises(ikkt.DemonstrationError, match="x has 3 columns"):
        ikkt.cramer_rao(pb, [other], {"transition": 1.0, "velocity": 3.0}, sigma=1e-4)


def test_robust_learning_reads_the_noise_of_each_joint_by_its_name(reach: Any) -> None:
    import ikkt

    pb, demos = reach
    names = list(reversed(pb.robot.joint_names))
    reordered = [d.copy(x=d.x[:, ::-1], prefix=d.prefix[:, ::-1], joint_names=names) for d in demos]
    ref, got = ikkt.learn_robust(pb, demos), ikkt.learn_robust(pb, reordered)
    # σ̂ was estimated per column of x: joint 7's noise was given to joint 1 (χ²/dof 1.1 →
    # 16 on the same motions, "not explained"; 1.2 → 1.6e3 at T = 30 with 100× more noise)
    np.testing.assert_allclose(got.noise_reference.sigma, ref.noise_reference.sigma)
    assert got.noise_reference.sigma[-1] > 5 * got.noise_reference.sigma[0]
    assert got.misfit == pytest.approx(ref.misfit) and got.explained
    for k, v in ref.theta.items():
        assert got.theta[k] == pytest.approx(v, rel=1e-9)


# ------------------------------------------------------------------- a folder for a file
@pytest.mark.parametrize("writer", ["save", "to_csv"])
@pytest.mark.parametrize("name", ["out/", "folder", "folder/"])
def test_a_demonstration_is_not_written_beside_a_folder_it_was_given(
    writer: str, name: str, tmp_path: Path, monkeypatch: Any
) -> None:
    import ikkt

    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder").mkdir()
    demo = ikkt.Demonstration(np.zeros((5, 7)), name="d")
    # save("folder") wrote folder.npz, save("out/") out.npz, to_csv("out/") a file "out"
    with pytest.raises(ikkt.IkktError, match="folder"):
        getattr(demo, writer)(name)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]
    assert not any((tmp_path / "folder").iterdir())


def test_a_model_or_task_path_ending_in_a_slash_is_refused(
    reach: Any, tmp_path: Path, monkeypatch: Any
) -> None:
    import ikkt

    monkeypatch.chdir(tmp_path)
    pb, demos = reach
    model = ikkt.learn(pb, demos).model("m")
    for write in (model.save, pb.to_task().save):
        with pytest.raises(ikkt.IkktError, match="names a folder"):
            write("models/")  # wrote a file named "models"
    assert not any(tmp_path.iterdir())
    assert model.save("m.json").is_file()


@pytest.mark.parametrize(
    "argv",
    [
        ["learn", "t.toml", "d.npz", "-o", "models/"],
        ["plan", "m.json", "-o", "plans/"],  # wrote plans.npz and plans.csv
        ["init", "--robot", "panda", "-o", "tasks/"],
        ["reach", "--T", "5", "--json", "out/"],
    ],
    ids=lambda a: a[0],
)
def test_cli_output_file_ending_in_a_slash_is_refused(
    argv: list[str], tmp_path: Path, monkeypatch: Any, capsys: Any
) -> None:
    monkeypatch.chdir(tmp_path)
    err = _cli_error(argv, capsys)
    assert "names a folder" in err, err
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------------------------ task files
TASK = """\
name = "t"
[robot]
bundled = "panda"
[horizon]
T = 10
tau = 0.1
[[terms]]
name = "transition"
feature = "JointAcceleration"
"""


def _npz(folder: Path) -> Path:
    import ikkt

    return ikkt.Demonstration(np.zeros((3, 7))).save(folder / "d.npz")


def _model(folder: Path) -> Path:
    import ikkt

    model = ikkt.LearnedModel(("transition",), {"transition": 1.0}, {"transition": True}, {}, {})
    return model.save(folder / "m.json")


def _write(folder: Path, name: str, text: str) -> Path:
    (folder / name).write_text(text)
    return folder / name


def test_the_task_loader_names_the_formats_ikkt_writes() -> None:
    """The formats a task file is told from (``task._source.OTHER_FORMATS``) are the writers'
    own: the evaluation's, spelled in the core (which may not import the application that
    writes it), cannot drift from ``ikkt.experiments.evaluation_figures.FORMAT``."""
    from ikkt.demos import io
    from ikkt.experiments import evaluation_figures
    from ikkt.learning import model_io
    from ikkt.task import _source

    assert _source.EVALUATION_FORMAT == evaluation_figures.FORMAT
    assert set(_source.OTHER_FORMATS) == {
        model_io.MODEL_FORMAT,
        evaluation_figures.FORMAT,
        io.FORMAT,
    }


TASK_KINDS = [
    # "cannot read task file 'd.npz': 'utf-8' codec can't decode byte 0xf2 in position 15"
    P(_npz, "is not a task file (TOML text): it is a zip archive", id="npz"),
    # "parameters: unknown key in a task file (keys: format, ...)"
    P(_model, "is a model file", id="model"),
    # "scenes: unknown key in a task file"
    P(
        lambda f: _write(f, "s.toml", "[scenes.a]\nx = 1.0\n"),
        "looks like a scene file",
        id="scenes",
    ),
    P(
        lambda f: _write(f, "s.toml", "target = [0.4, 0.2, 0.3]\n"),
        "looks like a scene file",
        id="scene",
    ),
    # robot.urdf: "URDF file '<the task's folder>' does not exist"
    P(
        lambda f: _write(f, "t.toml", TASK.replace('bundled = "panda"', 'urdf = ""')),
        "robot.urdf: is empty",
        id="urdf-empty",
    ),
    P(
        lambda f: _write(f, "t.toml", TASK.replace('bundled = "panda"', 'urdf = "."')),
        "is a folder, not a file",
        id="urdf-folder",
    ),
    # "use duration = 0 or 0.1": a horizon of 0 steps
    P(
        lambda f: _write(f, "t.toml", TASK.replace("T = 10", "duration = 0.03")),
        "use duration = 0.1 (one step)",
        id="duration-short",
    ),
    # "RBF time basis width must be a finite number > 0 [time steps], got None"
    P(
        lambda f: _write(f, "t.toml", TASK + 'basis = { kind = "rbf", count = 3 }\n'),
        "needs its width",
        id="rbf-width",
    ),
]


@pytest.mark.parametrize("make,fragment", TASK_KINDS)
def test_a_file_that_is_no_task_is_named_for_what_it_is(
    make: Any, fragment: str, tmp_path: Path
) -> None:
    import ikkt

    path = make(tmp_path)
    with pytest.raises(ikkt.TaskError) as info:
        ikkt.task.load_task(path)
    assert fragment in str(info.value), str(info.value)


def test_the_documented_subpackages_are_attributes_of_a_fresh_import() -> None:
    import subprocess
    import sys

    # README: ikkt.task.load_task(...), basis=ikkt.timebasis.rbf_basis(...),
    # learner=ikkt.learning.robust_learner(): AttributeError after a plain `import ikkt`
    code = (
        "import ikkt; ikkt.task.load_task; ikkt.timebasis.rbf_basis; "
        "ikkt.learning.robust_learner; ikkt.demos.recordings.read_csv"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


# ------------------------------------------------------------------ library arguments
@pytest.mark.parametrize("tol", [-1.0, float("nan"), "1e-3", True])
def test_start_violations_refuses_a_tolerance_that_is_not_one(tol: Any, reach: Any) -> None:
    import ikkt

    pb, demos = reach
    # tol = -1 listed every constraint term, "violated" by 0.0
    with pytest.raises(ikkt.InvalidInputError, match="tol must be a finite number ≥ 0"):
        ikkt.start_violations(pb, demos[0].y, tol=tol)
    assert ikkt.start_violations(pb, demos[0].y, tol=0.0) == []


@pytest.mark.parametrize("shape", [(-1,), (0,), (3, 0), ("a",)])
def test_a_custom_feature_refuses_an_environment_shape_that_is_none(shape: Any) -> None:
    import ikkt
    from ikkt.features import CustomFeature

    robot = ikkt.robots.panda()
    # (-1,) was taken, and every solve then said "y['a'] must have shape (-1), got (1,)"
    with pytest.raises(ikkt.InvalidInputError, match=r"env\['a'\] must be a shape"):
        CustomFeature(robot, lambda w, e: w[-1][:1], dim=1, env={"a": shape})


# ------------------------------------------------------------------ ikkt import, ikkt show
def test_import_refuses_two_recordings_that_would_write_one_file(
    tmp_path: Path, capsys: Any
) -> None:
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "run.csv").write_text("time,q\n0,0\n")
    _write(tmp_path, "t.toml", TASK)
    base = ["import", "--task", str(tmp_path / "t.toml"), "-o", str(tmp_path / "out")]
    # the second run.npz was written over the first, in the same batch, without a word
    err = _cli_error([*base, str(tmp_path / "a/run.csv"), str(tmp_path / "b/run.csv")], capsys)
    assert "would both become the demonstration 'run'" in err, err
    err = _cli_error([*base, str(tmp_path / "a/run.csv"), str(tmp_path / "a/run.csv")], capsys)
    assert "a/run.csv is given twice" in err, err
    assert not (tmp_path / "out").exists()


def test_import_motions_that_are_no_numbers_are_refused(tmp_path: Path, capsys: Any) -> None:
    argv = ["import", "r.csv", "--task", "t.toml", "-o", str(tmp_path), "--split"]
    # was "internal error (ValueError: invalid literal for int() with base 10: 'a')"
    err = _cli_error([*argv, "--motions", "1,a"], capsys)
    assert "'1,a' is not a list of motion numbers" in err, err


@pytest.mark.parametrize(
    "flag,name", [("--html", "show.png"), ("--png", "show.html")], ids=["html", "png"]
)
def test_show_refuses_an_output_of_another_kind(
    flag: str, name: str, tmp_path: Path, capsys: Any
) -> None:
    demo = _npz(tmp_path)
    # --html show.png wrote the HTML page into show.png
    err = _cli_error(["show", str(demo), "--robot", "panda", flag, str(tmp_path / name)], capsys)
    assert f"{flag} writes" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"]


# ------------------------------------------------- left by the audit, fixed by the lead
def test_import_refuses_an_output_named_like_a_file_of_another_kind(
    tmp_path: Path, capsys: Any
) -> None:
    out = tmp_path / "x.csv"
    argv = ["import", str(tmp_path / "r.csv"), "--task", str(tmp_path / "t.toml"), "-o", str(out)]
    # was a folder named x.csv with x.csv/r.npz inside
    err = _cli_error(argv, capsys)
    assert "writes .npz demonstrations" in err, err
    assert not out.exists()


def test_estimate_noise_refuses_columns_in_different_joint_orders(reach: Any) -> None:
    import ikkt

    pb, demos = reach
    names = list(reversed(pb.robot.joint_names))
    flipped = demos[1].copy(x=demos[1].x[:, ::-1], prefix=None, joint_names=names)
    # the columns of other joints were pooled: joint 7's noise given to joint 1
    with pytest.raises(ikkt.InvalidInputError, match="columns in one joint order"):
        ikkt.estimate_noise([demos[0], flipped])
    assert ikkt.estimate_noise(demos).sigma.shape == (7,)


def test_a_bundled_robots_bad_base_names_the_base() -> None:
    import ikkt

    # was "panda(finger_width=0.0) [m]: each finger is locked at finger_width / 2: base pose…"
    with pytest.raises(ikkt.InvalidInputError) as info:
        ikkt.robots.panda(base=np.eye(3))
    assert str(info.value).startswith("panda(base=...): base pose must have shape (4, 4)")
    assert "finger" not in str(info.value)


def test_one_package_folder_may_be_given_as_a_string() -> None:
    from ikkt.robot import Robot
    from ikkt.robots import robots_dir

    urdf = robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    # was taken character by character: package_dirs ('/', 'n', 'o', 'p', 'e')
    robot = Robot.from_urdf(urdf, package_dirs="/nope")
    assert robot.package_dirs == (Path("/nope"),)


def test_a_recording_cut_off_in_its_last_line_is_called_so(tmp_path: Path) -> None:
    from ikkt.demos.recordings import read_csv
    from ikkt.errors import RecordingError

    path = tmp_path / "cut.csv"
    path.write_text("time,a,b\n0,0,0\n0.01,0.1,0.2\n0.02,0.2")
    # said only "line 4 has 2 fields but the header has 3"
    with pytest.raises(RecordingError, match="it is the last line: was the file cut off"):
        read_csv(path)
    path.write_text("time,a,b\n0,0,0\n0.01,0.1\n0.02,0.2,0.3\n")
    with pytest.raises(RecordingError, match="line 3 has 2 fields") as info:
        read_csv(path)
    assert "cut off" not in str(info.value)
