"""``ikkt learn`` on recordings of a richer cost than the task's features: the teacher also
keeps a home posture, which the starter task (``ikkt init``) has no term for. The robust fit
then finds no optimal motion of the family near the recordings, and its joint-space θ gives up
the reach for the posture (on the PR2 drawer teacher the same situation makes robust's θ the
better one: tests/test_robust_mismatch.py). ``ikkt learn`` compares the plans of both θ in the
task's target features and keeps plain inverse KKT's here, and says why."""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.cli import main
from ikkt.task import load_scenes, load_task
from test_robust_upsampled import SCENES  # the starter reach's three scenes

POSTURE = """
[[terms]]
name = "posture"
feature = "JointPosition"
args = { target = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785] }
times = "all"
"""


def _cli(*argv: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(list(argv)) == 0
    return out.getvalue()


def far_recordings(d: Path) -> tuple[Path, list[str]]:
    """In ``d``: the starter reach's task file (``ikkt init``, T = 50) and three recordings of
    a teacher that also keeps a posture, imported: the task file and the demonstrations."""
    task, teacher = d / "task.toml", d / "teacher.toml"
    _cli("init", "--robot", "panda", "-o", str(task))
    teacher.write_text(task.read_text() + POSTURE)
    (d / "scenes.toml").write_text(SCENES)
    scenes = str(d / "scenes.toml")
    theta = "transition=1,reach=1,posture=0.3"
    _cli("simulate", str(teacher), "--env", scenes, "--theta", theta, "--noise", "1e-4",
         "--rate", "100", "-o", str(d / "rec"))  # fmt: skip
    recs = sorted(str(p) for p in (d / "rec").glob("*.csv"))
    _cli("import", *recs, "--task", str(task), "--env", scenes, "-o", str(d / "demos"))
    return task, sorted(str(p) for p in (d / "demos").glob("*.npz"))


@pytest.fixture(scope="module")
def learned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    d = tmp_path_factory.mktemp("far")
    task, demos = far_recordings(d)
    # the grid values as imported (``--timing import``): the robust fit starts from the
    # forward solver's motions and its θ gives up the reach
    out = _cli(
        "learn", str(task), *demos, "-o", str(d / "model.json"), "--json", "--timing", "import"
    )
    return d, json.loads(out)


def _target_miss(d: Path, theta: dict[str, float]) -> float:
    """Largest distance [m] of the planned final tool position from the scenes' targets."""
    task = load_task(d / "task.toml")
    pb = task.problem()
    worst = 0.0
    for sc in load_scenes(d / "scenes.toml"):
        y = {k: np.asarray(v, dtype=float) for k, v in sc.values.items()}
        sol = ikkt.optimize(pb, theta, y=y)
        assert sol.converged
        p = np.asarray(pb.robot.frame_pose(sol.x[-1], "panda_hand_tcp")[0])
        worst = max(worst, float(np.linalg.norm(p - y["target"])))
    return worst


def test_the_model_keeps_plain_theta_when_robust_is_far_from_the_recordings(learned) -> None:
    d, out = learned
    rob = out["robust"]
    assert rob["from_forward"] is True and rob["explained"] is False
    assert out["estimator"] == "plain (closer to the demonstrations' targets than robust)"
    dist = rob["target_distance"]
    assert dist["plain"] < 1.0 < 5.0 < dist["robust"]  # 0.20 and 9.9 of the terms' scales
    model = json.loads((d / "model.json").read_text())
    assert model["theta"] == pytest.approx(out["theta"])
    assert out["theta"] == pytest.approx(rob["theta_kkt"])
    assert model["provenance"]["estimator"] == out["estimator"]
    # what the note says, measured: robust's θ gives up the reach for the posture, plain
    # inverse KKT's θ reaches the targets
    assert _target_miss(d, rob["theta"]) > 0.05
    assert _target_miss(d, out["theta"]) < 0.005


def test_the_summary_says_why(learned, capsys: pytest.CaptureFixture[str]) -> None:
    d, _ = learned
    demos = sorted(str(p) for p in (d / "demos").glob("*.npz"))
    argv = ["learn", str(d / "task.toml"), *demos, "-o", str(d / "m2.json"), "--timing", "import"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "the robust fit found no optimal motion of this feature family" in text
    assert re.search(r"best is kept .*: plain 0\.\d+, robust \d+(\.\d+)?: θ is plain", text)
    assert "started from the forward solver's motions" in text


@pytest.mark.parametrize(
    ("distances", "plain_kept"),
    [
        ({"plain": 0.2, "robust": 9.9}, True),
        ({"plain": 6.7, "robust": 0.41}, False),
        ({"plain": float("nan"), "robust": float("nan")}, True),  # no target-type cost term
        ({"plain": 1.0, "robust": float("inf")}, True),  # robust's plan did not converge
        ({"plain": float("inf"), "robust": 1.0}, False),
    ],
)
def test_the_closer_theta_is_kept(distances: dict[str, float], plain_kept: bool) -> None:
    from types import SimpleNamespace

    from ikkt.cli.learned import Learned

    plain = SimpleNamespace(theta={"a": 0.5, "b": 0.5})
    robust = SimpleNamespace(theta={"a": 0.9, "b": 0.1}, from_forward=True, explained=False)
    learned = Learned(plain, robust, distances=distances)  # type: ignore[arg-type]
    assert learned.plain_closer is plain_kept
    assert learned.theta == (plain.theta if plain_kept else robust.theta)
    assert learned.estimator.startswith("plain" if plain_kept else "robust")
    explained = Learned(plain, SimpleNamespace(**{**vars(robust), "explained": True}), None)
    assert explained.theta == robust.theta and not explained.far  # type: ignore[arg-type]


def test_with_the_timing_fitted_the_closer_theta_is_kept_too(learned) -> None:
    """At the recorded samples with the timing fitted (the default) the fit from the
    recordings does not fail, but its misfit is far above the noise (χ²/dof > 1e4: the
    family misses the posture): the plans of both θ are compared all the same, and the
    kept θ reaches the targets."""
    d, _ = learned
    demos = sorted(str(p) for p in (d / "demos").glob("*.npz"))
    out = json.loads(
        _cli("learn", str(d / "task.toml"), *demos, "-o", str(d / "m3.json"), "--json")
    )
    rob = out["robust"]
    assert rob["explained"] is False and rob["misfit"] > 1e4
    dist = rob["target_distance"]
    assert dist is not None and set(dist) == {"plain", "robust"}
    kept = "plain" if out["estimator"].startswith("plain") else "robust"
    assert dist[kept] <= min(dist.values())
    assert _target_miss(d, out["theta"]) < 0.005
