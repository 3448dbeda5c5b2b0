"""What a piece of work run in an :mod:`ikkt.parallel` worker process says, said by the parent.

A worker process is forked with the parent's logging, progress reporter and context
variables (:func:`~ikkt.learning.kkt.violations_warned_once`,
:func:`~ikkt.learning.options.options_in_task_file`, the scoped collectors): what it printed
itself would interleave with the other workers' lines and tear the parent's progress bars,
and a warning said once per run would be said once per worker. So inside
:func:`said_by_parent` a worker draws no progress and keeps the log records of the ``ikkt``
loggers instead of writing them; :func:`say` has the parent log them in the order of the work
(``ikkt.cross_validate``: fold by fold), each :func:`~ikkt.learning.kkt.warn_once` warning
through the parent's own ``warn_once``, so the lines are the ones one process prints.

The same for Python's :mod:`warnings` (a user's learner, numpy's ``RuntimeWarning``): the
worker's filters, the parent's at the fork, decide as they would here (``"error"`` raises in
the fold; ``"ignore"`` drops), and what they would show is kept, in order with the log
records, instead of shown; :func:`say` re-issues it with :func:`warnings.warn_explicit` at its
place (file, line, module) and in its module's registry here, so that the parent's filters and
once-per-place registry decide: a warning the ``"default"`` action shows once per place is
shown once, not once per worker.
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import pickle
import sys
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from .. import progress
from .kkt import _WARNED, WARN_ONCE, violations_warned_once, warn_once


@dataclass
class Warned:
    """A Python warning a worker's filters would have shown: what
    :func:`warnings.warn_explicit` takes to show it again (:func:`say`)."""

    message: Warning | str
    category: type[Warning]
    filename: str
    lineno: int
    module: str | None  # the module that warned (its filters match it), if found


#: what a worker said, in its order: log records and Python warnings
Said = logging.LogRecord | Warned


class _Keep(logging.Handler):
    """Keeps every record it is given, and every warning shown (:meth:`showwarning`)."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[Said] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def showwarning(
        self,
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        """:func:`warnings.showwarning`'s stand-in: keeps the warning with its module."""
        self.records.append(Warned(message, category, filename, lineno, _module(filename, lineno)))


def _module(filename: str, lineno: int) -> str | None:
    """The name of the module whose code at ``filename:lineno`` is on the stack (the place a
    warning is attributed to: its ``__warningregistry__`` and the filters' ``module``)."""
    frame = inspect.currentframe()
    while frame is not None:
        if frame.f_code.co_filename == filename and frame.f_lineno == lineno:
            name = frame.f_globals.get("__name__")
            return name if isinstance(name, str) else None
        frame = frame.f_back
    return None


@contextlib.contextmanager
def said_by_parent() -> Iterator[list[Said]]:
    """In a worker: no progress drawn, the log records of the ``ikkt`` loggers (and of any
    other that reaches the root logger: a user's learner) and the Python warnings its filters
    would show kept in the yielded list, in their order (picklable once the block ends),
    instead of written, and a fresh warn-once scope when the parent has one (a process that
    ran other work before says its warnings again: the parent's :func:`say` says each
    once)."""
    loggers = [logging.getLogger("ikkt"), logging.getLogger()]
    saved = [(list(lg.handlers), lg.propagate) for lg in loggers]
    keep = _Keep()
    for lg in loggers:
        lg.handlers, lg.propagate = [keep], False
    scoped = _WARNED.get() is not None
    try:
        with (
            progress.reporting(None),
            violations_warned_once() if scoped else _nothing(),
            warnings.catch_warnings(),  # the filters as they were; showwarning restored
        ):
            warnings.showwarning = keep.showwarning
            yield keep.records
    finally:
        for lg, (handlers, propagate) in zip(loggers, saved, strict=True):
            lg.handlers, lg.propagate = handlers, propagate
        keep.records[:] = [_portable(r) for r in keep.records]


@contextlib.contextmanager
def _nothing() -> Iterator[None]:
    yield


def _portable(record: Said) -> Said:
    """``record`` ready to be pickled: its traceback as text, its arguments in the message
    when they do not pickle (an :class:`~ikkt.errors.IkktError` argument does: the command
    line prints its ``cli_message``); a warning's message as text and its category the
    nearest class that pickles when they do not (a class defined in a function)."""
    if isinstance(record, Warned):
        if not _pickles(record.message):
            record.message = str(record.message)
        record.category = next(c for c in record.category.__mro__ if _pickles(c))
        return record
    if record.exc_info:
        record.exc_text = logging.Formatter().formatException(record.exc_info)
        record.exc_info = None
    if not _pickles(record.args):
        record.msg, record.args = record.getMessage(), None
    return record


def _pickles(value: Any) -> bool:
    try:
        pickle.dumps(value)
    except Exception:  # noqa: BLE001 - anything a user logged or warned with
        return False
    return True


#: the once-per-place registries of warnings from modules this process has not imported
_REGISTRIES: dict[str, dict[Any, Any]] = {}


def _warn_again(w: Warned) -> None:
    """Issue a worker's warning here, at its place and in its module's registry (as
    :func:`warnings.warn` would have here): this process's filters decide."""
    module = sys.modules.get(w.module) if w.module else None
    if module is not None:
        registry = vars(module).setdefault("__warningregistry__", {})
    else:
        registry = _REGISTRIES.setdefault(w.module or w.filename, {})
    warnings.warn_explicit(
        w.message, w.category, w.filename, w.lineno, module=w.module, registry=registry
    )


def say(records: Sequence[Said]) -> None:
    """Log a worker's ``records`` here, in their order, and issue its warnings again
    (:func:`said_by_parent`)."""
    for record in records:
        if isinstance(record, Warned):
            _warn_again(record)
            continue
        logger = logging.getLogger(record.name)
        once = getattr(record, WARN_ONCE, None)
        if once is not None:  # said once per run: the parent knows what was said before
            warn_once(logger, once[0], once[1])
        else:
            logger.handle(record)
