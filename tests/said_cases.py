"""What a loop says in this process, whichever process ran its items: the log lines and Python
warnings a test collects (:func:`said_here`), and a progress reporter seen from any process
(:class:`FileReporter`). Shared by the worker tests of ``ikkt.parallel`` and
``cross_validate``."""

from __future__ import annotations

import contextlib
import logging
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

from ikkt import progress


@contextlib.contextmanager
def said_here(
    logger: logging.Logger, level: int, category: type[Warning], action: str
) -> Iterator[list[tuple[str, str]]]:
    """Inside: ``("log", message)`` for each record of ``logger`` at ``level`` and above and
    ``(category name, "message at file:line")`` for each warning shown here (``category``
    under the filter ``action``), in their order, appended to the yielded list."""
    said: list[tuple[str, str]] = []

    class Said(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            said.append(("log", record.getMessage()))

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        said.append((category.__name__, f"{message} at {Path(filename).name}:{lineno}"))

    handler, old_level = Said(level=level), logger.level
    logger.addHandler(handler)
    logger.setLevel(min(level, old_level) if old_level else level)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter(action, category)
            warnings.showwarning = show
            yield said
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)


class FileReporter:
    """Writes ``pid start|advance|finish label`` lines to a file: seen from any process."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def _line(self, what: str, task: progress.Task) -> None:
        with self.path.open("a") as f:
            f.write(f"{os.getpid()} {what} {task.label}\n")

    def start(self, task: progress.Task) -> None:
        self._line("start", task)

    def advance(self, task: progress.Task, n: int) -> None:
        self._line("advance", task)

    def finish(self, task: progress.Task) -> None:
        self._line("finish", task)
