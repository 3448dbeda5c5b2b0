"""Figures from an experiment's JSON alone: ``ikkt plot`` and ikkt.experiments.figures.

The box-slide figures are drawn from the JSON of the quick box-slide run in
test_box_slide_quick_run.py (the run is made once, there); the drawer's and the mismatch
experiment's figures by their quick CLI tests (test_experiments_*.py). Here: the figures and
errors that need no experiment run.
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
from ikkt.experiments import keyframes, plots  # noqa: E402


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
