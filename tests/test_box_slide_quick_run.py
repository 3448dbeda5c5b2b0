"""One quick box-slide run through the command line, made once (about a minute, the suite's
largest single piece of work) and checked by every test that needs such a run::

    ikkt -v reproduce box-slide --quick --json J --plots F --robot-figures stick

stdout and stderr piped, ``TERM=xterm`` (a terminal type that has control sequences: only the
pipe keeps them out). The tests are here together so that ``--dist loadfile`` runs them in one
worker and the run is made once:

* the experiment's result: θ̂ against θ* (``pos C`` not identifiable), the noisy run (refined,
  robust, plain inverse KKT biased), the held-out table and its acceptance, the PNG figures;
* the piped output: no control characters on either stream, the table on stdout, one line per
  stage with ``-v`` (cli/output.py; the progress bars on a terminal are checked on the drawer's
  quick run, tests/test_experiments_drawer.py);
* figures from the JSON alone (``ikkt plot``, ikkt.experiments.figures): every box-slide
  figure, mesh key frames, the robust learner's error bars, ``--only``. Figures that need no
  experiment run are tested in tests/test_figures.py.

The scene's parts (geometry, demonstrations, learning in-process) are tested in
tests/test_experiments_box_slide.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image  # matplotlib (in the test extra) brings pillow

from ikkt.cli import main
from ikkt.experiments import box_slide as bs
from ikkt.experiments import figures, heldout_tables, keyframes

CONTROL = ("\x1b", "\r")
BOX_FIGURES = ("weights", "paths", "heldout", "robot")


@pytest.fixture(scope="module")
def quick_run(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[subprocess.CompletedProcess[str], Path, Path]:
    """The finished process, the JSON file and the figures' folder of the run above."""
    tmp = tmp_path_factory.mktemp("box_quick")
    out, figs = tmp / "box.json", tmp / "figs"
    argv = ["reproduce", "box-slide", "--quick", "--json", str(out), "--plots", str(figs),
            "--robot-figures", "stick"]  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-m", "ikkt.cli", "-v", *argv],
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, "TERM": "xterm"},
    )
    return proc, out, figs


def _result(quick_run) -> dict:
    proc, path, _ = quick_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(path.read_text())


# ------------------------------------------------------------------------------ the result
def test_reproduce_quick_cli(quick_run) -> None:
    proc, out, figs = quick_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = proc.stdout
    assert "pos C" in text and "not identifiable" in text
    r = json.loads(out.read_text())
    for key in (
        "features",
        "theta_true",
        "theta_learned",
        "identifiable",
        "max_rel_error",
        "learn_seconds",
        "demos",
    ):
        assert key in r
    assert r["features"] == list(bs.PARAMETERS)
    assert r["demos"] == 4
    ident = r["identifiable"]
    assert ident == [k != "pos C" for k in bs.PARAMETERS]
    assert r["theta_learned"][1] is None
    vals = [v for v, ok in zip(r["theta_learned"], ident, strict=True) if ok]
    assert abs(sum(vals) - 1) < 1e-9
    assert r["max_rel_error"] <= 1e-3
    assert r["noisy"]["max_rel_error"] <= 0.05  # σ = 1e-3 rad, refined
    assert r["noisy"]["max_rel_error_robust"] <= 0.05  # σ = 1e-3 rad, robust (σ estimated)
    assert r["noisy"]["max_rel_error_kkt"] > 0.5  # plain inverse KKT on noisy data: biased
    assert "noise explains" in r["noisy"]["robust_verdict"]
    heldout_tables.check_rows(r["heldout"])
    agg = r["heldout_aggregate"]
    assert agg["learned"]["rms_joint_max"] <= 1e-4  # reproduces the held-out θ* motions
    assert agg["theta_star"]["rms_joint_max"] <= 1e-9
    assert agg["uniform"]["rms_joint_mean"] > 100 * agg["learned"]["rms_joint_max"]
    assert agg["random"]["draws"] == 3
    rows = [x for x in r["heldout"] if x["method"] == "uniform"]
    assert all("box_final_error_m" in x for x in rows)  # the box: a task measure only
    noisy = r["noisy"]["heldout_aggregate"]
    assert noisy["refine"]["rms_joint_mean"] < noisy["uniform"]["rms_joint_mean"]
    assert r["acceptance"]["accepted"]
    for name in ("weights", "paths", "robot", "heldout"):
        png = Path(r["plots"][name])
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(figs.glob(".*tmp"))  # atomic writes leave no temporary files


