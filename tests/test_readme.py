"""The README's Python example runs and does what it says."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # the example saves a model file
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    ns: dict[str, object] = {}  # the blocks continue each other
    for code in blocks:
        exec(compile(code, str(README), "exec"), ns)  # noqa: S102
        sol = ns.get("sol")
        if sol is not None:
            assert sol.converged, sol.reason  # type: ignore[attr-defined]
    theta = ns["result"].theta  # type: ignore[attr-defined]
    assert (tmp_path / "reach.json").is_file()
    assert theta["velocity"] == pytest.approx(30 / 31, rel=1e-4)


def test_readme_test_command_is_ci_command() -> None:
    ci = (README.parent / ".ci" / "run").read_text()
    cmd = re.search(r"# 2\..*\n(.*)\n", README.read_text())
    assert cmd is not None
    assert cmd.group(1).strip() in ci
