"""Progress, verbosity and optional packages on the command line (cli/output.py, cli/extras.py).

* the library's progress hook (:mod:`ikkt.progress`) is silent without a reporter and tells an
  installed one about nested tasks;
* ``-v``/``-vv``/``-q`` work before and after the subcommand, also for delegated commands;
* ``ikkt reproduce box-slide`` piped has no control characters and prints a line per stage
  with ``-v`` (test_box_slide_quick_run.py, on the quick run made once there); on a terminal
  (a pty) ``ikkt reproduce drawer`` draws progress bars (test_experiments_drawer.py, on its
  quick run);
* ``--plots`` without matplotlib fails before the experiment is even imported, with the
  install command.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ikkt import progress
from ikkt.cli import main, output
from ikkt.optional import extra_hint


class Recorder:
    """A reporter that records what it hears."""

    def __init__(self) -> None:
        self.events: list[tuple[str, tuple[str, ...], int]] = []

    def start(self, task: progress.Task) -> None:
        self.events.append(("start", task.path, task.done))

    def advance(self, task: progress.Task, n: int) -> None:
        self.events.append(("advance", task.path, task.done))

    def finish(self, task: progress.Task) -> None:
        self.events.append(("finish" + ("!" if task.failed else ""), task.path, task.done))


# ------------------------------------------------------------------------------ the hook
def test_progress_is_silent_without_a_reporter() -> None:
    assert not progress.active()
    items = [1, 2, 3]
    assert list(progress.track(items, "loop")) == items
    with progress.task("work", total=2) as t:
        t.advance()
        t.advance()
    assert t.done == 2 and t.parent is None


def test_progress_tells_a_reporter_about_nested_tasks() -> None:
    rec = Recorder()
    with progress.reporting(rec):
        assert progress.active()
        with progress.stage("stage"):
            for _ in progress.track(range(2), "inner", unit="demo"):
                pass
    assert not progress.active()  # restored
    assert rec.events == [
        ("start", ("stage",), 0),
        ("start", ("stage", "inner"), 0),
        ("advance", ("stage", "inner"), 1),
        ("advance", ("stage", "inner"), 2),
        ("finish", ("stage", "inner"), 2),
        ("finish", ("stage",), 0),
    ]


def test_progress_marks_a_failed_task_but_not_a_loop_left_early() -> None:
    rec = Recorder()
    with progress.reporting(rec):
        with pytest.raises(ValueError), progress.task("failing", total=3):
            raise ValueError("boom")
        for i in progress.track(range(5), "left early"):
            if i == 1:
                break
    assert ("finish!", ("failing",), 0) in rec.events
    assert rec.events[-1] == ("finish", ("left early",), 1)


def test_learning_reports_its_loops() -> None:
    """The library's own loops (here: inverse KKT over the demonstrations) are reported."""
    import numpy as np

    import ikkt
    from learning_cases import environments, make_demos, random_theta, synthetic_problem

    pb = synthetic_problem(1, n_params=3)
    rng = np.random.default_rng(0)
    demos, _ = make_demos(pb, random_theta(pb, rng), environments(pb, rng, 3))
    rec = Recorder()
    with progress.reporting(rec):
        ikkt.learn(pb, demos)
    assert ("finish", ("inverse KKT",), 3) in rec.events


# ------------------------------------------------------------------------------ flags
def test_split_flags_anywhere_until_double_dash() -> None:
    flags, rest = output.split_flags(["reproduce", "-v", "box-slide", "-v", "--quick"])
    assert flags == output.Flags(verbose=2) and rest == ["reproduce", "box-slide", "--quick"]
    flags, rest = output.split_flags(["show", "--", "-v"])
    assert flags.verbose == 0 and rest == ["show", "--", "-v"]
    assert output.split_flags(["-vv", "reach"])[0].verbose == 2
    assert output.split_flags(["reach", "--quiet"])[0].quiet
    with pytest.raises(ValueError, match="contradict"):
        output.split_flags(["-q", "reach", "-v"])
    assert output.Flags(verbose=2).argv() == ["-v", "-v"] and output.Flags(quiet=True).argv() == [
        "-q"
    ]


