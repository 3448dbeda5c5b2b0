"""The layering and size rules of docs/architecture.md, enforced.

* The core library (robot, features, problem, evaluation, linalg, solve, learning, demos and
  the small shared modules) never imports an application (experiments, bench, cli, viewer).
* Applications import only public names: no ``ikkt._private`` module, no ``_name`` from ikkt.
* No core file over 600 lines; no function over 80 lines anywhere in ``src/ikkt``.
* No module shares its name with a public attribute of the package that is not the module
  (``import ikkt.learning as m`` gives the module).
"""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "ikkt"
APPLICATIONS = ("experiments", "bench", "cli", "viewer")
MAX_CORE_FILE_LINES = 600
MAX_FUNCTION_LINES = 80


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).with_suffix("")
        parts = [p for p in rel.parts if p != "__init__"]
        out.append((".".join(["ikkt", *parts]), path))
    return out


def _is_application(module: str) -> bool:
    parts = module.split(".")
    return len(parts) > 1 and parts[1] in APPLICATIONS


def _imports(module: str, path: Path) -> list[str]:
    """Absolute names of the modules (or module.attribute) imported by a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            out += [f"{prefix}.{a.name}" for a in node.names]
    return [m for m in out if m == "ikkt" or m.startswith("ikkt.")]


CORE = [(m, p) for m, p in _modules() if not _is_application(m)]
APPS = [(m, p) for m, p in _modules() if _is_application(m)]


def test_there_are_core_and_application_modules() -> None:
    assert len(CORE) > 20 and len(APPS) > 5


@pytest.mark.parametrize("module,path", CORE, ids=[m for m, _ in CORE])
def test_core_never_imports_an_application(module: str, path: Path) -> None:
    bad = [i for i in _imports(module, path) if _is_application(i)]
    assert not bad, f"{module} imports application module(s) {bad}"


@pytest.mark.parametrize("module,path", APPS, ids=[m for m, _ in APPS])
def test_applications_use_public_names_only(module: str, path: Path) -> None:
    own = ".".join(module.split(".")[:2])  # an application may use its own private parts
    bad = [
        i
        for i in _imports(module, path)
        if not i.startswith(own) and any(p.startswith("_") for p in i.split(".")[1:])
    ]
    assert not bad, f"{module} imports private name(s) {bad}"


def test_the_direction_test_can_fail(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("from ..experiments import box_slide\nfrom ikkt.cli import main\n")
    found = [i for i in _imports("ikkt.learning.bad", bad) if _is_application(i)]
    assert found == ["ikkt.experiments.box_slide", "ikkt.cli.main"]


@pytest.mark.parametrize("module,path", CORE, ids=[m for m, _ in CORE])
def test_core_files_are_small(module: str, path: Path) -> None:
    n = len(path.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_CORE_FILE_LINES, f"{module}: {n} lines > {MAX_CORE_FILE_LINES}"


@pytest.mark.parametrize("module,path", _modules(), ids=[m for m, _ in _modules()])
def test_functions_are_short(module: str, path: Path) -> None:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    long = [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for node in ast.walk(tree)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        and node.end_lineno is not None
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, f"{module}: {', '.join(long)} over {MAX_FUNCTION_LINES} lines"


@pytest.mark.parametrize("name", ["learning", "solve", "evaluation", "demos", "robot", "linalg"])
def test_subpackages_are_modules_not_shadowed(name: str) -> None:
    mod = importlib.import_module(f"ikkt.{name}")
    assert inspect.ismodule(mod)
    import ikkt

    assert inspect.ismodule(getattr(ikkt, name, mod)), f"ikkt.{name} is not the module"
