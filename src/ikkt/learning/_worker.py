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
"""

from __future__ import annotations

import contextlib
import logging
import pickle
from collections.abc import Iterator, Sequence

from .. import progress
from .kkt import _WARNED, WARN_ONCE, violations_warned_once, warn_once


class _Keep(logging.Handler):
    """Keeps every record it is given."""

    def __init__(self) -> None:
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@contextlib.contextmanager
def said_by_parent() -> Iterator[list[logging.LogRecord]]:
    """In a worker: no progress drawn, the log records of the ``ikkt`` loggers (and of any
    other that reaches the root logger: a user's learner) kept in the yielded list (picklable
    once the block ends) instead of written, and a fresh warn-once scope when the parent has
    one (a process that ran other work before says its warnings again: the parent's
    :func:`say` says each once)."""
    loggers = [logging.getLogger("ikkt"), logging.getLogger()]
    saved = [(list(lg.handlers), lg.propagate) for lg in loggers]
    keep = _Keep()
    for lg in loggers:
        lg.handlers, lg.propagate = [keep], False
    scoped = _WARNED.get() is not None
    try:
        with progress.reporting(None), violations_warned_once() if scoped else _nothing():
            yield keep.records
    finally:
        for lg, (handlers, propagate) in zip(loggers, saved, strict=True):
            lg.handlers, lg.propagate = handlers, propagate
        keep.records[:] = [_portable(r) for r in keep.records]


@contextlib.contextmanager
def _nothing() -> Iterator[None]:
    yield


def _portable(record: logging.LogRecord) -> logging.LogRecord:
    """``record`` ready to be pickled: its traceback as text, its arguments in the message
    when they do not pickle (an :class:`~ikkt.errors.IkktError` argument does: the command
    line prints its ``cli_message``)."""
    if record.exc_info:
        record.exc_text = logging.Formatter().formatException(record.exc_info)
        record.exc_info = None
    try:
        pickle.dumps(record.args)
    except Exception:  # noqa: BLE001 - anything a user logged
        record.msg, record.args = record.getMessage(), None
    return record


def say(records: Sequence[logging.LogRecord]) -> None:
    """Log a worker's ``records`` here, in their order (:func:`said_by_parent`)."""
    for record in records:
        logger = logging.getLogger(record.name)
        once = getattr(record, WARN_ONCE, None)
        if once is not None:  # said once per run: the parent knows what was said before
            warn_once(logger, once[0], once[1])
        else:
            logger.handle(record)
