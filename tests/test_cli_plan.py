"""``ikkt plan``'s outputs: a start inside a constraint said so, the CSV from the start x0 at
time 0 with clean times, its CSV read back (``--init``, ``ikkt import``); small CLI messages."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.cli import main

TASK = """\
name = "dodge"
[robot]
bundled = "panda"
[horizon]
duration = 0.6
rate = 20
[env.target]
default = [0.45, 0.25, 0.35]
unit = "m"
[env.ball]
default = [0.0, -0.5, 0.3]
unit = "m"
[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "panda_hand_tcp", target = "target" }
times = "final"
[[terms]]
name = "ball"
feature = "SphereDistance"
kind = "ineq"
args = { spheres = [["panda_hand_tcp", 0.05]], center = "ball", radius_b = 0.05 }
"""


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict]:
    code = main([*argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("plan")
    (d / "task.toml").write_text(TASK)
    rob = ikkt.robots.panda()
    tool, _ = rob.frame_pose(rob.home, "panda_hand_tcp")
    (d / "inside.toml").write_text(f"ball = {tool.tolist()}\n")  # the ball on the tool
    return d


def test_a_start_inside_an_obstacle_is_reported(folder: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    task, scene = str(folder / "task.toml"), str(folder / "inside.toml")
    code, data = _run(capsys, "plan", task, "--env", scene, "-o", str(folder / "in"))
    assert code == 0 and data["converged"]  # the constraints hold at t ≥ 1
    (v,) = data["start_violations"]
    assert (v["term"], v["kind"], v["time"], v["unit"]) == ("ball", "ineq", 0, "m")
    assert v["violation"] == pytest.approx(0.10)
    assert data["notes"][0].startswith("the start x0 (t=0) violates inequality term 'ball'")
    assert main(["plan", task, "--env", scene, "-o", str(folder / "in")]) == 0
    assert "note: the start x0 (t=0) violates inequality term 'ball' by 0.1 m" in (
        capsys.readouterr().out
    )
    code, data = _run(capsys, "plan", task, "-o", str(folder / "clear"))
    assert code == 0 and data["start_violations"] == [] and data["notes"] == []


def test_the_plan_csv_starts_at_x0_at_time_0_with_clean_times(folder: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["plan", str(folder / "task.toml"), "-o", str(folder / "p")]) == 0
    out = capsys.readouterr().out
    assert "(its first row, time 0, is the start x0)" in out
    plan = ikkt.Demonstration.load(folder / "p.npz")
    lines = (folder / "p.csv").read_text().splitlines()
    assert lines[0].split(",") == ["time", *plan.joint_names]
    assert len(lines) == 1 + 1 + plan.T  # header, x0, x_1..x_T
    times = [row.split(",")[0] for row in lines[1:]]
    assert times[:4] == ["0", "0.05", "0.1", "0.15"] and times[-1] == "0.6"
    table = np.loadtxt(folder / "p.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(table[0, 1:], plan.prefix[-1])
    np.testing.assert_array_equal(table[1:, 1:], plan.x)


def test_the_plan_csv_is_read_back(folder: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    task = str(folder / "task.toml")
    assert main(["plan", task, "-o", str(folder / "q")]) == 0
    capsys.readouterr()
    # --init takes the CSV's rows after x0 (it failed on a CSV before: no environment in it)
    code, data = _run(
        capsys, "plan", task, "--init", str(folder / "q.csv"), "-o", str(folder / "r")
    )
    assert code == 0 and data["converged"]
    np.testing.assert_allclose(
        ikkt.Demonstration.load(folder / "r.npz").x, ikkt.Demonstration.load(folder / "q.npz").x,
        atol=1e-6,
    )  # fmt: skip
    imported = str(folder / "imported.npz")
    assert main(["import", str(folder / "q.csv"), "--task", task, "-o", imported]) == 0
    capsys.readouterr()
    demo = ikkt.Demonstration.load(imported)
    np.testing.assert_allclose(demo.x, ikkt.Demonstration.load(folder / "q.npz").x, atol=1e-6)


def test_plot_refuses_a_motion_file_naming_what_shows_it(folder: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    (folder / "m.npz").write_bytes(b"PK\x03\x04\xa9 not json")
    assert main(["plot", str(folder / "m.npz")]) != 0
    err = capsys.readouterr().err
    assert "ikkt plot draws the figures of an experiment's JSON" in err
    assert "ikkt show" in err and "decode" not in err


def test_json_without_a_path_says_a_path_is_expected(capsys) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SystemExit) as exc:
        main(["show", "--json"])
    assert exc.value.code == 2
    assert "argument --json: expected a path after it" in capsys.readouterr().err


def test_init_tells_a_start_row_by_the_csv_time_column_not_by_its_rows(
    folder: Path, capsys
) -> None:  # type: ignore[no-untyped-def]
    """``--init`` reads a CSV's rows as ``x_t`` at ``t·τ``: the plan CSV's first row (time 0)
    is the start x0, a demonstration's CSV (from τ) has none. It guessed from the number of
    rows: a demonstration one step longer than the task lost its first row silently, a plan
    one step shorter was read with x0 as x_1."""
    from ikkt.cli.model_commands import _init
    from ikkt.errors import DemonstrationError, InvalidInputError
    from ikkt.task import load_task

    assert main(["plan", str(folder / "task.toml"), "-o", str(folder / "i")]) == 0
    capsys.readouterr()
    plan = ikkt.Demonstration.load(folder / "i.npz")
    pb = load_task(folder / "task.toml").problem()
    y = dict(plan.y)
    np.testing.assert_allclose(_init(str(folder / "i.csv"), pb, y), plan.x, atol=1e-12)
    demo_csv = plan.to_csv(folder / "i_demo.csv")  # x_1..x_T at τ..Tτ, no start row
    np.testing.assert_allclose(_init(str(demo_csv), pb, y), plan.x, atol=1e-12)
    longer = plan.copy(x=np.vstack([plan.x, plan.x[-1]])).to_csv(folder / "long.csv")
    with pytest.raises(DemonstrationError, match=f"T={pb.T + 1} time steps"):
        _init(str(longer), pb, y)  # T + 1 rows from τ: not a plan's
    shorter = plan.copy(x=plan.x[:-1]).to_csv(folder / "short.csv", start=True)
    with pytest.raises(InvalidInputError, match="first row, at time 0, is the start x0"):
        _init(str(shorter), pb, y)  # T rows from time 0: a plan of T - 1 steps


def test_the_violation_messages_name_the_task_file_only_under_its_commands(
    folder: Path, capsys
) -> None:  # type: ignore[no-untyped-def]
    """A demonstration through the obstacle: ``ikkt learn`` names the task file's [learn] keys
    (constraint_tol, constraint_violations) in its error; Python's ikkt.learn and the folds'
    summary outside a task command (``ikkt reproduce``'s path) name LearnOptions only (they
    said "from the command line both are keys of the task file's [learn] table" too)."""
    from ikkt.learning.heldout_notes import violation_summary
    from ikkt.learning.kkt import ViolationNote
    from ikkt.learning.options import options_in_task_file
    from ikkt.task import load_task

    task = str(folder / "task.toml")
    assert main(["plan", task, "-o", str(folder / "v")]) == 0
    capsys.readouterr()
    plan = ikkt.Demonstration.load(folder / "v.npz")
    pb = load_task(task).problem()
    tool, _ = pb.robot.frame_pose(plan.x[pb.T // 2], "panda_hand_tcp")
    through = plan.copy(y={**plan.y, "ball": tool}, name="through")  # the ball on its path
    through.save(folder / "through.npz")
    out = str(folder / "m.json")
    assert (
        main(["learn", task, str(folder / "through.npz"), "--estimator", "plain", "-o", out]) == 2
    )
    err = capsys.readouterr().err
    assert "(demonstration 'through') violates the problem's constraints" in err
    assert "keys of the task file's [learn] table: constraint_tol = 0.05" in err
    with pytest.raises(ikkt.errors.DemonstrationError) as exc:
        ikkt.learn(pb, [through])
    assert "'through') violates" in str(exc.value) and "task file" not in str(exc.value)
    notes = [[ViolationNote("a.npz", "ball", "ineq", 0.01, 1e-3)]]
    assert "task file" not in violation_summary(notes)[0]
    with options_in_task_file():
        assert "task file's [learn] table" in violation_summary(notes)[0]


def test_a_scene_name_that_is_not_in_the_file_lists_them(folder: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """``--scene run9`` in a file of run1..run5 said only "has no scene 'run9'"."""
    (folder / "many.toml").write_text("[scenes.run1]\nball = [0, -0.5, 0.3]\n[scenes.run2]\n")
    env, out = str(folder / "many.toml"), str(folder / "x")
    code, data = _run(capsys, "plan", str(folder / "task.toml"), "--env", env, "--scene", "run3",
                      "-o", out)  # fmt: skip
    assert code == 2 and "has no scene 'run3'" in data["error"], data
    assert "did you mean 'run2' or 'run1'?" in data["error"], data
    assert "(scenes: run1, run2)" in data["error"], data
