"""Independent solves in worker processes: the same results as one process, sooner.

The experiments and the held-out evaluation plan many scenes that do not depend on each other
(every random θ draw in every held-out scene). :func:`ordered_map` runs such a loop in
``workers`` forked processes and yields the results in the loop's order, so the caller's
tables, caches and progress bars are the same as in one process, and so are the numbers: each
solve is deterministic and runs the same code on the same inputs, only elsewhere.

How many processes: the ``workers`` argument where a function takes one, else the process-wide
setting of :func:`workers` (1, one process, unless a ``with`` block says otherwise; the
``ikkt reproduce`` commands take ``--workers``, default :func:`available`)::

    with ikkt.parallel.workers(4):
        report = ikkt.evaluate_generalisation(...)    # re-plans in 4 processes

Worker processes are forked (Linux): the function and its items are inherited, not pickled,
so closures and lambdas work, but what they change in their own state (a counter, a cache)
stays in the worker; results are pickled back (:class:`ikkt.Solution` is plain data).
Where ``fork`` is not safe (macOS, Windows) the loop runs in this process. An exception in a
worker is raised here (re-created with its type when it pickles, else as a ``RuntimeError``
naming it) and the workers are stopped, as they are on Ctrl-C (which only the caller
handles) and when the caller stops reading the results. Inside a worker (:func:`in_worker`),
nested loops run serially.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, TypeVar

from .errors import InvalidInputError

T = TypeVar("T")
R = TypeVar("R")

_state = {"workers": 1, "in_worker": False}
# the loop a pool's processes run, set before they are forked (they inherit it)
_TASK: dict[str, Any] = {}


def available() -> int:
    """The number of CPUs this process may run on (its affinity where the OS tells it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def check_workers(n: object, what: str = "workers") -> int:
    """``n`` as a worker count ≥ 1, else :class:`~ikkt.errors.InvalidInputError`."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"{what} must be an integer ≥ 1, got {n!r}")
    return n


def current() -> int:
    """The process-wide worker count (1 unless inside a :func:`workers` block)."""
    return _state["workers"]


@contextmanager
def workers(n: int) -> Iterator[int]:
    """Run the parallel loops inside the ``with`` block in ``n`` processes (restored after).

    Raises:
        InvalidInputError: ``n`` is not an integer ≥ 1.
    """
    before = _state["workers"]
    _state["workers"] = check_workers(n)
    try:
        yield n
    finally:
        _state["workers"] = before


def in_worker() -> bool:
    """Whether this process is a worker of an :func:`ordered_map` (where nested loops run
    serially, in it)."""
    return bool(_state["in_worker"])


def can_fork() -> bool:
    """Whether worker processes can be forked safely here (Linux)."""
    return sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()


def ordered_map(
    fn: Callable[[T], R], items: Iterable[T], workers: int | None = None
) -> Iterator[R]:
    """``fn(item)`` for every item, yielded in order; in ``workers`` processes (default
    :func:`current`) when that is more than one, there are several items and :func:`can_fork`.

    Raises:
        InvalidInputError: ``workers`` is not an integer ≥ 1.
        Exception: whatever ``fn`` raised for an item (see the module docstring).
    """
    n = current() if workers is None else check_workers(workers)
    todo = list(items)
    # serially in a worker, and in a loop run while this process reads another's results
    if n <= 1 or len(todo) <= 1 or not can_fork() or in_worker() or _TASK:
        for item in todo:
            yield fn(item)
        return
    _TASK.update(fn=fn, items=todo)
    pool = ProcessPoolExecutor(
        max_workers=min(n, len(todo)),
        mp_context=multiprocessing.get_context("fork"),
        initializer=_ignore_interrupts,
    )
    try:
        for kind, value in pool.map(_run, range(len(todo))):
            if kind == "raise":
                raise value
            yield value
    except BaseException:  # an error, Ctrl-C, or the caller stopped reading: stop the workers
        procs = getattr(pool, "_processes", None) or {}  # not public before Python 3.14
        for proc in list(procs.values()):
            proc.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        _TASK.clear()


def _ignore_interrupts() -> None:
    """A worker's start: it is one (:func:`in_worker`); Ctrl-C is for the caller, which stops
    the workers (no traceback each)."""
    _state["in_worker"] = True
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run(index: int) -> tuple[str, Any]:
    """One item in a worker process: ``("ok", result)`` or ``("raise", exception)``."""
    _state["workers"] = 1  # nested loops in a worker run serially
    try:
        return "ok", _TASK["fn"](_TASK["items"][index])
    except Exception as exc:  # raised in the caller's process (ordered_map)
        return "raise", portable(exc)


def portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a ``RuntimeError`` that names it (what a worker
    returns of an error: raised in the caller's process)."""
    try:
        copy = pickle.loads(pickle.dumps(exc))
    except Exception:
        return RuntimeError(f"{type(exc).__name__} in a worker process: {exc}")
    return copy if isinstance(copy, Exception) else RuntimeError(str(exc))
