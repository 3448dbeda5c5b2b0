"""A key time of a problem and the terms placed relative to it (:class:`KeyTime`), the input
of :class:`ikkt.learning.keytimes.KeyedProblem`."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InvalidInputError


@dataclass(frozen=True)
class KeyTime:
    """A named key time of a problem and the terms placed relative to it.

    Attributes:
        name: the key time's name (e.g. ``"C"``), for reports.
        at: terms at one step ``K + δ`` (``δ`` as in the reference problem).
        after: terms from ``K + δ`` to ``T``.
        before: terms from 1 to ``K + δ``.

    Each of ``at``, ``after`` and ``before`` takes term names, or one name as a string
    (``at="via"`` is ``at=("via",)``).

    Raises:
        InvalidInputError: a term list that is not names.
    """

    name: str
    at: tuple[str, ...] = ()
    after: tuple[str, ...] = ()
    before: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for form in ("at", "after", "before"):
            names = getattr(self, form)
            if isinstance(names, str):  # one term name, not its characters
                names = (names,)
            try:
                names = tuple(names)
            except TypeError:
                names = (names,)
            bad = [n for n in names if not isinstance(n, str)]
            if bad:
                raise InvalidInputError(
                    f"KeyTime {self.name!r}: {form} must be term names (a string or a list of "
                    f"strings), got {bad[0]!r}"
                )
            object.__setattr__(self, form, names)
