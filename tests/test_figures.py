"""Figures from an experiment's JSON alone: ``ikkt plot`` and ikkt.experiments.figures.

The JSON is the quick box-slide run of ``conftest.box_quick_run``; the drawer's and the
mismatch experiment's figures are drawn by their quick CLI tests (test_experiments_*.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from PIL import Image  # noqa: E402  (matplotlib brings pillow)

from ikkt.cli import main  # noqa: E402
from ikkt.errors import InvalidInputError  # noqa: E402
from ikkt.experiments import figures, keyframes, plots  # noqa: E402

BOX_FIGURES = ("weights", "paths", "heldout", "robot")


def _result(box_quick_run) -> dict:
    proc, path = box_quick_run
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(path.read_text())


def _orange_share(png: Path) -> float:
    """Share of pixels in the viewer's robot colour (orange, shaded)."""
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(np.mean((r > 150) & (r - b > 80) & (g < r - 30)))


def test_ikkt_plot_draws_every_box_slide_figure(box_quick_run, tmp_path: Path, capsys) -> None:
    _, path = box_quick_run
    out = tmp_path / "figs"
    assert main(["plot", str(path), "--out", str(out), "--robot-figures", "stick"]) == 0
    printed = capsys.readouterr().out
    for name in BOX_FIGURES:
        png = out / f"box_slide_{name}.png"
        assert f"{name}: {png}" in printed
        w, h = Image.open(png).size
        assert 700 <= w <= 2200 and 350 <= h <= 1600, (name, w, h)  # readable as they are
    assert _orange_share(out / "box_slide_robot.png") < 0.005  # the stick drawing is blue


def test_robot_key_frames_from_the_meshes(box_quick_run, tmp_path: Path) -> None:
    why = keyframes.mesh_status()
    if why is not None:
        pytest.skip(f"mesh key frames: {why}")
    result = _result(box_quick_run)
    files = figures.plot_result(result, tmp_path, robot_figures="mesh", only=["robot"])
    assert _orange_share(Path(files["robot"])) > 0.03  # the Panda's meshes in its colour


def test_weights_carry_the_robust_learners_standard_deviations(
    box_quick_run, tmp_path: Path
) -> None:
    full = _result(box_quick_run)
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


def test_plot_weights_checks_lengths_and_draws_error_bars(tmp_path: Path) -> None:
    names = ["a", "b", "c"]
    plain = plots.plot_weights(names, [0.2, 0.3, 0.5], {"x": [0.2, 0.3, 0.5]}, tmp_path / "p.png")
    bars = plots.plot_weights(
        names, [0.2, 0.3, 0.5], {"x": [0.2, 0.3, 0.5]}, tmp_path / "e.png",
        std={"x": [0.05, None, 0.1]},
    )  # fmt: skip
    assert not np.array_equal(np.asarray(Image.open(plain)), np.asarray(Image.open(bars)))
    # by feature name, as the robust learner's result.std (NaN: not fitted, no bar)
    named = plots.plot_weights(
        names, [0.2, 0.3, 0.5], {"x": [0.2, 0.3, 0.5]}, tmp_path / "n.png",
        std={"x": {"a": 0.05, "b": float("nan"), "c": 0.1}},
    )  # fmt: skip
    assert np.array_equal(np.asarray(Image.open(named)), np.asarray(Image.open(bars)))
    with pytest.raises(InvalidInputError, match="2 values for 3 names"):
        plots.plot_weights(names, None, {"x": [0.2, 0.3, 0.5]}, tmp_path / "x.png",
                           std={"x": [0.1, 0.1]})  # fmt: skip


def test_ikkt_plot_errors_name_the_file_and_the_fix(tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nope.json"
    assert main(["plot", str(missing)]) == 2
    assert "no such file" in capsys.readouterr().err
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"x": [[0.0]]}))
    assert main(["plot", str(other)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {other}: not an experiment result") and "--json" in err
    old = tmp_path / "old.json"
    old.write_text(json.dumps({"experiment": "drawer"}))
    assert main(["plot", str(old)]) == 2
    err = capsys.readouterr().err
    assert "no 'figure_data'" in err and "`ikkt reproduce drawer --json PATH`" in err
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert main(["plot", str(bad)]) == 2
    assert "not a readable JSON file" in capsys.readouterr().err


def test_only_names_the_figures(box_quick_run, tmp_path: Path, capsys) -> None:
    _, path = box_quick_run
    assert main(["plot", str(path), "--out", str(tmp_path), "--only", "heldout,robot*",
                 "--robot-figures", "stick"]) == 0  # fmt: skip
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "box_slide_heldout.png", "box_slide_robot.png"
    ]  # fmt: skip
    capsys.readouterr()
    assert main(["plot", str(path), "--only", "weight"]) == 2
    assert "no box-slide figure named 'weight'; its figures: weights" in capsys.readouterr().err


def test_unknown_robot_figure_mode_is_refused() -> None:
    with pytest.raises(InvalidInputError, match="auto, mesh, stick"):
        keyframes.resolve_mode("photo")


def test_ikkt_plot_draws_the_reach_figures_from_its_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "reach.json"
    assert main(["reach", "--T", "12", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["experiment"] == "reach" and len(result["figure_data"]["x"]) == 12
    capsys.readouterr()
    assert main(["plot", str(out), "--robot-figures", "stick"]) == 0
    printed = capsys.readouterr().out
    for name in ("paths", "robot"):
        png = tmp_path / f"reach_{name}.png"
        assert f"{name}: {png}" in printed and png.read_bytes()[:4] == b"\x89PNG"
    # the obstacle (grey) is drawn in the path panels
    img = np.asarray(Image.open(tmp_path / "reach_paths.png").convert("RGB")).astype(int)
    grey = (np.abs(img[..., 0] - 191) < 6) & (np.abs(img[..., 1] - 191) < 6)
    assert grey.mean() > 0.02


def test_a_method_repeating_another_is_drawn_once_and_named_in_its_legend(tmp_path: Path) -> None:
    import ikkt

    robot = ikkt.robots.panda()
    rng = np.random.default_rng(0)
    x = np.asarray(robot.home) + 0.1 * np.cumsum(rng.normal(size=(6, robot.n)), axis=0) / 6
    other = x + 0.05
    cyan = plots.method_style("plain")["color"]

    def cyan_share(png: Path) -> float:
        from matplotlib.colors import to_rgb

        img = np.asarray(Image.open(png).convert("RGB")).astype(int)
        ref = np.array(to_rgb(cyan)) * 255
        return float(np.mean(np.all(np.abs(img - ref) < 12, axis=-1)))

    args = (robot, "panda_hand_tcp", {"s": x})
    same = plots.plot_heldout_paths(*args, {"learned": {"s": x}, "plain": {"s": x}},
                                    tmp_path / "same.png", 0.1)  # fmt: skip
    differ = plots.plot_heldout_paths(*args, {"learned": {"s": x}, "plain": {"s": other}},
                                      tmp_path / "differ.png", 0.1)  # fmt: skip
    assert cyan_share(same) == 0.0 < cyan_share(differ)
