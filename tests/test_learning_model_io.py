"""Learned-model files (ikkt.learning.model_io): save, load, checks, re-planning."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.errors import InvalidInputError, UnknownParameterError
from ikkt.learning import LearnedModel, learn, relative_error
from learning_cases import TIGHT, environments, synthetic_problem


def test_model_save_load_and_optimize(basic, tmp_path) -> None:
    pb, theta, demos, _ = basic
    res = learn(pb, demos)
    model = res.model(name="reach-model")
    path = model.save(tmp_path / "model.json")
    assert [p.name for p in tmp_path.iterdir()] == ["model.json"]  # no temporary files left
    data = json.loads(path.read_text())
    assert data["format"] == "ikkt-learned-model" and data["parameters"] == list(pb.parameters)
    assert data["provenance"]["demonstrations"] == [d.name for d in demos]
    assert data["provenance"]["unidentifiable"] == ["bogus"]
    loaded = LearnedModel.load(path)
    assert loaded.theta == pytest.approx(res.theta)
    assert loaded.identifiable == res.identifiable
    th = loaded.theta_for(pb, check_terms=True)
    # a new environment: the learned θ reproduces the true θ's motion
    y = environments(pb, np.random.default_rng(99), 1)[0]
    sol_learned = ikkt.optimize(pb, th, y, options=TIGHT)
    sol_true = ikkt.optimize(pb, theta, y, options=TIGHT)
    assert sol_learned.converged
    np.testing.assert_allclose(sol_learned.x, sol_true.x, atol=1e-4)


def test_model_checks(basic, tmp_path) -> None:
    pb, _, demos, _ = basic
    model = learn(pb, demos).model()
    other = synthetic_problem(2, n_params=5)
    with pytest.raises(UnknownParameterError, match="do not match"):
        model.theta_for(other)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InvalidInputError, match="cannot read"):
        LearnedModel.load(bad)
    bad.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(InvalidInputError, match="not an ikkt model"):
        LearnedModel.load(bad)
    data = model.to_json()
    data["theta"]["acc"] = -1.0
    bad.write_text(json.dumps(data))
    with pytest.raises(InvalidInputError, match="≥ 0"):
        LearnedModel.load(bad)
    with pytest.raises(InvalidInputError, match="does not exist"):
        LearnedModel.load(tmp_path / "missing.json")


def test_learn_reads_demonstration_files(basic, tmp_path) -> None:
    pb, theta, demos, _ = basic
    paths = [d.save(tmp_path / f"{d.name}.npz") for d in demos]
    res = learn(pb, paths)
    assert [d.name for d in res.demos] == [d.name for d in demos]
    err = relative_error(res.theta_identifiable(), theta, list(res.theta_identifiable()))
    assert max(err.values()) <= 1e-4


def test_a_model_plans_its_inert_parameters_as_planning_theta(basic, tmp_path) -> None:
    """``bogus`` (a cost the final-position equality holds) is 0 in θ; the saved model plans
    it at the mean weight, exactly as ``planning_theta()`` and the held-out evaluation do."""
    pb, _, demos, _ = basic
    res = learn(pb, demos)
    path = res.model("reach").save(tmp_path / "model.json")
    data = json.loads(path.read_text())
    assert data["version"] == 3 and data["inert"] == ["bogus"] and data["theta"]["bogus"] == 0
    loaded = LearnedModel.load(path)
    assert loaded.theta == res.theta and loaded.inert == ("bogus",)
    plan = loaded.theta_for(pb)
    assert plan == res.planning_theta() and plan["bogus"] > 0
    assert list(plan) == list(pb.parameters)
    with pytest.raises(InvalidInputError, match="not among its parameters"):
        LearnedModel(**{**vars(loaded), "inert": ("nope",)}).to_json()


def _as_version_2(data: dict, folder: Path) -> LearnedModel:
    """``data`` (a version 3 model's JSON) written as a version 2 file, without ``inert``,
    and loaded."""
    data = {k: v for k, v in data.items() if k != "inert"} | {"version": 2}
    path = folder / "old.json"
    path.write_text(json.dumps(data))
    return LearnedModel.load(path)


def test_a_version_2_model_still_loads_and_plans_as_saved(basic, tmp_path, caplog) -> None:
    """Files written before ``inert`` existed: θ as saved (0 for ``bogus``), said in the log."""
    pb, _, demos, _ = basic
    with caplog.at_level("WARNING", logger="ikkt.learning.model_io"):
        old = _as_version_2(learn(pb, demos).model("reach").to_json(), tmp_path)
    assert old.inert == () and old.theta_for(pb) == old.theta and old.theta["bogus"] == 0.0
    assert "version 2 model" in caplog.text and "'bogus'" in caplog.text


def test_a_robust_model_says_what_it_is(basic, tmp_path) -> None:
    """``RobustResult.model``: robust's θ, identifiability and inert parameters, and a
    provenance that names the method with its σ̂, misfit and verdict (JSON without NaN)."""
    pb, _, demos, _ = basic
    noisy = ikkt.add_noise(demos, 1e-4, np.random.default_rng(0))
    rr = ikkt.learn_robust(pb, noisy)
    path = rr.model("robust-reach").save(tmp_path / "robust.json")
    text = path.read_text()
    data = json.loads(text)
    prov = data["provenance"]
    assert prov["method"] == "robust" and prov["name"] == "robust-reach"
    assert prov["demonstrations"] == [d.name for d in noisy]
    assert prov["sigma"] == pytest.approx(list(rr.noise.sigma)) and prov["sigma_source"]
    assert (prov["misfit"], prov["verdict"]) == (rr.misfit, rr.verdict)
    assert prov["explained"] is rr.explained and prov["unidentifiable"] == rr.unidentifiable
    assert prov["std"]["bogus"] is None and prov["options"]["timing"] == "fit"
    assert "NaN" not in text and "Infinity" not in text
    assert data["identifiable"] == {k: k != "bogus" for k in pb.parameters}
    assert data["inert"] == ["bogus"]
    loaded = LearnedModel.load(path)
    assert loaded.theta == rr.theta and loaded.theta_for(pb) == rr.planning_theta()
    assert loaded.identifiable["bogus"] is False and loaded.provenance == prov
    with pytest.raises(InvalidInputError, match="holds no problem"):
        dataclasses.replace(rr, source_problem=None).model()


def test_a_version_2_model_with_an_excluded_parameter_loads_quietly(basic, tmp_path, caplog):
    """An excluded parameter stays at 0 in every version: no warning about it."""
    pb, _, demos, _ = basic
    res = learn(pb, demos, ikkt.LearnOptions(exclude=("bogus",)))
    data = res.model().to_json()
    assert data["inert"] == []
    with caplog.at_level("WARNING", logger="ikkt.learning.model_io"):
        old = _as_version_2(data, tmp_path)
    assert old.theta_for(pb)["bogus"] == 0.0 and "version 2 model" not in caplog.text
