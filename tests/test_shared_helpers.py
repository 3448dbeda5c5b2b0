"""Helpers that several places shared as copies before (one function each now): the CSV
readers' decimal text, a scene's start given to a problem, the movement primitives' motions
from the demonstrations' starts, the resolution floor's residual (computed once), and the
import's held warnings left out by the refusal's kind."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from ikkt.cli.data_commands import _warnings_in_summary
from ikkt.cli.simulated import scene_start
from ikkt.demos.recordings._table import _to_float, decimal_text
from ikkt.errors import DegreesError, TimeUnitError
from ikkt.learning.robust import resolution
from ikkt.learning.robust.demo import DemoData
from ikkt.task import load_scenes, load_task
from test_cli_workflow import TASK


@pytest.mark.parametrize(
    "cell,comma,text,value",
    [(" 1,5 ", True, "1.5", 1.5), ("1,5", False, "1,5", None), ("1.000,5", True, "1.000,5", None),
     ("1,2,3", True, "1,2,3", None), ("  ", True, "", None), ("-2.5e3", True, "-2.5e3", -2500.0)],
)  # fmt: skip
def test_decimal_text_is_what_the_float_reader_reads(
    cell: str, comma: bool, text: str, value: float | None
) -> None:
    """The time column's exact decimals (``_csv``) and the reader's floats (``_table``) read
    a cell's text the same way (the CSV reader repeated the first lines)."""
    assert decimal_text(cell, comma) == text
    assert _to_float(cell, comma) == value


def test_scene_start_gives_the_problem_the_scenes_own_start(tmp_path: Path) -> None:
    (tmp_path / "task.toml").write_text(TASK)
    task = load_task(tmp_path / "task.toml")
    n = task.robot.n
    x0 = np.asarray(task.robot.home, dtype=float) + 0.05
    (tmp_path / "s.toml").write_text(
        f"[scenes.own]\nx0 = [{', '.join(map(str, x0))}]\n[scenes.plain]\n"
    )
    own, plain = load_scenes(tmp_path / "s.toml")
    pb = task.problem()
    before = pb.x0.copy()
    assert scene_start(task, None, pb) == "the task's x0"
    assert scene_start(task, plain, pb) == "the task's x0"
    np.testing.assert_array_equal(pb.x0, before)  # no start of its own: unchanged
    assert scene_start(task, own, pb) == "scene own's x0"
    np.testing.assert_allclose(pb.x0, x0)
    assert pb.x0.shape == (n,)


def test_the_resolution_floor_reads_each_residual_once(monkeypatch) -> None:
    """:func:`at_resolution` evaluated the raw residual three times per demonstration (its
    size for the degrees of freedom, its shape for the floor, then the χ²): once now."""
    rng = np.random.default_rng(0)
    data, xs = [], []
    for i in range(2):
        x = rng.normal(size=(5, 3))
        data.append(DemoData(f"d{i}", x, np.zeros((2, 3)), {}, np.eye(3), None))  # type: ignore[arg-type]
        xs.append(x + 1e-9 * rng.normal(size=x.shape))
    calls: list[str] = []
    raw = resolution.raw_residual

    def counted(d, x):
        calls.append(d.name)
        return raw(d, x)

    monkeypatch.setattr(resolution, "raw_residual", counted)
    got = resolution.at_resolution(data, xs, 1e-10, fitted=4)
    assert calls == ["d0", "d1"]
    chi2 = sum(float(np.sum(((x - d.x) / 1e-10) ** 2)) for d, x in zip(data, xs, strict=True))
    assert got.misfit == pytest.approx(chi2 / (30 - 4), rel=1e-12)
    floor = resolution.demo_floor(data[0], xs[0], 1e-10)
    np.testing.assert_array_equal(floor.residual, xs[0] - data[0].x)


def test_a_failed_import_leaves_out_only_the_warnings_of_its_errors_kind(caplog) -> None:
    """The refusal of a wrong time unit says what its step and time-scale warnings said: those
    are left out (they were matched by copied phrases); other held warnings still print."""
    log = logging.getLogger("ikkt.recordings")
    with caplog.at_level("WARNING", logger="ikkt.recordings"):
        with pytest.raises(TimeUnitError), _warnings_in_summary(degrees=True):
            log.warning("%s", TimeUnitError("a.csv: a step unusual for a joint recording"))
            log.warning("%s", DegreesError("a.csv: values look like degrees"))
            log.warning("%s", "a.csv: 3 repeated samples dropped")
            assert not caplog.records  # held while the import runs
            raise TimeUnitError("a.csv: a wrong time unit")
    assert [r.getMessage() for r in caplog.records] == [
        "a.csv: values look like degrees",
        "a.csv: 3 repeated samples dropped",
    ]


def test_the_primitives_read_each_demonstration_from_its_own_start(tmp_path: Path) -> None:
    """:func:`demo_posture` and the tool poses of the training demonstrations (``_training``)
    walked the demonstrations by one loop written twice: ``_from_starts`` now."""
    import ikkt
    from ikkt.experiments import primitives

    (tmp_path / "task.toml").write_text(TASK)
    task = load_task(tmp_path / "task.toml")
    pb = task.problem()
    y = task.environment(None)
    sol = ikkt.optimize(pb, {k: 1.0 for k in pb.parameters}, y)
    demo = ikkt.Demonstration.from_solution(pb, sol, y, name="d")
    (xs,) = primitives._from_starts(pb, [demo])
    np.testing.assert_array_equal(xs, np.vstack([pb.x0, sol.x]))
    np.testing.assert_array_equal(primitives.demo_posture(pb, [demo]), pb.x0 + (xs - xs[0]))
