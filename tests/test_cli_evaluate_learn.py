"""``ikkt evaluate`` judges the θ ``ikkt learn`` writes: its learner is ``learn_theta`` itself
(src/ikkt/cli/learned.py), with ``ikkt learn``'s overrides parsed by the same argument
block and applied to the task's ``[learn]`` table by the same function.

Two situations where ``ikkt learn`` does not write the robust fit's θ: the robust fit fails
(provoked in one fold), and it is "far" from the recordings while plain inverse KKT's plans
come closer to the targets (the starter reach taught by a teacher that also keeps a home
posture, recordings as imported: tests/test_cli_learn_far.py). Before, the "robust" row
judged the robust fit there: 33.3 mm from the held-out motions where ``ikkt learn``'s θ (plain
inverse KKT's) plans them 42.9 mm away.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
from typing import Any

import pytest

import ikkt
from ikkt.cli import learned as cli_learned
from ikkt.cli import main, model_commands
from ikkt.demos import Demonstration, add_noise
from ikkt.errors import LearningError
from ikkt.learning import heldout
from ikkt.task import load_task
from reach_cases import reach_task, saved_demos
from test_cli_learn_far import far_recordings

QUICK = ("--draws", "0", "--no-primitives", "--workers", "1")


def _cli(*argv: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(list(argv)) == 0
    return out.getvalue()


@pytest.fixture(scope="module")
def far(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """The starter reach (T = 50) and three recordings of a teacher that also keeps a posture,
    imported: the task file and the demonstrations."""
    return far_recordings(tmp_path_factory.mktemp("far_eval"))


@pytest.fixture(scope="module")
def exact(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """A reach with a posture term (T = 10) and three optimal demonstrations of it."""
    d = tmp_path_factory.mktemp("exact_eval")
    (d / "task.toml").write_text(reach_task())
    files = saved_demos(load_task(d / "task.toml").problem(), d)
    return d / "task.toml", files


def _evaluate(task: Path, demos: list[str], *extra: str) -> dict[str, Any]:
    return json.loads(_cli("evaluate", str(task), *demos, *QUICK, "--json", *extra))


def _rows(out: dict[str, Any], method: str) -> dict[int, dict[str, Any]]:
    return {r["fold"]: r for r in out["heldout"] if r["method"] == method}


def test_a_far_fold_keeps_the_theta_ikkt_learn_keeps(far, tmp_path: Path) -> None:
    """Every fold's robust fit is far and plain inverse KKT's plans reach the targets: the
    "robust" row plans with the θ ``ikkt learn`` writes from the fold's training
    demonstrations (plain's), and says so per fold, below the table and in the verdict."""
    task, demos = far
    out = _evaluate(task, demos, "--timing", "import")
    rows = _rows(out, "robust")
    assert len(rows) == 3
    for i, row in rows.items():
        fit = out["fits"][f"robust/{i}"]
        assert fit["estimator"] == row["estimator"]
        assert fit["estimator"] == "plain (closer to the demonstrations' targets than robust)"
        assert fit["target_distance"]["plain"] < 1.0 < fit["target_distance"]["robust"]
        assert out["thetas"][f"robust/{i}"] == out["thetas"][f"plain/{i}"]
        assert row["rms_task"] == _rows(out, "plain")[i]["rms_task"]
    assert all("estimator" not in r for r in _rows(out, "plain").values())
    # fold 0 against ikkt learn on its training demonstrations: the model file's θ
    train = [d for d in demos if Path(d).stem != out["heldout"][0]["scene"]]
    model = tmp_path / "m.json"
    _cli("learn", str(task), *train, "-o", str(model), "--timing", "import")
    written = ikkt.LearnedModel.load(model)
    assert out["thetas"]["robust/0"] == pytest.approx(written.theta, rel=1e-12)
    pb = load_task(task).problem()
    learned = cli_learned.learn_theta(
        pb, [Demonstration.load(d) for d in train], load_task(task).learn_options(),
        timing="import",
    )  # fmt: skip
    assert learned.planning_theta() == pytest.approx(written.theta_for(pb), rel=1e-12)
    plans = tmp_path / "plans.json"
    text = _cli("evaluate", str(task), *demos, *QUICK, "--timing", "import", "--plans", str(plans))
    note = (
        "robust: in 3 of 3 folds (left out: a, b, c) the robust fit found no optimal motion of "
        "the family near the recordings and plain inverse KKT's θ plans the training scenes "
        "closer to their targets: θ is plain inverse KKT's there, as ikkt learn writes it"
    )
    assert note in text.splitlines()
    assert "robust (plain inverse KKT's θ in 3 of 3 folds, as ikkt learn):" in text
    # ikkt inspect of the plans file says it as ikkt evaluate said it
    assert f"  {note}" in _cli("inspect", str(plans)).splitlines()


def test_a_fold_whose_robust_fit_fails_falls_back_to_plain(far, monkeypatch) -> None:
    """The robust fit raises in the fold that leaves out ``b`` (``ikkt learn`` would write
    plain inverse KKT's θ): that fold's robust row is plain's, the row and the note say
    why; with the timing fitted the other folds keep robust's θ or plain's as ``ikkt learn``
    chooses."""
    task, demos = far
    real = ikkt.learn_robust

    def failing(problem: Any, train: Any, options: Any) -> Any:
        if "b" not in [d.name for d in train]:
            raise LearningError("provoked: no fit for this fold")
        return real(problem, train, options)

    monkeypatch.setattr(ikkt, "learn_robust", failing)
    out = _evaluate(task, demos)
    rows, plain = _rows(out, "robust"), _rows(out, "plain")
    fold = next(i for i, r in rows.items() if r["scene"] == "b")
    assert rows[fold]["estimator"] == "plain (robust failed)"
    assert out["fits"][f"robust/{fold}"]["robust_error"] == "provoked: no fit for this fold"
    assert out["thetas"][f"robust/{fold}"] == out["thetas"][f"plain/{fold}"]
    assert rows[fold]["rms_task"] == plain[fold]["rms_task"] and out["failed"] == {}
    assert all(rows[i]["estimator"] != "plain (robust failed)" for i in rows if i != fold)
    text = _cli("evaluate", str(task), *demos, *QUICK)
    assert (
        "robust: in 1 of 3 folds (left out: b) the robust fit failed (provoked: no fit for "
        "this fold): θ is plain inverse KKT's there, as ikkt learn writes it"
    ) in text


def test_the_overrides_reach_the_learners_as_ikkt_learns(exact, tmp_path, monkeypatch) -> None:
    """``--exclude``, ``--sigma``, ``--timing``, ``--ridge``, ``--active-tol`` and ``--method``
    reach every fold's learners as ``ikkt learn`` passes them: posture at 0 in every θ, σ the
    robust fit's."""
    task, demos = exact
    seen: dict[str, list[Any]] = {"robust": [], "plain": []}
    real_robust, real_quietly = ikkt.learn_robust, heldout.learn_quietly

    def robust(problem: Any, train: Any, options: Any) -> Any:
        seen["robust"].append(options)
        return real_robust(problem, train, options)

    def quietly(problem: Any, train: Any, options: Any) -> Any:
        seen["plain"].append(options)
        return real_quietly(problem, train, options)

    monkeypatch.setattr(ikkt, "learn_robust", robust)
    monkeypatch.setattr(cli_learned, "learn_quietly", quietly)
    monkeypatch.setattr(heldout, "learn_quietly", quietly)
    overrides = ["--exclude", "posture", "--sigma", "2e-4", "--timing", "onset",
                 "--ridge", "1e-9", "--active-tol", "1e-5", "--method", "sphere"]  # fmt: skip
    out = _evaluate(task, demos, *overrides)
    for key, theta in out["thetas"].items():
        if key.startswith(("robust/", "plain/")):
            assert theta["posture"] == 0.0 and theta["reach"] > 0, key
    assert len(seen["robust"]) == 3 and len(seen["plain"]) == 6  # learn_theta's start, plain
    for opts in seen["robust"]:
        assert (opts.sigma, opts.exclude, opts.timing) == (2e-4, ("posture",), "onset")
    for opts in seen["plain"]:
        assert (opts.exclude, opts.ridge, opts.active_tol, opts.method) == (
            ("posture",), 1e-9, 1e-5, "sphere"
        )  # fmt: skip
    evaluated = (seen["robust"][0], seen["plain"][0])
    seen["robust"].clear(), seen["plain"].clear()
    _cli("learn", str(task), *demos, "-o", str(tmp_path / "m.json"), *overrides)
    assert (seen["robust"][0], seen["plain"][0]) == evaluated


def test_estimator_plain_judges_plain_inverse_kkt(exact, monkeypatch) -> None:
    """``--estimator plain``: ``ikkt learn``'s θ is plain inverse KKT's, its one learned row
    (no robust fit runs)."""
    task, demos = exact

    def never(*args: Any) -> Any:
        raise AssertionError("the robust fit ran")

    monkeypatch.setattr(ikkt, "learn_robust", never)
    out = _evaluate(task, demos, "--estimator", "plain")
    assert set(out["aggregate"]) == {"plain", "uniform"}
    assert {r["estimator"] for r in _rows(out, "plain").values()} == {"plain"}
    assert out["aggregate"]["plain"]["failed"] == 0


@pytest.mark.parametrize(
    "bad",
    [
        ["--sigma", "0"],
        ["--sigma", "1e120"],
        ["--ridge", "-1"],
        ["--active-tol", "nan"],
        ["--estimator", "robustly"],
        ["--timing", "later"],
        ["--method", "cube"],
        ["--exclude", "postur"],
        ["--exclude", "transition,reach,posture"],
    ],
)
def test_bad_overrides_get_ikkt_learns_errors(exact, tmp_path, capsys, bad) -> None:
    """The same message from both commands (exit code 2), before anything is learned."""
    task, demos = exact
    said = []
    for argv in (["learn", str(task), *demos, "-o", str(tmp_path / "m.json")],
                 ["evaluate", str(task), *demos, *QUICK]):  # fmt: skip
        try:
            code = main([*argv, *bad])
        except SystemExit as exc:  # argparse's
            code = exc.code
        assert code == 2
        err = capsys.readouterr().err.replace(f"ikkt {argv[0]}", "ikkt COMMAND")
        said.append(err.strip().splitlines()[-1])
    assert said[0] == said[1] and said[0].startswith("error: ")
    assert not (tmp_path / "m.json").exists()


@pytest.fixture(scope="module")
def noisy(exact, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """``exact``'s demonstrations with 2e-3 rad of noise: trajectory matching moves θ."""
    task, files = exact
    d = tmp_path_factory.mktemp("noisy_eval")
    demos = add_noise([Demonstration.load(f) for f in files], 2e-3, 0)
    return task, [str(demo.save(d / f"{demo.name}.npz")) for demo in demos]


@pytest.mark.parametrize("estimator", ["plain", "robust"])
def test_refine_judges_the_theta_ikkt_learn_refine_writes(noisy, tmp_path, estimator) -> None:
    """``--refine``: every fold's θ is the one ``ikkt learn --refine`` on the fold's training
    demonstrations writes (trajectory matching from the fold's learned θ, which it moves from
    plain inverse KKT's noise-biased θ; the robust fit's, maximum likelihood already, it leaves
    where it is), planned as that model file plans, its row named ``<estimator>+refine``; the
    comparison row is not refined."""
    task, demos = noisy
    refine = ("--estimator", estimator, "--refine", "--refine-tol", "1e-3")
    out = _evaluate(task, demos, *refine)
    before = _evaluate(task, demos, "--estimator", estimator)
    name = f"{estimator}+refine"
    methods = {r["method"] for r in out["heldout"]}
    assert name in methods and estimator not in methods - {"plain"}  # the learned row's name
    assert ("plain" in methods) == (estimator == "robust")  # the comparison, not refined
    for i in range(len(demos)):
        refined = out["fits"][f"{name}/{i}"]["refined"]
        assert refined["theta_start"] == before["thetas"][f"{estimator}/{i}"]
        assert refined["kept"] and refined["start"] == estimator
        moved = out["thetas"][f"{name}/{i}"]
        if estimator == "plain":
            assert refined["rms"] < 0.9 * refined["rms_start"]
            assert moved != pytest.approx(refined["theta_start"], rel=1e-3)
        else:  # the comparison: plain inverse KKT as it was
            assert out["thetas"][f"plain/{i}"] == before["thetas"][f"plain/{i}"]
            assert "refined" not in out["fits"][f"plain/{i}"]
    train = [d for d in demos if Path(d).stem != out["heldout"][0]["scene"]]
    model = tmp_path / "m.json"
    _cli("learn", str(task), *train, "-o", str(model), *refine)
    written = ikkt.LearnedModel.load(model)
    assert written.provenance["refined"]["theta_start"] == before["thetas"][f"{estimator}/0"]
    assert out["thetas"][f"{name}/0"] == pytest.approx(written.theta, rel=1e-12)
    pb = load_task(task).problem()
    fold = cli_learned.learner(load_task(task).learn_options(), estimator, refine_tol=1e-3)
    learned = fold(pb, [Demonstration.load(d) for d in train])
    assert learned.planning_theta() == pytest.approx(written.theta_for(pb), rel=1e-12)


def test_refine_is_refused_as_ikkt_learn_refuses_it(exact, tmp_path, capsys, monkeypatch) -> None:
    """A demonstration that starts elsewhere than the task's x0: ``ikkt learn --refine`` and
    ``ikkt evaluate --refine`` say the same, before anything is learned (no fold runs)."""
    task, demos = exact
    pb = load_task(task).problem()
    moved = Demonstration.load(demos[1]).copy(prefix=pb.prefix + 0.01)
    files = [demos[0], str(moved.save(tmp_path / "moved.npz")), demos[2]]

    def never(*args: Any) -> Any:
        raise AssertionError("learned before refusing")

    monkeypatch.setattr(model_commands, "learn_theta", never)  # ikkt learn's
    monkeypatch.setattr(cli_learned, "learn_theta", never)  # ikkt evaluate's learner
    said = []
    for argv in (["learn", str(task), *files, "-o", str(tmp_path / "m.json")],
                 ["evaluate", str(task), *files, *QUICK]):  # fmt: skip
        assert main([*argv, "--refine"]) == 2
        said.append(capsys.readouterr().err.strip().splitlines()[-1])
    assert said[0] == said[1]
    assert "--refine: refine_theta: " in said[0] and "moved.npz" in said[0]
    assert "starts elsewhere than the problem's prefix" in said[0]
