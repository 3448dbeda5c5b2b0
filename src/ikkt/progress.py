"""Progress of long loops: told to a listener when one is installed, a no-op otherwise.

The library never prints. Its long loops (demonstrations, learning over many demonstrations,
refinement iterations, held-out re-planning and random draws, benchmarks) say how far they are
through this module; an application installs a :class:`Reporter` for the duration of a command
with :func:`reporting` (the ``ikkt`` command line draws bars on a terminal and, with ``-v``,
prints one line per stage). Without a reporter every call costs a context-variable look-up.

The reporter and the stack of open tasks live in :class:`contextvars.ContextVar` objects, so a
``reporting`` block is undone on exit (nested blocks restore the previous reporter), and
threads that do not copy the context stay silent. ::

    from ikkt import progress

    for pl in progress.track(placements, "demonstrations", unit="demo"):
        ...                                        # one step per item
    with progress.task("trajectory matching", total=max_iterations, unit="it") as t:
        while not done:
            ...
            t.advance()                            # one step
    with progress.stage("held-out table"):          # a named group without a count: the
        report = evaluate_generalisation(...)      # tasks inside are shown under its name

A task opened while another is open is its child (``Task.parent``); top-level tasks are the
*stages* of a command.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections.abc import Iterable, Iterator, Sized
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

T = TypeVar("T")


@dataclass
class Task:
    """One loop being reported.

    Attributes:
        label: what the loop does ("demonstrations", "held-out re-planning").
        total: number of steps, ``None`` when unknown (a :func:`stage`).
        unit: what one step is ("demo", "plan", "it").
        parent: the task that was open when this one started (``None``: a stage).
        done: steps done so far.
        started: ``time.perf_counter()`` at the start [s].
        failed: the block was left by an exception.
    """

    label: str
    total: int | None
    unit: str = "it"
    parent: Task | None = None
    done: int = 0
    started: float = field(default_factory=time.perf_counter)
    failed: bool = False

    @property
    def path(self) -> tuple[str, ...]:
        """Labels from the outermost task to this one."""
        return (*self.parent.path, self.label) if self.parent is not None else (self.label,)

    @property
    def depth(self) -> int:
        """0 for a stage, 1 for a task inside it, ..."""
        return 0 if self.parent is None else self.parent.depth + 1

    @property
    def seconds(self) -> float:
        """Time since the start [s]."""
        return time.perf_counter() - self.started

    def advance(self, n: int = 1) -> None:
        """``n`` more steps done."""
        self.done += n
        rep = _REPORTER.get()
        if rep is not None:
            rep.advance(self, n)


class Reporter(Protocol):
    """What an application implements to hear about progress (all calls on the loop's thread)."""

    def start(self, task: Task) -> None:
        """``task`` begins (its ``parent`` is open)."""

    def advance(self, task: Task, n: int) -> None:
        """``task`` made ``n`` more steps (``task.done`` is updated)."""

    def finish(self, task: Task) -> None:
        """``task`` ends (normally, or ``task.failed``)."""


_REPORTER: contextvars.ContextVar[Reporter | None] = contextvars.ContextVar(
    "ikkt_progress_reporter", default=None
)
_OPEN: contextvars.ContextVar[Task | None] = contextvars.ContextVar(
    "ikkt_progress_open", default=None
)


def active() -> bool:
    """Whether a reporter is installed (lets a caller skip preparing a costly label)."""
    return _REPORTER.get() is not None


@contextlib.contextmanager
def reporting(reporter: Reporter | None) -> Iterator[None]:
    """Install ``reporter`` for the ``with`` block (``None``: silence); restored on exit."""
    token = _REPORTER.set(reporter)
    open_token = _OPEN.set(None)
    try:
        yield
    finally:
        _OPEN.reset(open_token)
        _REPORTER.reset(token)


@contextlib.contextmanager
def task(label: str, total: int | None = None, unit: str = "it") -> Iterator[Task]:
    """A loop of ``total`` steps (``None``: unknown); call :meth:`Task.advance` per step.

    Without a reporter the task is still returned (its counter works) and nothing is told.
    """
    rep = _REPORTER.get()
    parent = _OPEN.get()
    t = Task(label, None if total is None else int(total), unit, parent)
    if rep is None:
        yield t
        return
    token = _OPEN.set(t)
    rep.start(t)
    try:
        yield t
    except GeneratorExit:  # a tracked loop left early: not a failure
        raise
    except BaseException:
        t.failed = True
        raise
    finally:
        _OPEN.reset(token)
        rep.finish(t)


def stage(label: str) -> contextlib.AbstractContextManager[Task]:
    """A named group of work without a count of its own (the tasks inside show its name)."""
    return task(label, None, "stage")


def track(
    items: Iterable[T], label: str, total: int | None = None, unit: str = "it"
) -> Iterator[T]:
    """Iterate over ``items``, one step per item (``total`` defaults to ``len(items)``)."""
    if _REPORTER.get() is None:
        return iter(items)
    if total is None and isinstance(items, Sized):
        total = len(items)
    return _tracked(items, label, total, unit)


def _tracked(items: Iterable[T], label: str, total: int | None, unit: str) -> Iterator[T]:
    with task(label, total, unit) as t:
        for item in items:
            yield item
            t.advance()
