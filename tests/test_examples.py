"""The numbered examples and the README's Python blocks run and do what they say."""

from __future__ import annotations

import ast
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


def test_examples_take_an_output_folder_and_quick() -> None:
    for p in EXAMPLES:
        run = next(line for line in p.read_text(encoding="utf-8").splitlines() if "Run: " in line)
        assert f"examples/{p.name} [OUTPUT_DIR] [--quick]" in run, p.name


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, str(script), str(out), "--quick"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "converged" in proc.stdout or "relative error" in proc.stdout
    pngs = sorted(out.glob("*.png"))
    assert pngs, "an example writes at least one figure"
    for png in pngs:
        assert f"wrote {png}" in proc.stdout and png.read_bytes()[:4] == b"\x89PNG"
    assert list(tmp_path.iterdir()) == [out]  # nothing written outside the output folder
    if script.name.startswith("02_"):
        assert (out / "reach-model.json").is_file()
        assert len(list(out.glob("demo*.npz"))) == 3


@pytest.mark.parametrize("script", sorted((ROOT / "benchmarks").glob("*.py")), ids=lambda p: p.name)
def test_benchmark_scripts_import_and_say_how_to_run(script: Path) -> None:
    """Each script of benchmarks/ imports (one imported a module a refactor had removed, which
    only running it showed) and answers --help."""
    proc = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0 and "usage:" in proc.stdout, proc.stderr[-2000:]


def test_the_compiled_kinematics_probe_says_what_it_needs() -> None:
    """The probe of issue 14 (compiled kinematics beside the numpy fused chain) needs numba,
    which ikkt does not depend on: without it, it stops at once saying so."""
    try:
        import numba  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("numba is installed here: the probe would run")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "probe_compiled_kinematics.py")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 1 and "needs numba" in proc.stderr, proc.stderr[-2000:]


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


def test_gallery_shows_every_example_with_its_figures() -> None:
    gallery = ROOT / "docs" / "gallery.md"
    text = gallery.read_text(encoding="utf-8")
    assert "docs/gallery.md" in README.read_text(encoding="utf-8")
    figures = re.findall(r"!\[[^\]]*\]\((figures/gallery/[^)]+)\)", text)
    for p in EXAMPLES:
        assert f"(../examples/{p.name})" in text, f"docs/gallery.md does not show {p.name}"
        assert any(Path(f).name.startswith(p.name[:3]) for f in figures), p.name
    missing = [f for f in figures if not (gallery.parent / f).is_file()]
    assert not missing, f"docs/gallery.md shows figures that do not exist: {missing}"


def _doc_python_blocks() -> list[tuple[str, str]]:
    docs = [README, *sorted((ROOT / "docs").glob("*.md"))]
    return [
        (f"{p.name}:{p.read_text(encoding='utf-8')[: m.start()].count(chr(10)) + 1}", m.group(1))
        for p in docs
        for m in re.finditer(r"^```python\n(.*?)^```", p.read_text(encoding="utf-8"), re.M | re.S)
    ]


def test_doc_python_blocks_import_what_they_use() -> None:
    """Every ```python block of README.md and docs/*.md parses, imports ``ikkt`` when it reads
    ``ikkt.…`` (README's blocks continue its first one), and names only things that exist in
    its ``from ikkt… import`` lines. Free names such as ``problem`` or ``demos`` are the
    reader's own (the prose says what they are)."""
    import importlib

    blocks = _doc_python_blocks()
    assert len(blocks) >= 10
    readme_imports = False
    for where, code in blocks:
        tree = ast.parse(code, where)
        imports = {
            a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
        }
        if where.startswith("README.md"):
            readme_imports = readme_imports or "ikkt" in imports
            imports |= {"ikkt"} if readme_imports else set()
        reads = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
        assert "ikkt" not in reads or "ikkt" in imports, f"{where}: uses ikkt. without import ikkt"
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("ikkt"):
                module = importlib.import_module(str(node.module))
                for a in node.names:
                    if not hasattr(module, a.name):  # a submodule: from ikkt import viewer
                        importlib.import_module(f"{node.module}.{a.name}")
