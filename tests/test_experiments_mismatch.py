"""Mismatched demonstrations (ikkt.experiments.mismatch), reduced: T = 20."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ikkt.experiments import heldout_tables
from ikkt.experiments import mismatch as mm


def test_hidden_problem_has_a_term_the_learner_lacks() -> None:
    hidden = mm.hidden_problem(T=10)
    assert mm.HIDDEN in hidden.parameters
    learner_family = mm.bs.box_slide_problem(T=10).parameters
    assert mm.HIDDEN not in learner_family
    assert set(learner_family) < set(hidden.parameters)
    th = mm.hidden_theta(0.3)
    assert th[mm.HIDDEN] == 0.3 and all(th[k] == mm.bs.THETA_TRUE[k] for k in learner_family)


def test_reproduce_quick_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mismatch.json"
    rc = mm.main(["--quick", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "misfit reported" in text
    r = json.loads(out.read_text())
    heldout_tables.check_rows(r["heldout"])
    assert sorted({x["alpha"] for x in r["heldout"]}) == [0.0, mm.MAIN_ALPHA]
    assert [e["alpha"] for e in r["sweep"]] == [0.0, mm.MAIN_ALPHA]
    deg = r["degradation"]["rms_joint_mean"]
    for m in ("learned", "plain", "refine", "robust", "theta_star", "uniform", "random"):
        assert set(deg[m]) == {"0.0", str(mm.MAIN_ALPHA)}
    # matched (α = 0): θ* reproduces the demonstrator; mismatched: nothing in the family does
    assert deg["theta_star"]["0.0"] < 1e-9
    assert deg["theta_star"][str(mm.MAIN_ALPHA)] > 1e-3
    assert deg["refine"][str(mm.MAIN_ALPHA)] > deg["refine"]["0.0"]
    # the misfit is reported and grows with the mismatch
    mis = r["degradation"]["misfit"]
    for a in ("0.0", str(mm.MAIN_ALPHA)):
        assert mis[a]["plain_objective_relative"] is not None
        assert np.isfinite(mis[a]["refine_rms_rad"])
    assert mis[str(mm.MAIN_ALPHA)]["refine_rms_rad"] > 10 * mis["0.0"]["refine_rms_rad"]
    assert (
        mis[str(mm.MAIN_ALPHA)]["plain_objective_relative"] > mis["0.0"]["plain_objective_relative"]
    )