def test_flags_after_a_delegated_subcommand_reach_ikkt_not_the_command(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "box-slide", "--seed", "x", "-v"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "-v" not in err.replace("--seed", "")


def test_quiet_prints_nothing_but_errors_and_asked_for_json(tmp_path: Path, capsys) -> None:
    assert main(["reach", "--T", "10", "-q"]) == 0
    assert capsys.readouterr() == ("", "")
    assert main(["-q", "inspect", str(tmp_path / "missing.npz")]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("error:")
    task = tmp_path / "t.toml"
    assert main(["-q", "init", "--robot", "panda", "-o", str(task)]) == 0
    assert main(["-q", "check", str(task), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_vv_shows_the_solver_iterations_and_v_does_not(capsys) -> None:
    assert main(["reach", "--T", "10", "-v"]) == 0
    assert "debug" not in capsys.readouterr().err
    assert main(["reach", "--T", "10", "-vv"]) == 0
    err = capsys.readouterr().err
    assert "debug ikkt.solve" in err and err.count("\n") > 5


# ------------------------------------------------------------------------------ optional packages
def _blocked(module: str, argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    """``ikkt argv`` in a Python where ``module`` cannot be imported; reports on exit whether
    the experiment module and the heavy modules were imported (stderr line
    ``IMPORTED <bool> <list>``)."""
    shim = textwrap.dedent(
        f"""
        import atexit, importlib.abc, sys
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == {module!r} or name.startswith({module!r} + "."):
                    raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
                return None
        sys.meta_path.insert(0, Block())
        atexit.register(lambda: print("IMPORTED",
                        "ikkt.experiments.box_slide" in sys.modules,
                        sorted(m for m in ("scipy", "pinocchio", "ikkt.problem")
                               if m in sys.modules), file=sys.stderr))
        from ikkt.cli import main
        sys.exit(main({argv!r}))
        """
    )
    return subprocess.run(
        [sys.executable, "-c", shim], cwd=cwd, capture_output=True, text=True, timeout=120
    )


def test_plots_without_matplotlib_fail_before_any_work(tmp_path: Path) -> None:
    out = tmp_path / "box.json"
    t0 = time.perf_counter()
    proc = _blocked(
        "matplotlib",
        ["reproduce", "box-slide", "--json", str(out), "--plots", str(tmp_path / "f")],
        tmp_path,
    )
    seconds = time.perf_counter() - t0  # reported, not asserted (a shared machine)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert lines[0].startswith("error: ikkt reproduce box-slide --plots needs matplotlib")
    assert "[plot]'" in lines[0] and "pip install 'matplotlib>=3.7'" in lines[0]
    # neither the experiment nor SciPy, pinocchio or the core were imported: the refusal costs
    # the interpreter's start and numpy (≈ 0.3 s on 2 busy cores), not the ≈ 1 s of `import ikkt`
    assert lines[-1] == "IMPORTED False []"
    assert not out.exists() and not (tmp_path / "f").exists()
    print(f"--plots without matplotlib: exit 2 after {seconds:.2f} s (whole process)")


def test_plot_and_show_check_their_extras(tmp_path: Path) -> None:
    proc = _blocked("matplotlib", ["plot", str(tmp_path / "x.json")], tmp_path)
    assert proc.returncode == 2 and extra_hint("plot") in proc.stderr
    proc = _blocked("viser", ["show", str(tmp_path / "x.npz")], tmp_path)
    assert proc.returncode == 2 and extra_hint("viewer") in proc.stderr
    proc = _blocked("robotic", ["bench", "peers", "--quick"], tmp_path)
    assert proc.returncode == 2 and extra_hint("bench") in proc.stderr
    assert "liblapack3" in proc.stderr
