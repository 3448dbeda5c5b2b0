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

What an item says in a worker is said here, just before its result is yielded (or its
exception raised): its log records and the Python warnings the filters would show are kept in
the worker and handled here, in the loop's order (:mod:`ikkt._relay`), so the lines, their
order and the warnings shown once per place are those of one process, for any worker count; a
worker draws no progress (the caller's bar advances as its loop reads the results). A module
whose records or context need more adds it with :func:`register` (:mod:`ikkt.learning`: a
fresh warn-once scope per item, its warnings said through the parent's ``warn_once``). This
costs about 20 µs per item, against the ~0.3 ms of an item's round trip to a worker.

How many BLAS threads: ikkt's linear algebra is many small operations (batched 4×4 products
along the joint chain, banded Cholesky factorisations of half-bandwidth ≈ 20, small dense
least-squares problems). BLAS threads do not speed them up, and where processes share the
cores they slow them down: the tutorial's ``ikkt evaluate`` on 2 cores, shared with other jobs
(load 4), took 21.5–24.0 s in one process with OpenBLAS's default of a thread per core against
12.1–12.6 s with one, and 9.1 s against 6.1 s with ``--workers 2`` at a lower load (the same
table). So a worker runs at most its share of the cores, ``available() // workers`` threads
(:func:`lower_blas_threads`; never more than it had), and the ``ikkt`` command one
(:func:`one_blas_thread_unless_set`) unless the environment sets a count
(:data:`THREAD_VARIABLES`). A program that imports ikkt keeps its own setting:
``threadpoolctl.threadpool_limits(1)`` gives it what the command does.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import pickle
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import AbstractContextManager, contextmanager
from typing import Any, TypeVar

from . import _relay, progress
from .errors import InvalidInputError

T = TypeVar("T")
R = TypeVar("R")

_state = {"workers": 1, "in_worker": False}
#: the environment variables that set a BLAS or OpenMP thread count
THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
)
# the loop a pool's processes run, set before they are forked (they inherit it)
_TASK: dict[str, Any] = {}
#: a context a module opens around each item run in a worker (:func:`register`)
Scope = Callable[[], AbstractContextManager[object]]
#: what modules add to every item run in a worker (:func:`register`), by name
_HOOKS: dict[str, tuple[Scope | None, _relay.Relay | None]] = {}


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


def register(
    name: str,
    *,
    scope: Scope | None = None,
    relay: _relay.Relay | None = None,
) -> None:
    """Add to every :func:`ordered_map` item run in a worker process (``name``: the module's
    own; registered again, replaced): ``scope()``, a context entered around each item there
    (:mod:`ikkt.learning`: a fresh warn-once scope); ``relay(record)``, which says one of the
    item's log records here its own way and returns ``True``, or returns ``False`` (its logger
    handles it)."""
    _HOOKS[name] = (scope, relay)


def thread_count_set() -> bool:
    """Whether the environment sets a thread count (:data:`THREAD_VARIABLES`, not blank)."""
    return any(os.environ.get(name, "").strip() for name in THREAD_VARIABLES)


def lower_blas_threads(n: int) -> None:
    """Lower the thread count of every BLAS library loaded in this process (numpy's and
    SciPy's OpenBLAS are two) to at most ``n``, through threadpoolctl; a count already at or
    below ``n`` is kept."""
    from threadpoolctl import ThreadpoolController

    for lib in ThreadpoolController().select(user_api="blas").lib_controllers:
        if lib.num_threads > n:
            lib.set_num_threads(n)


def one_blas_thread_unless_set() -> None:
    """One BLAS thread for this process (the ``ikkt`` command's) unless the environment
    sets a count (:func:`thread_count_set`): the libraries loaded now are lowered to one, and
    those loaded later (SciPy's, on its first import) start with one: ``OPENBLAS_NUM_THREADS``,
    ``MKL_NUM_THREADS`` and ``BLIS_NUM_THREADS`` are set to 1, also for the processes this one
    starts."""
    if thread_count_set():
        return
    for name in THREAD_VARIABLES[1:]:
        os.environ[name] = "1"
    lower_blas_threads(1)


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
    size = min(n, len(todo))
    pool = ProcessPoolExecutor(
        max_workers=size,
        mp_context=multiprocessing.get_context("fork"),
        initializer=_start_worker,
        initargs=(size,),
    )
    try:
        relays = [relay for _, relay in _HOOKS.values() if relay is not None]
        for kind, value, said in pool.map(_run, range(len(todo))):
            _relay.said(said, relays)  # what the item logged and warned, in the loop's order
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


def _start_worker(size: int) -> None:
    """A worker's start, one of ``size``: it is one (:func:`in_worker`), its nested loops run
    serially (:func:`current` says 1), its BLAS runs at most its share of the cores
    (``available() // size`` threads, :func:`lower_blas_threads`); Ctrl-C is for the caller, which
    stops the workers (no traceback each)."""
    _state["in_worker"] = True
    _state["workers"] = 1
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    lower_blas_threads(max(1, available() // size))


def _run(index: int) -> tuple[str, Any, list[_relay.Said]]:
    """One item in a worker process: ``("ok", result, said)`` or ``("raise", exception,
    said)``, ``said`` what it logged and warned (kept: :func:`ikkt._relay.kept`); no progress
    drawn, in the registered scopes (:func:`register`)."""
    with _relay.kept() as said, progress.reporting(None), contextlib.ExitStack() as scopes:
        for scope, _ in _HOOKS.values():
            if scope is not None:
                scopes.enter_context(scope())
        try:
            out = "ok", _TASK["fn"](_TASK["items"][index])
        except Exception as exc:  # raised in the caller's process (ordered_map)
            out = "raise", _portable(exc)
    return out[0], out[1], said


def _portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a ``RuntimeError`` that names it (what a worker
    returns of an error: raised in the caller's process)."""
    try:
        copy = pickle.loads(pickle.dumps(exc))
    except Exception:
        return RuntimeError(f"{type(exc).__name__} in a worker process: {exc}")
    return copy if isinstance(copy, Exception) else RuntimeError(str(exc))
