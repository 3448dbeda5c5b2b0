"""Optional packages a command needs, checked right after parsing, before any work starts.

A missing one is a user error (exit status 2) whose message names the package, why the command
needs it and the install command. The check looks the package up without importing it
(:func:`importlib.util.find_spec`, a few milliseconds), so ``ikkt reproduce box-slide --plots
DIR`` without matplotlib fails before the experiment module is even imported. A package that is
installed but broken is found when it is imported, still before the work where it matters
(``--plots``: :func:`require_import` in the experiment runner).

``ikkt show`` checks its extra itself, first thing (:mod:`ikkt.viewer.cli`). Optional rows are
not errors: without ``movement-primitives`` the experiments skip their ProMP
and DMP rows and say so in a warning at the start (:mod:`ikkt.experiments.runner`).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass

from ikkt.errors import IkktError


@dataclass(frozen=True)
class Need:
    """An optional package: the module to find, the ikkt extra that installs it, and why."""

    module: str
    extra: str
    why: str

    def message(self, what: str, state: str = "is not installed") -> str:
        return (
            f"{what} needs {self.module} ({self.why}), which {state}: "
            f"pip install 'ikkt[{self.extra}]' "
            f"(in a clone of ikkt: pip install -e '.[{self.extra}]')"
        )


class MissingExtraError(IkktError):
    """An optional package that the command needs is missing."""


PLOT = Need("matplotlib", "plot", "for the figures")
VIEWER = Need("viser", "viewer", "the 3D viewer")
PEERS = (
    Need("robotic", "bench", "rai's KOMO, a benchmark peer"),
    Need("cma", "bench", "CMA-ES, a benchmark peer"),
    Need("lxml", "bench", "rai's URDF importer"),
)
#: the ikkt extra that installs an importable top-level module (the CLI's ImportError hint)
EXTRA_OF = {n.module: n.extra for n in (PLOT, VIEWER, *PEERS)}


def needs(args: argparse.Namespace, rest: Sequence[str]) -> tuple[str, list[Need]]:
    """What the parsed command needs: ``(command text for the message, packages)``."""
    if "-h" in rest or "--help" in rest:
        return "", []
    command = getattr(args, "command", None)
    if command == "reproduce" and any(a == "--plots" or a.startswith("--plots=") for a in rest):
        return f"ikkt reproduce {args.experiment} --plots", [PLOT]
    if command == "plot":
        return "ikkt plot", [PLOT]
    if command == "bench" and getattr(args, "bench", None) == "peers":
        return "ikkt bench peers", list(PEERS)
    return "", []


def installed(module: str) -> bool:
    """Whether ``module`` can be found (without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a blocked or half-removed package
        return False


def check(args: argparse.Namespace, rest: Sequence[str]) -> None:
    """Raise :class:`MissingExtraError` for the first missing package the command needs."""
    what, packages = needs(args, rest)
    for need in packages:
        if not installed(need.module):
            raise MissingExtraError(need.message(what))


def require_import(need: Need, what: str) -> None:
    """Import ``need.module`` now (before the work); a failure is a :class:`MissingExtraError`."""
    try:
        importlib.import_module(need.module)
    except ImportError as exc:
        raise MissingExtraError(need.message(what, f"cannot be imported ({exc})")) from None
