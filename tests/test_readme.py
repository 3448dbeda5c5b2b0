"""The README's Python example runs and does what it says."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_blocks_run() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    for code in blocks:
        ns: dict[str, object] = {}
        exec(compile(code, str(README), "exec"), ns)  # noqa: S102
        sol = ns.get("sol")
        if sol is not None:
            assert sol.converged, sol.reason  # type: ignore[attr-defined]


def test_readme_test_command_is_ci_command() -> None:
    ci = (README.parent / ".ci" / "run").read_text()
    cmd = re.search(r"# 2\..*\n(.*)\n", README.read_text())
    assert cmd is not None
    assert cmd.group(1).strip() in ci
