"""A container that exists only inside a ``with`` block: :class:`Scoped`.

Some warnings are said differently when a caller summarises them (:func:`ikkt.cross_validate`
says once for all its folds what each fold would repeat) or once per run
(:func:`~ikkt.learning.kkt.violations_warned_once`). The caller opens a scope, which sets a
fresh container in a :class:`contextvars.ContextVar` (reset on exit, so scopes nest and threads
that do not copy the context see none); the code that warns looks it up and, inside one,
records instead of logging (:func:`collect`)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextvars import ContextVar
from typing import Generic, TypeVar

C = TypeVar("C")
T = TypeVar("T")


class Scoped(Generic[C]):
    """A container made fresh by each :meth:`scope` and seen by :meth:`get` inside it.

    Args:
        name: the context variable's name (for debugging).
        new: makes the container (``list``, ``set``...).
    """

    def __init__(self, name: str, new: Callable[[], C]) -> None:
        self._var: ContextVar[C | None] = ContextVar(name, default=None)
        self._new = new

    @contextlib.contextmanager
    def scope(self) -> Iterator[C]:
        """Inside, :meth:`get` is a new container (yielded); the previous one again on exit."""
        box = self._new()
        token = self._var.set(box)
        try:
            yield box
        finally:
            self._var.reset(token)

    def get(self) -> C | None:
        """The innermost open scope's container; ``None`` outside every scope."""
        return self._var.get()


def collect(scoped: Scoped[list[T]], *items: T) -> bool:
    """Append ``items`` to the open scope's list: ``True``; ``False`` outside a scope (the
    caller logs instead)."""
    box = scoped.get()
    if box is None:
        return False
    box.extend(items)
    return True
