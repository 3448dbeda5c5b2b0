"""The task-file workflow on the command line: every command, with --json and with bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.cli import main
from ikkt.task import load_task

TASK = """\
name = "reach"
[robot]
bundled = "panda"
[horizon]
duration = 0.8
rate = 25
[env.target]
default = [0.45, 0.25, 0.35]
unit = "m"
[env.height]
default = 0.35
unit = "m"
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "velocity"
feature = "JointVelocity"
[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "panda_hand_tcp", target = "target" }
times = "final"
[[terms]]
name = "height"
feature = "PlaneDistance"
kind = "eq"
args = { frame = "panda_hand_tcp", normal = [0, 0, 1], offset = "height" }
times = "final"
[[terms]]
feature = "JointLimits"
kind = "ineq"
"""

SCENES = """\
[scenes.a]
target = [0.45, 0.25, 0.35]
[scenes.b]
target = [0.5, 0.0, 0.3]
height = 0.3
[scenes.c]
target = [0.4, -0.2, 0.4]
height = 0.4
"""
THETA = {"transition": 1.0, "velocity": 0.5, "reach": 2.0}


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict]:
    code, out, _ = run(capsys, *argv, "--json")
    return code, json.loads(out)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("workflow")
    (d / "task.toml").write_text(TASK)
    (d / "scenes.toml").write_text(SCENES)
    (d / "new.toml").write_text("target = [0.5, 0.15, 0.3]\nheight = 0.3\n")
    return d


@pytest.fixture(scope="module")
def recorded(folder: Path) -> Path:
    theta = ",".join(f"{k}={v}" for k, v in THETA.items())
    argv = ["simulate", str(folder / "task.toml"), "--env", str(folder / "scenes.toml")]
    argv += ["--theta", theta, "--jitter", "0.3", "--rate", "50", "--extra-columns", "gripper"]
    argv += ["--time-unit", "ms", "-o", str(folder / "rec")]
    assert main(argv) == 0
    argv = ["import", *(str(p) for p in sorted((folder / "rec").glob("*.csv")))]
    argv += ["--task", str(folder / "task.toml"), "--env", str(folder / "scenes.toml")]
    assert main([*argv, "-o", str(folder / "demos")]) == 0
    return folder


def test_init_writes_a_task_that_checks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "init", "--robot", "panda", "-o", str(tmp_path / "p.toml"))
    assert code == 0 and "check it with" in out
    urdf = ikkt.robots.robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    code, data = run_json(capsys, "init", "--urdf", str(urdf), "-o", str(tmp_path / "u.toml"))
    assert code == 0 and data["robot"] == "ur5_robot" and data["terms"] == 3
    text = (tmp_path / "u.toml").read_text()
    assert "shoulder_pan_joint" in text and 'frame = "tool0"' in text and "# " in text
    code, data = run_json(capsys, "check", str(tmp_path / "u.toml"))
    assert code == 0 and data["parameters"] == ["transition", "reach"] and data["warnings"] == []
    code, out, err = run(capsys, "init", "--robot", "panda", "-o", str(tmp_path / "p.toml"))
    assert code == 2 and err.startswith("error: ") and "--force" in err


def test_check_lists_terms_and_errors_exit_2(
    folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, _ = run(capsys, "check", str(folder / "task.toml"))
    assert code == 0 and out.rstrip().endswith("OK")
    assert "parameters θ (3): transition, velocity, reach" in out and "height" in out
    bad = tmp_path / "bad.toml"
    bad.write_text(TASK.replace('"panda_hand_tcp", target', '"panda_hnd_tcp", target'))
    code, out, err = run(capsys, "check", str(bad), "--json")
    assert code == 2 and "did you mean 'panda_hand_tcp'" in err and err.startswith("error: ")
    assert json.loads(out)["ok"] is False and "terms[2].args.frame" in json.loads(out)["error"]


def test_robots_describes_any_urdf(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "robots", "--data-dir")
    assert code == 0 and Path(out.strip()) == ikkt.robots.robots_dir()
    urdf = ikkt.robots.robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    code, out, _ = run(capsys, "robots", "--urdf", str(urdf))
    assert code == 0 and "elbow_joint" in out and "tool frame candidates: tool0" in out
    code, data = run_json(capsys, "robots", "--urdf", str(urdf), "--joints", "shoulder_pan_joint")
    assert data["robots"][0]["n"] == 1 and "tool0" in data["robots"][0]["frames"]
    code, _, err = run(capsys, "robots", "--urdf", "missing.urdf")
    assert code == 2 and "does not exist" in err


def test_simulate_writes_jittered_csv_with_x0_first(recorded: Path) -> None:
    facts = json.loads((recorded / "rec" / "simulation.json").read_text())
    assert facts["theta"] == THETA and len(facts["recordings"]) == 3
    lines = (recorded / "rec" / "b.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "time_ms" and header[-1] == "gripper" and len(lines) == 1 + 41
    first = np.array(lines[1].split(","), dtype=float)
    task = load_task(recorded / "task.toml")
    np.testing.assert_allclose(first[1:-1], task.problem().x0, atol=1e-12)  # x₀ is the first row
    stamps = np.array([float(ln.split(",")[0]) for ln in lines[1:]])
    jitter = stamps - 20.0 * np.arange(41)
    assert 0.05 < np.abs(jitter).max() <= 0.3


def test_import_learn_plan_inspect(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    demo = ikkt.Demonstration.load(recorded / "demos" / "b.npz")
    meta = demo.metadata["recording"]
    assert meta["ignored_columns"] + meta["ignored_joints"] == ["gripper"]
    assert meta["timing"] == "uniform" and meta["time_unit"] == "ms"
    np.testing.assert_allclose(demo.y["height"], [0.3])
    code, data = run_json(
        capsys,
        "learn",
        str(recorded / "task.toml"),
        *map(str, sorted((recorded / "demos").glob("*.npz"))),
        "-o",
        str(recorded / "model.json"),
    )
    assert code == 0 and data["estimator"] == "robust" and data["robust"]["explained"]
    total = sum(THETA.values())
    for k, v in THETA.items():
        # the resampled recordings deviate by ~1e-8 rad (not white noise): plain inverse KKT
        # is exact to 1e-8 (robust["theta_kkt"]), the maximum-likelihood θ to ~3e-5
        assert data["robust"]["theta_kkt"][k] == pytest.approx(v / total, rel=1e-5)
        assert data["theta"][k] == pytest.approx(v / total, rel=1e-4)
    code, data = run_json(
        capsys,
        "plan",
        str(recorded / "model.json"),
        "--env",
        str(recorded / "new.toml"),
        "-o",
        str(recorded / "new_plan"),
    )
    assert code == 0 and data["converged"] and data["max_violation"] <= 1e-5
    plan = ikkt.Demonstration.load(recorded / "new_plan.npz")
    pb = load_task(recorded / "task.toml").problem()
    assert plan.validate(pb).max_violation <= 1e-5
    header = (recorded / "new_plan.csv").read_text().splitlines()[0].split(",")
    assert header == ["time", *pb.robot.joint_names]
    # plans and imported demonstrations hold their task (for ikkt show's scene)
    for held in (plan, demo):
        task = ikkt.task.Task(held.metadata["task"])
        assert task.name == "reach" and task.problem().describe() == pb.describe()
    for f, kind in (
        ("new_plan.npz", "plan"),
        ("demos/a.npz", "demonstration"),
        ("model.json", "model"),
        ("task.toml", "task"),
        ("scenes.toml", "scenes"),
        ("rec/a.csv", "recording"),
    ):
        code, facts = run_json(capsys, "inspect", str(recorded / f))
        assert code == 0 and facts["kind"] == kind, f
    code, out, _ = run(capsys, "inspect", str(recorded / "model.json"))
    assert "θ reach" in out and "re-plan it with" in out
    # which estimate the model holds: ikkt learn saves the robust fit's θ
    assert "(3 demonstrations, inverse KKT (simplex) → robust fit; θ from the last)" in out


#: the task with a cost the ``height`` equality holds at zero: ``level`` moves no optimal motion
HELD_TASK = (
    TASK
    + """[[terms]]