# ------------------------------------------------------------------------------ piped output
def test_piped_output_has_no_control_characters(quick_run) -> None:
    proc, out, _ = quick_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    for stream in (proc.stdout, proc.stderr):
        assert not any(c in stream for c in CONTROL)
    assert "held-out placements" in proc.stdout  # the table
    stages = proc.stderr.splitlines()
    assert any(s.startswith("demonstrations: 4 of 4 in ") for s in stages)  # -v: per stage
    assert any(s.startswith("held-out, noise-free training: ") for s in stages)
    assert "figure_data" in json.loads(out.read_text())


# ------------------------------------------------------------------------------ figures
def _orange_share(png: Path) -> float:
    """Share of pixels in the viewer's robot colour (orange, shaded)."""
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(np.mean((r > 150) & (r - b > 80) & (g < r - 30)))


def test_ikkt_plot_draws_every_box_slide_figure(quick_run, tmp_path: Path, capsys) -> None:
    _, path, _ = quick_run
    out = tmp_path / "figs"
    assert main(["plot", str(path), "--out", str(out), "--robot-figures", "stick"]) == 0
    printed = capsys.readouterr().out
    for name in BOX_FIGURES:
        png = out / f"box_slide_{name}.png"
        assert f"{name}: {png}" in printed
        w, h = Image.open(png).size
        assert 700 <= w <= 2200 and 350 <= h <= 1600, (name, w, h)  # readable as they are
    assert _orange_share(out / "box_slide_robot.png") < 0.005  # the stick drawing is blue


def test_robot_key_frames_from_the_meshes(quick_run, tmp_path: Path) -> None:
    why = keyframes.mesh_status()
    if why is not None:
        pytest.skip(f"mesh key frames: {why}")
    result = _result(quick_run)
    files = figures.plot_result(result, tmp_path, robot_figures="mesh", only=["robot"])
    assert _orange_share(Path(files["robot"])) > 0.03  # the Panda's meshes in its colour


def test_weights_carry_the_robust_learners_standard_deviations(quick_run, tmp_path: Path) -> None:
    # the noise-free part of the result: without a noisy run the weights figure takes the
    # robust learner's row from there (with one, from the noisy run's table)
    full = {k: v for k, v in _result(quick_run).items() if k != "noisy"}
    names = full["features"]
    # the run without its robust row, then with one that carries standard deviations
    result = dict(
        full,
        heldout_thetas={k: v for k, v in full["heldout_thetas"].items() if k != "robust"},
        heldout_fits={k: v for k, v in full["heldout_fits"].items() if k != "robust"},
    )
    theta = {k: (v or 0.0) for k, v in zip(names, full["theta_learned"], strict=True)}
    robust = dict(result, heldout_thetas={**result["heldout_thetas"], "robust": theta})
    robust["heldout_fits"] = {
        **result["heldout_fits"],
        "robust": {"misfit": 1.0, "theta_std": dict.fromkeys(names, 0.02)},
    }
    w = ["weights"]
    plain = figures.plot_result(result, tmp_path / "a", robot_figures="stick", only=w)
    with_std = figures.plot_result(robust, tmp_path / "b", robot_figures="stick", only=w)
    assert set(plain) == {"weights"}
    a = np.asarray(Image.open(plain["weights"]))
    b = np.asarray(Image.open(with_std["weights"]))
    assert a.shape != b.shape or np.any(a != b)  # a robust series with error bars was added
    # a stand-in robust row (a copy of refine) is not drawn as a series of its own
    stand_in = dict(robust, heldout_fits={**robust["heldout_fits"], "robust": {"stand_in": "x"}})
    c = figures.plot_result(stand_in, tmp_path / "c", robot_figures="stick", only=w)
    assert np.array_equal(np.asarray(Image.open(c["weights"])), a)


def test_only_names_the_figures(quick_run, tmp_path: Path, capsys) -> None:
    _, path, _ = quick_run
    # a name and a pattern (the two cheapest figures: the selection is what is checked)
    assert main(["plot", str(path), "--out", str(tmp_path), "--only", "paths,robot*",
                 "--robot-figures", "stick"]) == 0  # fmt: skip
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "box_slide_paths.png", "box_slide_robot.png"
    ]  # fmt: skip
    capsys.readouterr()
    assert main(["plot", str(path), "--only", "weight"]) == 2
    assert "no box-slide figure named 'weight'; its figures: weights" in capsys.readouterr().err
