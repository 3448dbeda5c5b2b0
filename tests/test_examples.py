"""The numbered examples and the README's Python blocks run and do what they say."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
EXAMPLES = sorted((ROOT / "examples").glob("[0-9][0-9]_*.py"))


def test_examples_exist_and_are_narrated() -> None:
    assert [p.name[:2] for p in EXAMPLES] == [f"{i + 1:02d}" for i in range(len(EXAMPLES))]
    for p in EXAMPLES:
        text = p.read_text(encoding="utf-8")
        assert text.startswith('"""') and "Run: " in text, p.name


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path) -> None:
    args = [str(tmp_path / "out")] if script.name.startswith("02_") else ["--quick"]
    proc = subprocess.run(
        [sys.executable, str(script), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "converged" in proc.stdout or "relative error" in proc.stdout
    if script.name.startswith("02_"):
        assert (tmp_path / "out" / "reach-model.json").is_file()
        assert len(list((tmp_path / "out").glob("demo*.npz"))) == 3


def test_readme_links_every_example() -> None:
    text = README.read_text(encoding="utf-8")
    for p in EXAMPLES:
        assert p.name in text, f"README does not mention examples/{p.name}"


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


def test_ci_runs_the_readme_test_command() -> None:
    """The README's second command ends with the test command; .ci/run runs that command."""
    cmd = re.search(r"# 2\..*\n(.*)\n", README.read_text())
    assert cmd is not None
    test_command = cmd.group(1).split("&&")[-1].strip()
    assert test_command.endswith("-m pytest -q")
    ci_lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci_lines
