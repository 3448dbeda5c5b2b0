"""Recordings of different durations: ``--duration keep`` gives each its own horizon.

Demonstrators rarely move at the task's planned speed. Time-scaling a faster or slower motion
onto the task's horizon scales its velocities and accelerations (by the factor and its
square), so θ of the motion costs is biased; with ``duration="keep"`` each demonstration keeps
its duration on its own horizon and is learned with the task's problem built for that horizon
(:meth:`ikkt.task.Task.with_horizon`).

* ``to_demonstration(duration="keep")``: ``T_d = round(D/τ)`` steps of ``D/T_d``, time scale 1;
  refused beyond 5× the horizon (a time unit);
* ``Task.with_horizon``: the same task, its phase times resolved anew, an error naming the
  horizon for a time it does not hold;
* ``ikkt import --duration keep`` then ``ikkt learn``: optimal motions of 0.64–0.96 s for a
  0.8 s task give θ within noise of θ*, where the time-scaled ones do not (exact recordings);
  ``--refine`` is refused with own horizons, by ``ikkt learn`` and ``ikkt evaluate`` alike;
* ``ikkt evaluate`` on them: each left-out scene planned and judged on its own horizon (the
  learned rows reproduce the exact motions, uniform θ does not; ProMP/DMP on the scene's T).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.cli import main
from ikkt.cli.learned import demos_on_horizons
from ikkt.demos.recordings import Recording, to_demonstration
from ikkt.errors import RecordingError, TaskError
from ikkt.learning.task_fit import target_distance
from ikkt.task import Task, load_scenes, load_task
from test_cli_workflow import SCENES, TASK, THETA  # noqa: E402

DURATIONS = {"a": 0.64, "b": 0.96, "c": 0.8}


def _write_recordings(task: Task, folder: Path) -> None:
    """Optimal motions at θ* of each scene's duration, as CSV recordings at the task's rate."""
    folder.mkdir()
    for scene in load_scenes(folder.parent / "scenes.toml"):
        T = round(DURATIONS[scene.name] / task.horizon.tau)
        own = task.with_horizon(T, task.horizon.tau)
        pb = own.problem()
        sol = ikkt.optimize(pb, THETA, own.environment(scene))
        assert sol.converged
        x = np.vstack([pb.x0, sol.x])
        t = np.arange(T + 1) * pb.tau
        head = "time," + ",".join(pb.robot.joint_names)
        rows = [f"{ti:.9f}," + ",".join(f"{v:.12g}" for v in q) for ti, q in zip(t, x, strict=True)]
        (folder / f"{scene.name}.csv").write_text("\n".join([head, *rows]) + "\n")


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("own_horizon")
    (d / "task.toml").write_text(TASK)
    (d / "scenes.toml").write_text(SCENES)
    _write_recordings(load_task(d / "task.toml"), d / "rec")
    return d


def test_keep_gives_the_motion_its_own_horizon(folder: Path) -> None:
    task = load_task(folder / "task.toml")
    pb = task.problem()
    t = np.linspace(0.0, 1.2, 31)  # 1.2 s at 25 Hz: 1.5× the 0.8 s horizon
    q = np.tile(pb.x0, (t.size, 1))
    q[:, 0] += 0.2 * (1 - np.cos(np.pi * t / 1.2))
    rec = Recording(t=t, q=q, joint_names=pb.robot.joint_names, source="slow.csv")
    demo = to_demonstration(rec, pb, task.environment(), duration="keep", trim_rest=False)
    meta = demo.metadata["recording"]
    assert demo.T == 30 and demo.tau == pb.tau and meta["steps"] == 30
    assert meta["time_scale"] == 1.0 and meta["motion_duration_s"] == pytest.approx(1.2)
    np.testing.assert_allclose(demo.x, q[1:], atol=1e-12)  # on its own grid: the samples
    scaled = to_demonstration(rec, pb, task.environment(), trim_rest=False)
    assert scaled.T == pb.T and scaled.metadata["recording"]["time_scale"] == pytest.approx(2 / 3)
    ms = Recording(t=1000 * t, q=q, joint_names=pb.robot.joint_names, source="ms.csv")
    with pytest.raises(RecordingError, match=r"1\.5e\+03× the problem's horizon .*time unit"):
        to_demonstration(ms, pb, duration="keep", trim_rest=False)  # milliseconds as seconds


def test_with_horizon_resolves_times_anew(folder: Path) -> None:
    task = load_task(folder / "task.toml")
    assert task.with_horizon(task.horizon.T, task.horizon.tau) is task
    longer = task.with_horizon(30, 0.04)
    pb = longer.problem()
    assert pb.T == 30 and pb.tau == 0.04 and pb.parameters == task.problem().parameters
    assert [int(t.times[-1]) for t in pb.terms if t.name == "reach"] == [30]  # "final"
    data = dict(task.data)
    data["terms"] = [*data["terms"], {"name": "mid", "feature": "JointVelocity", "times": 15}]
    with_step = Task(data, base_dir=folder)
    with pytest.raises(TaskError, match=r"on the horizon of T = 10 steps of 0\.04 s .*15"):
        with_step.with_horizon(10, 0.04)


def test_import_keep_then_learn_recovers_theta(folder: Path, capsys) -> None:
    task, scenes = str(folder / "task.toml"), str(folder / "scenes.toml")
    recs = [str(p) for p in sorted((folder / "rec").glob("*.csv"))]
    for mode in ("keep", "scale"):
        argv = ["import", *recs, "--task", task, "--env", scenes, "--duration", mode]
        assert main([*argv, "-o", str(folder / mode)]) == 0
    out = capsys.readouterr().out
    assert "its own horizon T = 16 steps of 0.04 s" in out  # a: 0.64 s
    assert out.count("its own horizon T =") == 2  # c lasts the task's 0.8 s: on its horizon
    truth = np.array(list(THETA.values())) / sum(THETA.values())
    errors = {}
    for mode in ("keep", "scale"):
        demos = [str(p) for p in sorted((folder / mode).glob("*.npz"))]
        argv = ["learn", task, *demos, "--estimator", "plain", "-o", str(folder / f"{mode}.json")]
        assert main(argv) == 0
        text = capsys.readouterr().out
        assert ("on their own horizons (imported with --duration keep): a, b" in text) == (
            mode == "keep"
        )
        theta = ikkt.LearnedModel.load(folder / f"{mode}.json").theta
        est = np.array([theta[k] for k in THETA]) / sum(theta[k] for k in THETA)
        errors[mode] = float(np.max(np.abs(est - truth) / truth))
    # exact optimal motions: their own horizons give θ*; time-scaled, they are not optimal
    assert errors["keep"] < 1e-4 and errors["scale"] > 0.05, errors
    demos = [str(p) for p in sorted((folder / "keep").glob("*.npz"))]
    # the plans of θ* on each demonstration's own horizon are the demonstrations
    loaded, pbs = demos_on_horizons(load_task(task), load_task(task).problem(), demos)
    assert [p.T for p in pbs] == [16, 24, 20]
    assert target_distance(pbs, THETA, loaded) < 1e-6
    assert main(["learn", task, *demos, "-o", str(folder / "k.json"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["own_horizons"] == ["a", "b"]
    said = []
    for argv in (["learn", task, *demos, "-o", str(folder / "r.json")], ["evaluate", task, *demos]):
        assert main([*argv, "--refine"]) == 2  # ikkt evaluate --refine: ikkt learn's refusal
        said.append(capsys.readouterr().err.strip().splitlines()[-1])
    assert said[0] == said[1]
    assert "--refine matches motions on the task's horizon; a, b have their own" in said[0]


def test_evaluate_judges_each_scene_on_its_own_horizon(folder: Path, capsys) -> None:
    """``ikkt evaluate`` on recordings imported with ``--duration keep`` (it refused them):
    each left-out scene planned on its own horizon with the θ ``ikkt learn`` writes from the
    others; exact optimal motions, so the learned rows reproduce them and uniform θ does not;
    the ProMP/DMP baselines predict on the scene's own T; the plans file says each scene's."""
    task = str(folder / "task.toml")
    keep = folder / "keep_eval"
    recs = [str(p) for p in sorted((folder / "rec").glob("*.csv"))]
    argv = ["import", *recs, "--task", task, "--env", str(folder / "scenes.toml")]
    assert main([*argv, "--duration", "keep", "-o", str(keep)]) == 0
    demos = [str(p) for p in sorted(keep.glob("*.npz"))]
    capsys.readouterr()
    plans = folder / "plans.json"
    argv = ["evaluate", task, *demos, "--draws", "3", "--workers", "1", "--plans", str(plans)]
    assert main([*argv, "--json"]) == 0
    body = json.loads(capsys.readouterr().out)
    assert body["own_horizons"] == ["a", "b"]
    rows = body["heldout"]
    for method in ("robust", "plain"):
        rms = [r["rms_joint"] for r in rows if r["method"] == method]
        assert len(rms) == 3 and max(rms) < 1e-8, (method, rms)
    # measured: robust 1.5e-12–3.3e-12 rad, plain ≤ 3.1e-11, uniform 9.5e-4–1.4e-3
    uniform = [r["rms_joint"] for r in rows if r["method"] == "uniform"]
    assert min(uniform) > 1e-4
    primitives = [r for r in rows if r["method"] in ("promp", "dmp")]
    assert len(primitives) == 6 or body["skipped"]  # without movement-primitives: skipped
    assert all(r["rms_joint"] is not None for r in primitives), primitives
    saved = json.loads(plans.read_text())
    steps = {s["name"]: len(s["plans"]["robust"]["x"]) for s in saved["scenes"]}
    assert steps == {"a": 16, "b": 24, "c": 20}
    assert {s["name"]: s.get("T") for s in saved["scenes"]} == {"a": 16, "b": 24, "c": None}
    assert main(["inspect", str(plans)]) == 0
    assert "  on their own horizons: a (T = 16), b (T = 24)\n" in capsys.readouterr().out
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "on their own horizons (imported with --duration keep), each planned" in text
    assert "robust" in text and "uniform" in text
