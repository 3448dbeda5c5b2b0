"""The ikkt exception hierarchy.

Every error the library raises on purpose derives from :class:`IkktError`, so a caller can catch
one type. Messages name the offending item and, where there is one, the fix.

A fix that reads differently in Python code and on the ``ikkt`` command line (``degrees=True``
vs ``--degrees``) is given twice: ``hint`` for Python, ``cli_hint`` for the command. The
message (``str(error)``) is ``cause; hint``; the command prints :meth:`IkktError.cli_message`,
``cause; cli_hint``.
"""

from __future__ import annotations


class IkktError(Exception):
    """Base class of all errors raised by ikkt.

    Args:
        *args: the message (the cause), as for :class:`Exception`.
        hint: the fix, worded for Python code; appended to the message after ``"; "``.
        cli_hint: the same fix worded for the ``ikkt`` command (its flags and task-file keys),
            used by :meth:`cli_message`; ``None``: the Python wording fits both.

    Attributes:
        cause: the message without the hint.
        hint: as given.
        cli_hint: as given.
    """

    def __init__(self, *args: object, hint: str | None = None, cli_hint: str | None = None) -> None:
        self.cause = str(args[0]) if args else ""
        if hint and args:
            args = (f"{args[0]}; {hint}", *args[1:])
        super().__init__(*args)
        self.hint = hint
        self.cli_hint = cli_hint

    def cli_message(self) -> str:
        """The message for the command line: the cause and :attr:`cli_hint` (else the message)."""
        if self.cli_hint is None:
            return str(self)
        return f"{self.cause}; {self.cli_hint}"


class InvalidInputError(IkktError, ValueError):
    """An argument has the wrong shape, type, range, or contains NaN/inf."""


class UnknownNameError(IkktError, KeyError):
    """A frame, joint, parameter or environment name that does not exist."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class UnknownFrameError(UnknownNameError):
    """A frame name that is not in the robot model."""


class UnknownJointError(UnknownNameError):
    """A joint name that is not in the robot model."""


class UnknownParameterError(UnknownNameError):
    """A cost parameter name that the problem does not define."""


class MissingEnvironmentError(UnknownNameError):
    """An environment value (entry of y) that a feature needs was not given."""


class RobotModelError(IkktError):
    """A robot model could not be loaded or reduced."""


class DemonstrationError(IkktError, ValueError):
    """A demonstration does not fit the problem or violates its constraints."""


class LearningError(IkktError):
    """Inverse KKT learning cannot produce a meaningful answer (e.g. no information)."""


class RecordingError(DemonstrationError):
    """A recording cannot be read or turned into a demonstration.

    The message names the file, the column/topic/joint and the fix; the same facts are kept as
    attributes for programs (``path``, ``column``, ``topic``; ``None`` when not applicable).
    ``hint``/``cli_hint``: as for :class:`IkktError`.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        column: str | None = None,
        topic: str | None = None,
        hint: str | None = None,
        cli_hint: str | None = None,
    ) -> None:
        super().__init__(message, hint=hint, cli_hint=cli_hint)
        self.path = path
        self.column = column
        self.topic = topic


class DegreesError(RecordingError):
    """Joint values that look like degrees (:func:`ikkt.demos.recordings.degrees_error`).

    The readers only warn with it (``Recording.warnings``); ``ikkt import`` raises it unless
    given ``--degrees``.
    """


class TimeUnitError(RecordingError):
    """Times that look like another unit's (:func:`ikkt.demos.recordings.fitting_time_unit`):
    a step unusual for a joint recording, or a motion time-scaled far from the horizon.

    The readers and the conversion only warn with it (``Recording.warnings``); ``ikkt import``
    raises it when another unit fits both the rate and the task's horizon (and does not repeat
    the warnings of this kind: the error says it).
    """


class TaskError(InvalidInputError):
    """A task file (or a scene file) is malformed.

    The message starts with ``file:line: key.path:`` where known and ends with the fix; the same
    facts are kept as attributes for programs (``path``, ``key``, ``line``; ``None`` when not
    applicable).
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        key: str | None = None,
        line: int | None = None,
    ) -> None:
        super().__init__(message)
        self.path = path
        self.key = key
        self.line = line
