"""What the ``ikkt`` command prints besides its results: progress, log lines, quiet mode.

* ``-v``/``-vv``/``-q`` (``--verbose``/``--quiet``) are accepted anywhere on the command line,
  before or after the subcommand, also for delegated commands (``ikkt reproduce box-slide -v``):
  :func:`split_flags` takes them out before parsing.
* Progress: :class:`TerminalReporter` hears the library's :mod:`ikkt.progress` and draws one
  `tqdm <https://tqdm.github.io>`_ bar per counted loop (nested loops below it, cleared when
  they end; top-level bars stay), only when stderr is a terminal (not ``TERM=dumb``) and not
  with ``-q``. Loops shorter than :data:`BAR_DELAY` seconds draw nothing.
* ``-v``: one line per stage (a top-level task) when it ends, ``name: 8 of 8 in 12.3 s``, and
  the library's ``info`` log lines; ``-vv``: its ``debug`` lines too (the solver's per-iteration
  lines) and the traceback of an internal error. Log lines go through the bars (``tqdm.write``)
  so that a bar is never torn.
* ``-q``: no progress, no log lines below ``error``, and no report on stdout; files asked for
  (``--json PATH``, ``--plots DIR``, ``-o``) are still written, and a workflow command's
  ``--json`` object is still printed (:func:`result_stream`). Errors are always printed.

Piped output (stderr not a terminal) carries no control characters: no bars, no colours.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import IO, Any

from ikkt import progress
from ikkt.errors import IkktError

#: seconds a loop must run before its bar is drawn (short loops stay invisible)
BAR_DELAY = 0.5
#: the bars: label, percentage, bar, count, elapsed and remaining time (no rate: room for the bar)
BAR_FORMAT = "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}<{remaining}]"
_VERBOSE = {"-v": 1, "-vv": 2, "-vvv": 3, "--verbose": 1}
_QUIET = ("-q", "--quiet")


@dataclass(frozen=True)
class Flags:
    """The verbosity of one command: ``verbose`` 0..3 (``-v`` counts), ``quiet``."""

    verbose: int = 0
    quiet: bool = False

    def argv(self) -> list[str]:
        """The same flags as arguments (for a child ``ikkt`` process)."""
        return ["-q"] if self.quiet else ["-v"] * self.verbose


def split_flags(argv: Sequence[str]) -> tuple[Flags, list[str]]:
    """Take ``-v``, ``-vv``, ``--verbose``, ``-q``, ``--quiet`` out of ``argv`` (up to ``--``).

    Returns:
        The flags and the remaining arguments in their order.

    Raises:
        ValueError: both ``-q`` and ``-v`` were given.
    """
    verbose, quiet, rest = 0, False, []
    args = list(argv)
    for i, a in enumerate(args):
        if a == "--":
            rest += args[i:]
            break
        if a in _VERBOSE:
            verbose += _VERBOSE[a]
        elif a in _QUIET:
            quiet = True
        else:
            rest.append(a)
    if quiet and verbose:
        raise ValueError("-q (quiet) and -v (verbose) contradict each other; give one of them")
    return Flags(min(verbose, 3), quiet), rest


# ------------------------------------------------------------------------------ the session
_STATE: dict[str, Any] = {"flags": Flags(), "stdout": None}


def current() -> Flags:
    """The flags of the running command (``Flags()`` outside one)."""
    flags: Flags = _STATE["flags"]
    return flags


def result_stream() -> IO[str]:
    """Where asked-for results go: stdout, also under ``-q`` (``--json`` objects)."""
    out = _STATE["stdout"]
    return out if out is not None else sys.stdout


def bars_possible(stream: IO[str] | None = None) -> bool:
    """Whether progress bars can be drawn on ``stream`` (default stderr): a terminal."""
    s = sys.stderr if stream is None else stream
    try:
        tty = bool(s.isatty())
    except (AttributeError, ValueError):
        return False
    return tty and os.environ.get("TERM", "") != "dumb"


@contextlib.contextmanager
def session(flags: Flags) -> Iterator[None]:
    """Logging, progress and quiet mode of one command (restored afterwards)."""
    reporter = TerminalReporter(bars=not flags.quiet and bars_possible(), stages=flags.verbose > 0)
    logger = logging.getLogger("ikkt")
    saved = (logger.level, logger.propagate, list(logger.handlers))
    handler = _Handler(reporter, detailed=flags.verbose >= 2)
    logger.handlers = [handler]
    logger.propagate = False
    logger.setLevel(_level(flags))
    old = dict(_STATE)
    _STATE.update(flags=flags, stdout=sys.stdout)
    try:
        with contextlib.ExitStack() as stack:
            if flags.quiet:
                sink = stack.enter_context(open(os.devnull, "w", encoding="utf-8"))
                stack.enter_context(contextlib.redirect_stdout(sink))
            active = reporter if (reporter.bars or reporter.stages) else None
            stack.enter_context(progress.reporting(active))
            yield
    finally:
        reporter.close()
        _STATE.update(old)
        logger.setLevel(saved[0])
        logger.propagate = saved[1]
        logger.handlers = saved[2]


def _level(flags: Flags) -> int:
    if flags.quiet:
        return logging.ERROR
    return {0: logging.WARNING, 1: logging.INFO}.get(flags.verbose, logging.DEBUG)


class _Handler(logging.Handler):
    """Log records as ``warning: message`` lines on stderr, written around the bars."""

    def __init__(self, reporter: TerminalReporter, detailed: bool) -> None:
        super().__init__()
        self.reporter = reporter
        self.detailed = detailed

    def emit(self, record: logging.LogRecord) -> None:
        try:
            args = record.args if record.msg == "%s" else None
            arg = args[0] if isinstance(args, tuple) and len(args) == 1 else None
            # a warning given as an ikkt error carries its fix in the command's wording
            msg = arg.cli_message() if isinstance(arg, IkktError) else record.getMessage()
            where = f" {record.name}" if self.detailed else ""
            text = f"{record.levelname.lower()}{where}: {msg}"
            if record.exc_info and self.detailed:
                text += "\n" + logging.Formatter().formatException(record.exc_info)
            self.reporter.write(text)
        except Exception:  # noqa: BLE001 - logging must never raise
            self.handleError(record)


def _size() -> tuple[int, int]:
    """Columns and lines of the terminal on stderr (0 when it reports none)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except (AttributeError, OSError, ValueError):
        return 0, 0
    return size.columns, size.lines


