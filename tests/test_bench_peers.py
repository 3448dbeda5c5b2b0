"""The peer comparison (ikkt vs KOMO, SciPy SLSQP, CMA-ES, KKT-residual Adam), quick version.

Needs the optional benchmark dependencies: ``pip install -e '.[bench]'`` and, for rai's
``robotic``, ``apt-get install -y liblapack3``. No wall-clock assertions, so every case is
timed once (``runs=1``; the quick run times 3) and CMA-ES is capped at :data:`CMA_EVALS`
evaluations (the quick run: 30 and 20): just over one generation, so the cap still has to be
honoured by a second one.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

REASON = (
    "peer benchmark needs the optional packages robotic==0.4.2, lxml and cma "
    "(pip install -e '.[bench]') and the system liblapack3 (apt-get install -y liblapack3)"
)
pytest.importorskip("robotic", reason=REASON)
pytest.importorskip("lxml", reason=REASON)
pytest.importorskip("cma", reason=REASON)

from ikkt.bench import peers  # noqa: E402

#: CMA-ES evaluation cap of the test's run: CMA-ES's population is 7 (3 parameters) and 9
#: (the box-sliding task's 7), so the cap takes two generations
CMA_EVALS = 10


@pytest.fixture(scope="module")
def quick_rows(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict], list[dict]]:
    path = tmp_path_factory.mktemp("peers") / "peers.json"
    rows = peers.run(quick=True, json_path=path, runs=1, cma_evals=CMA_EVALS)
    return rows, json.loads(path.read_text())


def _by(rows: list[dict], benchmark: str, tool: str, task: str | None = None) -> dict:
    (row,) = [
        r
        for r in rows
        if r["benchmark"] == benchmark and r["tool"] == tool and task in (None, r["task"])
    ]
    return row


def test_schema(quick_rows: tuple[list[dict], list[dict]]) -> None:
    rows, from_json = quick_rows
    assert from_json == json.loads(json.dumps(rows))
    tools = {"ikkt", "komo", "scipy-slsqp", "cma-es", "kkt-gd", "crocoddyl-csqp", "casadi-ipopt"}
    assert {r["tool"] for r in rows} <= tools
    assert {"ikkt", "komo", "scipy-slsqp", "cma-es", "kkt-gd"} <= {r["tool"] for r in rows}
    for r in rows:
        for key in peers.ROW_KEYS:
            assert key in r, (key, r)
        assert r["benchmark"].startswith(("forward", "inverse"))
        assert r["tool"] in tools
        assert isinstance(r["T"], int) and r["T"] > 0
        if r.get("status") == "skipped":  # a peer that cannot run here names why and the fix
            assert r["median_s"] is None and r["ratio_to_ikkt"] is None and "install" in r["reason"]
            continue
        assert r["runs"] >= 1
        assert r["median_s"] > 0 and math.isfinite(r["median_s"])
        if r["ratio_to_ikkt"] is None:  # no speed ratio against a failed peer or another answer
            assert r["status"] in ("failed", "other_minimum"), r
            continue
        ikkt = [
            i
            for i in rows
            if i["tool"] == "ikkt"
            and i["benchmark"] == r["benchmark"]
            and i["task"] == r["task"]
            and i["T"] == r["T"]
            and i.get("init") == r.get("init")
        ]
        assert len(ikkt) == 1, r
        assert r["ratio_to_ikkt"] == pytest.approx(r["median_s"] / ikkt[0]["median_s"])
        if r["benchmark"].startswith("inverse"):
            assert r["param_rel_error"] is not None
        else:
            assert r["param_rel_error"] is None
            assert r["solution_max_diff"] is not None


def test_komo_matches_ikkt(quick_rows: tuple[list[dict], list[dict]]) -> None:
    rows, _ = quick_rows
    ik = _by(rows, "forward-komo", "ikkt")
    ko = _by(rows, "forward-komo", "komo")
    # the same objective and constraints: rows agree at a random trajectory (measured 1e-13)
    assert ko["alignment_value_diff"] < 1e-9
    assert ko["alignment_jacobian_diff"] < 1e-9
    # the same local solution (measured 3.5e-8 rad at T = 25)
    assert ko["solution_max_diff"] <= 1e-4
    # each tool's cost on the other's solution: ikkt's f(x_komo) ≈ KOMO's f(x_komo) etc.
    assert ik["cost_komo"] == pytest.approx(ik["cost_ikkt"], rel=1e-10)
    assert ko["cost_komo"] == pytest.approx(ko["cost_ikkt"], rel=1e-10)
    assert ko["cost_ikkt"] == pytest.approx(ik["cost_ikkt"], rel=1e-5)
    for r in (ik, ko):
        assert r["max_violation"] < 1e-5
        assert r["kkt_rel"] < 1e-4


def test_scipy_and_inverse(quick_rows: tuple[list[dict], list[dict]]) -> None:
    rows, _ = quick_rows
    sc = _by(rows, "forward-scipy", "scipy-slsqp")
    # SLSQP ends in ikkt's local solution or in another one depending on floating-point details
    # (e.g. the number of OpenBLAS threads; see docs/benchmarks.md): only check it is reported
    assert isinstance(sc["same_solution"], bool)
    assert sc["same_solution"] == (sc["solution_max_diff"] <= peers.SAME_SOLUTION_TOL)
    if sc["converged"]:
        assert sc["max_violation"] < 1e-6
    # a failed SLSQP run is a time to failure, not a speed ratio
    assert (sc["ratio_to_ikkt"] is None) == (sc["status"] != "ok")
    if not sc["converged"]:
        assert sc["status"] == "failed"
    task = "panda_reach_3param"
    ik = _by(rows, "inverse", "ikkt", task)
    gd = _by(rows, "inverse", "kkt-gd", task)
    assert ik["param_rel_error"] < 1e-6
    assert gd["param_rel_error"] < 1e-4
    cm = _by(rows, "inverse", "cma-es", task)  # capped at CMA_EVALS evaluations
    assert np.isfinite(cm["param_rel_error"])
    assert sum(cm["theta"].values()) == pytest.approx(1.0)


def test_inverse_box_slide(quick_rows: tuple[list[dict], list[dict]]) -> None:
    rows, _ = quick_rows
    box = [r for r in rows if r["task"] == "box_slide"]
    assert {r["tool"] for r in box} == {"ikkt", "kkt-gd", "cma-es"}
    assert all(r["benchmark"] == "inverse" and r["T"] == peers.BOX_T for r in box)
    ik = _by(rows, "inverse", "ikkt", "box_slide")
    gd = _by(rows, "inverse", "kkt-gd", "box_slide")
    cm = _by(rows, "inverse", "cma-es", "box_slide")
    # pos C is unidentifiable by construction: ikkt flags it, nobody is scored on it
    scored = ik["scored_parameters"]
    assert "pos C" not in scored and len(scored) == 7
    assert ik["identifiable_ikkt"] == scored
    for r in (ik, gd, cm):
        assert set(r["theta"]) == set(scored)
        assert sum(r["theta"].values()) == pytest.approx(1.0)
    assert ik["param_rel_error"] <= 1e-6
    assert gd["param_rel_error"] < 1e-3
    # the second measure: kkt-gd's error within 100× ikkt's time (no wall-clock bound)
    assert gd["best_error_in_100x_ikkt_time"] <= gd["error_at_100x_ikkt_time"]
    assert set(gd["seconds_to_error"]) == set(cm["seconds_to_error"])
    # CMA-ES: capped very low here, so only its bookkeeping is checked
    assert np.isfinite(cm["param_rel_error"])
    assert cm["held"] == {"pos C": pytest.approx(0.15 / 0.85)}
    assert cm["inner_solves"] == cm["iterations"] == cm["evaluations"] * cm["demos"]
    assert cm["evaluations"] >= CMA_EVALS


def test_missing_dependency_message(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def fake_import(name: str, *args: object, **kwargs: object) -> object:
        if name == "cma":
            raise ImportError("No module named 'cma'")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(peers.PeerDependencyError, match=r"pip install -e '\.\[bench\]'"):
        peers._import_cma()