name = "level"
feature = "PlaneDistance"
args = { frame = "panda_hand_tcp", normal = [0, 0, 1], offset = "height" }
times = "final"
"""
)


def test_learn_writes_the_robust_model_and_plan_uses_the_evaluated_theta(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ikkt learn`` saves the robust fit's own model (method, σ̂, verdict, its identifiability);
    ``ikkt plan`` gives its inert ``level`` the mean weight, as the held-out evaluation's robust
    learner does (``RobustResult.planning_theta``; the plan used θ = 0 for it)."""
    task = recorded / "held.toml"
    task.write_text(HELD_TASK)
    demos = sorted((recorded / "demos").glob("*.npz"))
    out_model = recorded / "held_model.json"
    code, data = run_json(capsys, "learn", str(task), *map(str, demos), "-o", str(out_model))
    assert code == 0 and data["estimator"] == "robust" and data["method"] == "robust"
    assert data["inert"] == ["level"] and data["unidentifiable"] == ["level"]
    assert not data["identifiable"]["level"] and data["theta"]["level"] == 0.0
    saved = json.loads(out_model.read_text())
    prov = saved["provenance"]
    assert prov["method"] == "robust" and prov["estimator"] == "robust"
    assert prov["sigma"] == data["robust"]["sigma"] and prov["verdict"] == data["robust"]["verdict"]
    assert prov["inverse_kkt"]["method"] == "simplex" and saved["inert"] == ["level"]
    code, plan = run_json(
        capsys, "plan", str(out_model), "--env", str(recorded / "new.toml"), "-o",
        str(recorded / "held_plan"),
    )  # fmt: skip
    pb = load_task(task).problem()
    robust = ikkt.learn_robust(pb, [ikkt.Demonstration.load(d) for d in demos])
    assert code == 0 and plan["theta"]["level"] > 0
    assert plan["theta"] == pytest.approx(robust.planning_theta(), rel=1e-12, abs=1e-15)
    code, out, _ = run(capsys, "inspect", str(out_model))
    assert "inverse KKT (simplex) → robust fit; θ from the last" in out
    assert "level" in out and "moves no optimal motion: planned at" in out