# ------------------------------------------------------------------------------ the reporter
class TerminalReporter:
    """Progress bars on a terminal (tqdm) and, with ``stages``, a line per finished stage.

    Args:
        bars: draw bars (the caller checked that stderr is a terminal).
        stages: print ``label: done of total in s`` when a top-level task ends.
    """

    def __init__(self, bars: bool, stages: bool) -> None:
        self.bars = bars
        self.stages = stages
        self._open: dict[int, Any] = {}
        self._tqdm: Any = None
        if bars:
            try:
                from tqdm import tqdm
            except ImportError:  # a dependency; without it there are no bars, nothing else
                self.bars = False
            else:
                self._tqdm = tqdm

    def start(self, task: progress.Task) -> None:
        if not self.bars or task.total is None:
            return
        width, height = _size()
        self._open[id(task)] = self._tqdm(
            total=task.total,
            desc=self._desc(task),
            unit=task.unit,
            bar_format=BAR_FORMAT,
            file=sys.stderr,
            position=len(self._open),
            leave=not self._open,  # the outermost bar stays, nested ones are cleared
            ncols=None if width else 80,  # a terminal that reports no size: 80 × 24
            nrows=None if height else 24,
            dynamic_ncols=bool(width),
            mininterval=0.2,
            delay=BAR_DELAY,
        )

    def _desc(self, task: progress.Task) -> str:
        """The bar's label: under another bar indented, else with its enclosing stages."""
        if self._open:
            return "  " * len(self._open) + task.label
        stages: list[str] = []
        t = task.parent
        while t is not None:
            stages.insert(0, t.label)
            t = t.parent
        return " › ".join([*stages, task.label])

    def advance(self, task: progress.Task, n: int) -> None:
        bar = self._open.get(id(task))
        if bar is not None:
            bar.update(n)

    def finish(self, task: progress.Task) -> None:
        bar = self._open.pop(id(task), None)
        if bar is not None:
            bar.close()
        if self.stages and task.parent is None:
            count = f"{task.done} of {task.total} in " if task.total is not None else ""
            end = " (stopped)" if task.failed else ""
            self.write(f"{task.label}: {count}{task.seconds:.1f} s{end}")

    def write(self, text: str) -> None:
        """A line on stderr that does not tear the bars."""
        if self._open and self._tqdm is not None:
            self._tqdm.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        """Close bars left open (an interrupted command)."""
        for bar in self._open.values():
            bar.close()
        self._open.clear()
