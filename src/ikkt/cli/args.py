"""Argument parsing shared by every ``ikkt`` command: one-line errors that name the flag.

:class:`ArgumentParser` prints ``error: <prog>: <message>`` (one line, no usage block) and
exits with status 2; the ``type=`` helpers reject values that argparse would accept but the
commands cannot use (NaN, negative noise, an empty output path), naming the flag through
argparse (``argument --noise: ...``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn

#: exit status of every user error (bad flag, value, path, missing extra)
USAGE_ERROR = 2


class ArgumentParser(argparse.ArgumentParser):
    """:class:`argparse.ArgumentParser` whose errors are one ``error: ...`` line, status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(USAGE_ERROR)


def finite_float(text: str) -> float:
    """A finite number (not NaN or ±inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number ≥ 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be ≥ 0")
    return value


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def _int_at_least(text: str, low: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < low:
        raise argparse.ArgumentTypeError(f"{text!r} must be an integer ≥ {low}")
    return value


def positive_int(text: str) -> int:
    """An integer ≥ 1."""
    return _int_at_least(text, 1)


def nonnegative_int(text: str) -> int:
    """An integer ≥ 0 (e.g. a random seed)."""
    return _int_at_least(text, 0)


def output_path(text: str) -> str:
    """A non-empty file or folder path without NUL bytes."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the path is empty; give a file name")
    if "\0" in text:
        raise argparse.ArgumentTypeError("the path contains a NUL byte")
    return text
