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

import importlib
import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass

from ikkt.errors import IkktError
from ikkt.optional import extra_hint


@dataclass(frozen=True)
class Need:
    """An optional package: the module to find, the ikkt extra that installs it, why, and the
    system library it needs that pip does not install (a Debian package name, or "")."""

    module: str
    extra: str
    why: str
    system: str = ""

    def message(self, what: str, state: str = "is not installed") -> str:
        return (
            f"{what} needs {self.module} ({self.why}), which {state}: "
            f"{extra_hint(self.extra)}" + self.system_hint()
        )

    def system_hint(self) -> str:
        """``"; it also needs ..."`` for a package that needs a system library, else ``""``."""
        if not self.system:
            return ""
        return (
            f"; {self.module} also needs the system library {self.system}, which pip does not "
            f"install (Debian/Ubuntu: apt-get install -y {self.system})"
        )


class MissingExtraError(IkktError):
    """An optional package that the command needs is missing."""


PLOT = Need("matplotlib", "plot", "for the figures")
VIEWER = Need("viser", "viewer", "the 3D viewer")
PEERS = (
    Need("robotic", "bench", "rai's KOMO, a benchmark peer", system="liblapack3"),
    Need("cma", "bench", "CMA-ES, a benchmark peer"),
    Need("lxml", "bench", "rai's URDF importer"),
)
#: the ikkt extra that installs an importable top-level module (the CLI's ImportError hint)
EXTRA_OF = {n.module: n.extra for n in (PLOT, VIEWER, *PEERS)}
#: the system libraries they need beside (the CLI's ImportError hint)
SYSTEM_HINT = {n.module: n.system_hint() for n in (PLOT, VIEWER, *PEERS) if n.system}


#: the experiments of ``ikkt reproduce`` (their ``--plots`` needs matplotlib)
EXPERIMENTS = ("box-slide", "drawer", "mismatch")


def needs(items: Sequence[str]) -> tuple[str, list[Need]]:
    """What a command line needs: ``(command text for the message, packages)``.

    ``items`` is the line without ``-v``/``-q`` (``cli.output.split_flags``): the command
    first. Read from the words alone, before the parser (whose construction imports the
    commands, numpy and pinocchio) is built; a line the parser would refuse needs nothing here.
    """
    if "-h" in items or "--help" in items or len(items) < 2:
        return "", []
    command, sub, rest = items[0], items[1], items[2:]
    if command == "reproduce" and sub in EXPERIMENTS:
        if any(a == "--plots" or a.startswith("--plots=") for a in rest):
            return f"ikkt reproduce {sub} --plots", [PLOT]
    if command == "plot":
        return "ikkt plot", [PLOT]
    if command == "bench" and sub == "peers":
        return "ikkt bench peers", list(PEERS)
    return "", []


def installed(module: str) -> bool:
    """Whether ``module`` can be found (without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a blocked or half-removed package
        return False


def check(items: Sequence[str]) -> None:
    """Raise :class:`MissingExtraError` for the first missing package the line needs."""
    what, packages = needs(items)
    for need in packages:
        if not installed(need.module):
            raise MissingExtraError(need.message(what))


def require_import(need: Need, what: str) -> None:
    """Import ``need.module`` now (before the work); a failure is a :class:`MissingExtraError`."""
    try:
        importlib.import_module(need.module)
    except ImportError as exc:
        raise MissingExtraError(need.message(what, f"cannot be imported ({exc})")) from None
