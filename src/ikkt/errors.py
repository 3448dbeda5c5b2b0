"""The ikkt exception hierarchy.

Every error the library raises on purpose derives from :class:`IkktError`, so a caller can catch
one type. Messages name the offending item and, where there is one, the fix.
"""

from __future__ import annotations


class IkktError(Exception):
    """Base class of all errors raised by ikkt."""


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
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        column: str | None = None,
        topic: str | None = None,
    ) -> None:
        super().__init__(message)
        self.path = path
        self.column = column
        self.topic = topic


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
