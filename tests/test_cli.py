"""The command line: the example runs, errors are one line with exit status 2."""

from __future__ import annotations

import json

import pytest

from ikkt.cli import main


def test_reach_example_writes_json(tmp_path, capsys) -> None:
    out = tmp_path / "reach.json"
    assert main(["reach", "--T", "30", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "converged" in text
    data = json.loads(out.read_text())
    assert data["converged"] and data["target_error_m"] < 1e-4
    assert len(data["x"]) == 30


def test_bad_input_is_one_line_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["reach", "--T", "0"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ikkt reach: argument --T:") and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_unknown_option_is_rejected() -> None:
    with pytest.raises(SystemExit) as exc:
        main(["reach", "--bogus"])
    assert exc.value.code == 2


def test_json_write_is_atomic(tmp_path) -> None:
    from ikkt.files import write_json_atomic

    path = tmp_path / "a.json"
    write_json_atomic(path, {"a": 1})
    with pytest.raises(ValueError):
        write_json_atomic(path, {"a": float("nan")})  # NaN is not JSON: nothing is written
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_bench_forward_quick_single_row() -> None:
    from ikkt.bench.forward import measure

    row = measure(25, runs=1)
    assert set(row) >= {"T", "median_s", "iterations", "converged", "max_violation", "peak_rss_mb"}
    assert row["converged"] and row["max_violation"] <= 1e-5