def test_plan_that_does_not_converge_exits_1(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (recorded / "far.toml").write_text("height = 3.0\n")  # 3 m up: out of reach
    code, out, err = run(
        capsys,
        "plan",
        str(recorded / "task.toml"),
        "--env",
        str(recorded / "far.toml"),
        "-o",
        str(recorded / "far_plan"),
    )
    assert code == 1 and "did not converge" in err and "NOT converged" in out
    assert (recorded / "far_plan.npz").is_file()


def test_plan_a_task_with_theta(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, data = run_json(
        capsys,
        "plan",
        str(recorded / "task.toml"),
        "--theta",
        "transition=1,velocity=1,reach=1",
        "-o",
        str(recorded / "unit"),
    )
    assert code == 0 and data["residuals"]["reach"] < 0.01
    code, _, err = run(
        capsys, "plan", str(recorded / "task.toml"), "--theta", "reach=1", "-o", str(recorded / "x")
    )
    assert code == 2 and "no value for parameter(s)" in err


def test_bad_inputs_exit_2(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (recorded / "other.toml").write_text("[scenes.zz]\ntarget = [0.4, 0.0, 0.4]\n[scenes.yy]\n")
    code, _, err = run(
        capsys,
        "import",
        str(recorded / "rec" / "a.csv"),
        "--task",
        str(recorded / "task.toml"),
        "--env",
        str(recorded / "other.toml"),
        "-o",
        str(recorded / "x"),
    )
    assert code == 2 and "no scene named 'a'" in err
    code, _, err = run(
        capsys,
        "simulate",
        str(recorded / "task.toml"),
        "--env",
        str(recorded / "scenes.toml"),
        "--rate",
        "33",
        "-o",
        str(recorded / "x"),
    )
    assert code == 2 and "whole number of samples" in err
    code, data = run_json(capsys, "inspect", str(recorded / "nothing.npz"))
    assert code == 2 and data["ok"] is False
    code, _, err = run(
        capsys,
        "learn",
        str(recorded / "task.toml"),
        str(recorded / "rec" / "a.csv"),
        "-o",
        str(recorded / "m.json"),
    )
    assert code == 2 and err.startswith("error: ")
    # --task as `ikkt import` takes it, given to learn: the error says where the task goes
    task, demo = str(recorded / "task.toml"), str(recorded / "rec" / "a.csv")
    with pytest.raises(SystemExit) as exc:  # a usage error, from argparse
        main(["learn", demo, "--task", task, "-o", str(recorded / "m.json")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "only `ikkt import` takes --task" in err
    assert "ikkt learn TASK" in err


def test_noisy_recordings_refined(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    theta = ",".join(f"{k}={v}" for k, v in THETA.items())
    code, data = run_json(
        capsys,
        "simulate",
        str(recorded / "task.toml"),
        "--env",
        str(recorded / "scenes.toml"),
        "--theta",
        theta,
        "--noise",
        "1e-4",
        "--seed",
        "3",
        "-o",
        str(recorded / "noisy"),
    )
    assert code == 0 and data["noise_rad"] == 1e-4 and len(data["recordings"]) == 3
    files = [str(p) for p in sorted((recorded / "noisy").glob("*.csv"))]
    code, data = run_json(
        capsys,
        "import",
        *files,
        "--task",
        str(recorded / "task.toml"),
        "--env",
        str(recorded / "scenes.toml"),
        "-o",
        str(recorded / "noisy_demos"),
    )
    # the default --start-tol auto: a first row within 5 σ̂ of the task's x0 is x0
    starts = [d["start"] for d in data["demonstrations"]]
    assert code == 0 and all(
        s.startswith("task's x0 (first sample within ") and "sensor noise σ̂ ≈" in s for s in starts
    ), starts
    pb = load_task(recorded / "task.toml").problem()
    for d in data["demonstrations"]:  # the prefix holds no noise; Python imports the same
        demo = ikkt.Demonstration.load(d["demonstration"])
        np.testing.assert_array_equal(demo.prefix, pb.prefix)
        rec = ikkt.demos.recordings.read_recording(d["recording"], robot=pb.robot)
        same = ikkt.demos.recordings.to_demonstration(rec, pb, demo.y)
        np.testing.assert_array_equal(same.x, demo.x)
        np.testing.assert_array_equal(same.prefix, demo.prefix)
    code, data = run_json(
        capsys, "import", files[0], "--task", str(recorded / "task.toml"), "--env",
        str(recorded / "scenes.toml"), "--start-tol", "1e-3", "-o", str(recorded / "tol_demos"),
    )  # fmt: skip
    assert code == 0 and data["demonstrations"][0]["start"] == (
        "task's x0 (first sample within 0.001 of it)"
    )
    demos = [str(p) for p in sorted((recorded / "noisy_demos").glob("*.npz"))]
    code, data = run_json(
        capsys,
        "learn",
        str(recorded / "task.toml"),
        *demos,
        "--refine",
        "-o",
        str(recorded / "noisy.json"),
    )
    assert code == 0 and data["refined"]["rms"] < data["refined"]["rms_start"]
    total = sum(THETA.values())
    err = max(abs(data["theta"][k] - v / total) / (v / total) for k, v in THETA.items())
    plain = max(
        abs(data["robust"]["theta_kkt"][k] - v / total) / (v / total) for k, v in THETA.items()
    )
    assert err < 0.05 and err < plain, (err, plain)
    # refinement started from the robust θ (not plain inverse KKT's), and says so
    assert data["refined"]["start"] == data["estimator"] == "robust"
    model = json.loads((recorded / "noisy.json").read_text())
    assert model["provenance"]["refined"]["theta_start"] == data["refined"]["theta_start"]
    assert data["refined"]["theta_start"] != data["robust"]["theta_kkt"]
    code, out, _ = run(capsys, "inspect", str(recorded / "noisy.json"))
    assert "inverse KKT (simplex) → robust fit → trajectory matching; θ from the last" in out
    # the text: plain inverse KKT is the robust fit's start, without its advice to fit
    # robustly (which the command does); with --estimator plain the warning is printed
    task, out_model = str(recorded / "task.toml"), str(recorded / "noisy2.json")
    code, out, _ = run(capsys, "learn", task, *demos, "-o", out_model)
    assert code == 0 and out.startswith("plain inverse KKT (the robust fit's start):\n")
    assert "NOT OPTIMAL" not in out and "the robust fit below models the noise" in out
    code, out, _ = run(capsys, "learn", task, *demos, "--estimator", "plain", "-o", out_model)
    assert code == 0 and "NOT OPTIMAL" in out and "robust fit's start" not in out


def test_fixes_name_the_flags_on_the_command_line(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The library's hints say ``degrees=True``; the command says ``--degrees``."""
    task, out = str(recorded / "task.toml"), str(recorded / "flags")
    lines = (recorded / "rec" / "a.csv").read_text().splitlines()
    rows = [[float(v) for v in line.split(",")] for line in lines[1:]]
    deg = recorded / "deg.csv"
    deg.write_text(
        "\n".join(
            [
                lines[0],
                *(",".join(f"{v:.12g}" for v in [r[0], *np.rad2deg(r[1:8]), r[8]]) for r in rows),
            ]
        )
    )

    def refused(*argv: str, says: str, not_says: str) -> None:
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
        assert says in err and not_says not in err, err

    refused(
        "import",
        str(deg),
        "--task",
        task,
        "-o",
        out,
        says="import it with --degrees",
        not_says="degrees=True",
    )
    assert not Path(out).exists()  # refused: nothing written
    assert main(["import", str(deg), "--task", task, "-o", out, "--degrees"]) == 0
    capsys.readouterr()
    ragged = recorded / "ragged.csv"
    ragged.write_text("\n".join([*lines[:3], lines[3] + ",7", *lines[4:]]) + "\n")
    refused(
        "import",
        str(ragged),
        "--task",
        task,
        "-o",
        out,
        says="ikkt import --delimiter",
        not_says="delimiter=",
    )
    text = recorded / "text.csv"
    cells = lines[3].split(",")
    cells[2] = "x"  # a joint column's cell is not a number
    text.write_text("\n".join([*lines[:3], ",".join(cells), *lines[4:]]) + "\n")
    # --joints chooses columns and cannot fix a cell of the robot's joint: it is not offered
    refused(
        "import", str(text), "--task", task, "-o", out, says="fix the cell", not_says="--joints"
    )
    demo = ikkt.Demonstration.load(recorded / "demos" / "a.npz")
    short = demo.copy(x=demo.x[:-3]).save(recorded / "short.npz")
    refused(
        "learn",
        task,
        str(short),
        "-o",
        str(recorded / "m.json"),
        says=f"{short} (demonstration 'a'): x has T=",
        not_says="resample(",
    )
    with pytest.raises(ikkt.DemonstrationError, match=r"resample\(\d+\)"):
        ikkt.Demonstration.load(short, load_task(task).problem())  # Python keeps its wording
    refused(
        "import",
        str(recorded / "demos" / "a.npz"),
        "--task",
        task,
        "-o",
        out,
        says="give it to ikkt learn",
        not_says="Demonstration.load",
    )


def test_an_error_carries_both_wordings_of_its_fix() -> None:
    import pickle

    from ikkt.errors import RecordingError

    err = RecordingError("f.csv: bad", path="f.csv", hint="give x=1", cli_hint="give --x 1")
    assert str(err) == "f.csv: bad; give x=1" and err.cli_message() == "f.csv: bad; give --x 1"
    back = pickle.loads(pickle.dumps(err))  # errors cross process boundaries (ikkt.parallel)
    assert (str(back), back.cli_message(), back.path) == (str(err), err.cli_message(), "f.csv")
    plain = ikkt.InvalidInputError("no hint")
    assert str(plain) == plain.cli_message() == "no hint"


def test_an_all_zero_theta_is_refused(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """θ = 0 is a constraint-only solve for ikkt.optimize; on the command line it is a mistake."""
    zero = "transition=0,velocity=0,reach=0"
    task = str(recorded / "task.toml")
    for argv in (
        ["plan", task, "--theta", zero],
        ["simulate", task, "--env", str(recorded / "scenes.toml"), "--theta", zero],
    ):
        code, out, err = run(capsys, *argv, "-o", str(recorded / "zero"))
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert err.startswith("error: --theta: every weight is zero, so nothing is optimised"), err
    assert not list(recorded.glob("zero*"))


def test_import_prints_each_warning_once(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A reader's warning appears once: in the summary (not also logged on stderr); when the
    import then fails, it is logged before the error instead."""
    task, out = str(recorded / "task.toml"), str(recorded / "once")
    lines = (recorded / "rec" / "a.csv").read_text().splitlines()
    repeated = recorded / "repeated.csv"
    repeated.write_text("\n".join([*lines[:5], lines[4], *lines[5:]]) + "\n")
    code, stdout, err = run(capsys, "import", str(repeated), "--task", task, "-o", out)
    said = "dropped 1 repeated row(s)"
    assert code == 0 and stdout.count(said) == 1 and said not in err, (stdout, err)
    # the same rows at two thirds of the speed: refused with --duration error
    rows = [line.split(",") for line in [*lines[1:5], lines[4], *lines[5:]]]
    slow = recorded / "slow.csv"
    slow.write_text(
        "\n".join([lines[0], *(",".join([f"{1.5 * float(r[0]):.6f}", *r[1:]]) for r in rows)])
    )
    argv = ["import", str(slow), "--task", task, "-o", out, "--duration", "error"]
    code, stdout, err = run(capsys, *argv)
    assert code == 2 and said in err and "error: " in err and stdout == "", (stdout, err)
    assert err.index(said) < err.index("error: ")


def test_init_of_a_mobile_manipulator_aims_at_the_arm_and_notes_the_joints(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Tiago: the last joint in tree order is a wheel; the tool frame is now at the tip of the
    longest chain (the arm's hand), and 48 moving joints get a note naming --joints."""
    from ikkt.robots import robots_dir

    urdf = robots_dir() / "tiago_description/robots/tiago.urdf"
    code, out, _ = run(capsys, "init", "--urdf", str(urdf), "-o", str(tmp_path / "t.toml"))
    assert code == 0 and "pass --joints" in out
    frame = load_task(tmp_path / "t.toml").to_dict()["terms"][1]["args"]["frame"]
    assert "wheel" not in frame and frame.startswith(("hand", "arm", "gripper", "wrist")), frame
    ur5 = robots_dir() / "ur_description/urdf/ur5_robot.urdf"
    code, out, _ = run(capsys, "init", "--urdf", str(ur5), "-o", str(tmp_path / "u.toml"))
    assert code == 0 and "--joints" not in out  # six joints: no note
    assert load_task(tmp_path / "u.toml").to_dict()["terms"][1]["args"]["frame"] == "tool0"


def test_init_holds_the_gripper_joints_of_a_urdf(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The Unitree Z1's URDF ends in a revolute ``jointGripper``: the starter task moves the
    arm's six joints and locks the gripper (it was a seventh moving joint, with an
    acceleration cost, and every recording needed a column of it); --joints still decides."""
    from ikkt.robots import robots_dir

    urdf = robots_dir() / "z1_description/urdf/z1.urdf"
    code, out, _ = run(capsys, "init", "--urdf", str(urdf), "-o", str(tmp_path / "z.toml"))
    assert code == 0, out
    robot = load_task(tmp_path / "z.toml").to_dict()["robot"]
    assert robot["joints"] == [f"joint{i}" for i in range(1, 7)], robot
    assert robot["locked"] == {"jointGripper": 0.0}, robot
    assert "gripper" in out and "jointGripper" in out, out
    code, out, _ = run(capsys, "init", "--urdf", str(urdf), "--joints",
                       ",".join(f"joint{i}" for i in range(1, 7)) + ",jointGripper",
                       "-o", str(tmp_path / "z7.toml"))  # fmt: skip
    assert code == 0
    assert "jointGripper" in load_task(tmp_path / "z7.toml").to_dict()["robot"]["joints"]
    panda = robots_dir() / "panda_description/urdf/panda.urdf"  # a finger and its mimic
    code, out, err = run(capsys, "init", "--urdf", str(panda), "-o", str(tmp_path / "p.toml"))
    assert code == 0 and "panda_finger_joint1" in out, out
    assert "mimic" not in err + out, err  # held: its mimic joint follows it (was warned)
    locked = load_task(tmp_path / "p.toml").to_dict()["robot"]["locked"]
    assert locked == {"panda_finger_joint1": 0.0}, locked


def test_import_warns_about_a_far_start(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Swapped joint columns start far from the task's x0: the summary says so (it was only
    ``x0_offset`` in --json)."""
    task, out = str(recorded / "task.toml"), str(recorded / "warned")
    lines = (recorded / "rec" / "a.csv").read_text().splitlines()
    head = lines[0].split(",")
    head[3], head[4] = head[4], head[3]  # panda_joint3 <-> panda_joint4
    swapped = recorded / "swapped.csv"
    swapped.write_text("\n".join([",".join(head), *lines[1:]]) + "\n")
    code, stdout, _ = run(capsys, "import", str(swapped), "--task", task, "-o", out)
    x0 = load_task(task).problem().x0
    said = (
        f"warning: {swapped}: starts {abs(x0[3] - x0[2]):.3g} rad from the task's x0 at "
        "panda_joint3; if the robot started at x0, check the joint order/units; its prefix is "
        "its own start"
    )
    assert code == 0 and "start: first sample is x0" in stdout and said in stdout, stdout
    code, stdout, _ = run(capsys, "import", str(recorded / "rec" / "a.csv"), "--task", task,
                          "-o", out)  # fmt: skip
    assert code == 0 and "starts" not in stdout  # it starts at the task's x0


def test_import_warns_about_a_recorded_locked_joint(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The Panda model locks its fingers at 0 m; the recorded finger goes from 0 to 1: the
    summary gives the difference (it only listed the column as ignored)."""
    task, out = str(recorded / "task.toml"), str(recorded / "warned")
    lines = (recorded / "rec" / "a.csv").read_text().splitlines()
    finger = recorded / "finger.csv"
    finger.write_text("\n".join([lines[0].replace("gripper", "panda_finger_joint1"), *lines[1:]]))
    code, stdout, _ = run(capsys, "import", str(finger), "--task", task, "-o", out)
    assert code == 0 and "ignored: panda_finger_joint1" in stdout, stdout
    assert (
        "joint panda_finger_joint1 is locked at 0 in the robot model but recorded at up to 1 "
        "(a difference of 1)"
    ) in stdout, stdout


def test_import_reads_a_csv_without_time_at_rate(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task, out = str(recorded / "task.toml"), str(recorded / "rated")
    lines = (recorded / "rec" / "a.csv").read_text().splitlines()
    untimed = recorded / "untimed.csv"
    untimed.write_text("\n".join(line.split(",", 1)[1] for line in lines) + "\n")
    code, _, err = run(capsys, "import", str(untimed), "--task", task, "-o", out)
    assert code == 2 and "no time column" in err and "--rate HZ" in err, err
    assert "rate=" not in err
    code, data = run_json(capsys, "import", str(untimed), "--task", task, "-o", out, "--rate", "50")
    (row,) = data["demonstrations"]
    assert code == 0 and row["samples"] == 41 and row["rate_hz"] == pytest.approx(50)
    timed = ikkt.Demonstration.load(recorded / "demos" / "a.npz")  # the same rows, with stamps
    np.testing.assert_allclose(ikkt.Demonstration.load(row["demonstration"]).x, timed.x, atol=1e-4)
    code, _, err = run(capsys, "import", str(recorded / "rec" / "a.csv"), "--task", task,
                       "-o", out, "--rate", "50")  # fmt: skip
    assert code == 2 and "--rate" in err and "drop" in err and "rate=" not in err, err


def test_import_duration_error_names_the_flag(
    recorded: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task, out = str(recorded / "task.toml"), str(recorded / "fast")
    lines = (recorded / "rec" / "a.csv").read_text().splitlines()
    fast = recorded / "fast.csv"
    rows = [line.split(",") for line in lines[1:]]
    fast.write_text(
        "\n".join([lines[0], *(",".join([f"{0.5 * float(r[0]):.6f}", *r[1:]]) for r in rows)])
    )
    argv = ["import", str(fast), "--task", task, "-o", out, "--duration", "error"]
    code, _, err = run(capsys, *argv)
    assert code == 2 and "--duration scale" in err and "T = 10" in err, err
    assert "duration='scale'" not in err and "[horizon]" in err, err
