"""Input checks shared by the library and its applications.

Shapes and finiteness, with messages that name the input.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Sequence
from collections.abc import Set as AbstractSet
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import IkktError, InvalidInputError

#: the longest horizon (steps) of a problem, a task file, the command line and a resampled
#: demonstration: far beyond any motion of a robot arm (100000 steps are 100 s at 1 kHz),
#: and a bound that keeps a typo (``T = 1e8``, ``rate = 1e9``) a named error instead of an
#: out-of-memory crash (re-exported as ``ikkt.task.MAX_T``)
MAX_T = 100_000


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for close matches of ``word`` among ``choices``, else ``""``."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=3, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


def unread_names(given: Iterable[str], needed: Iterable[str]) -> str:
    """``"; y also has 'targte' (did you mean 'target'?), which no term reads"`` for the names
    of ``given`` that are not ``needed`` but close to a needed name missing from ``given`` (a
    typo of it), else ``""``: a missing-name error then names the given key too."""
    have, want = [str(g) for g in given], [str(n) for n in needed]
    missing = [n for n in want if n not in have]
    typos = []
    for g in have:
        hint = did_you_mean(g, missing) if g not in want else ""
        if hint:
            typos.append(f"{g!r}{hint}")
    if not typos:
        return ""
    return f"; y also has {', '.join(typos)}, which no term reads"


def not_a_result(theta: Any, name: str = "theta") -> Any:
    """``theta`` itself, unless it is what holds a θ without being one: a learner's result
    (``ikkt.learn``, ``ikkt.learn_robust``) or a learned model (``LearnedModel.load``), for
    which numpy's "must be numeric" would not say which θ to take.

    Raises:
        InvalidInputError: naming the object and the θ it plans with.
    """
    if not hasattr(theta, "planning_theta"):
        return theta
    how = "model.theta_for(problem)" if hasattr(theta, "theta_for") else "result.planning_theta()"
    raise InvalidInputError(
        f"{name} is a {type(theta).__name__}, not θ",
        hint=f"pass {how}, the θ it plans with (by name, every parameter)",
    )


def as_float_array(
    value: ArrayLike, name: str, shape: Sequence[int | None] | None = None
) -> NDArray[np.float64]:
    """Convert ``value`` to a finite float64 array, checking its shape.

    Args:
        value: anything numpy can turn into an array.
        name: how the input is called in error messages.
        shape: expected shape; ``None`` entries match any size.

    Raises:
        InvalidInputError: not numeric, complex, wrong shape, or containing NaN/inf.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric, got {type(value).__name__}") from exc
    check_real(raw, name)
    try:
        arr = raw.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric, got {type(value).__name__}") from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            s is None or s == a for s, a in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise InvalidInputError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.logical_and.reduce(np.isfinite(arr), axis=None):  # ndarray.all, unwrapped
        bad = np.argwhere(~np.isfinite(arr))
        where = tuple(int(i) for i in bad[0]) if bad.size else ()
        raise InvalidInputError(
            f"{name} contains NaN or inf (first at index {where}); give finite values"
        )
    return arr


def check_real(arr: NDArray[Any], name: str, error: type[IkktError] = InvalidInputError) -> None:
    """Refuse complex numbers in ``arr`` (numpy would drop their imaginary parts silently, with
    only a ``ComplexWarning``), naming ``name`` and the first complex entry.

    Raises:
        error: a complex array, or an object array holding a complex number.
    """
    if arr.dtype.kind == "c":
        if not np.any(arr.imag):
            raise error(
                f"{name} holds complex numbers ({arr.dtype}, imaginary parts 0); give real "
                "values (take .real)"
            )
        flat = int(np.flatnonzero(arr.imag)[0])
    elif arr.dtype.kind == "O":
        hits = [i for i, v in enumerate(arr.flat) if isinstance(v, (complex, np.complexfloating))]
        if not hits:
            return
        flat = hits[0]
    else:
        return
    where = tuple(int(i) for i in np.unravel_index(flat, arr.shape)) if arr.ndim else ()
    raise error(
        f"{name} holds complex numbers (first at index {where}: {arr.flat[flat]}); give real "
        "values (take .real if the imaginary parts are rounding noise)"
    )


def check_fields(
    obj: object,
    *,
    positive: tuple[str, ...] = (),
    counts: tuple[str, ...] = (),
    nonnegative: tuple[str, ...] = (),
) -> None:
    """Check the fields of a settings object, naming ``Class.field`` in the error.

    Args:
        obj: the settings object.
        positive: fields that must be finite numbers > 0.
        counts: fields that must be integers ≥ 1.
        nonnegative: fields that must be finite numbers ≥ 0.

    Raises:
        InvalidInputError: the first field that fails.
    """
    cls = type(obj).__name__
    for name in counts:
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InvalidInputError(f"{cls}.{name} must be an integer ≥ 1, got {v!r}")
    for names, ok, what in (
        (positive, lambda v: v > 0, "> 0"),
        (nonnegative, lambda v: v >= 0, "≥ 0"),
    ):
        for name in names:
            v = getattr(obj, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or not ok(v)
            ):
                raise InvalidInputError(f"{cls}.{name} must be a finite number {what}, got {v!r}")


def horizon_steps(T: object, what: str, error: type[IkktError] = InvalidInputError) -> int:
    """``T`` as a number of time steps, an integer in ``1..``:data:`MAX_T` (``what`` names
    it in the error, e.g. ``"horizon T"``).

    Raises:
        error: not an integer ≥ 1, or more than :data:`MAX_T` steps.
    """
    if not isinstance(T, (int, np.integer)) or isinstance(T, bool) or T < 1:
        raise error(f"{what} must be an integer ≥ 1, got {T!r}")
    if T > MAX_T:
        raise error(
            f"{what} = {T} time steps are more than a horizon may have (T ≤ {MAX_T}, as in "
            "task files); use fewer steps (a shorter duration or a lower rate)"
        )
    return int(T)


def time_steps(times: object, T: int) -> NDArray[np.intp]:
    """The increasing time steps ``t ∈ 1..T`` of a time selection.

    ``"all"``: 1..T; ``"final"``: T; an int ``t`` in 1..T or negative from the end (−1 = T);
    a ``range`` or sequence (or set) of such ints (``range(C, T + 1)`` = from C to the end).

    Raises:
        InvalidInputError: another string, a value that is not a selection (a float, ``None``,
            a dict...), a non-integer entry, a step outside 1..T, or an empty selection.
    """
    if isinstance(times, str):
        if times == "all":
            return np.arange(1, T + 1, dtype=np.intp)
        if times == "final":
            return np.array([T], dtype=np.intp)
        raise InvalidInputError(f"times must be 'all', 'final', an int or ints, got {times!r}")
    if isinstance(times, (int, np.integer)):
        items: Iterable[object] = [times]
    elif isinstance(times, (range, Sequence, AbstractSet, np.ndarray)) and not isinstance(
        times, bytes
    ):
        items = times  # type: ignore[assignment]
    else:
        raise InvalidInputError(
            f"times must be 'all', 'final', an int, a range or a list of ints, got "
            f"{type(times).__name__} {times!r:.40}"
        )
    out = []
    for t in items:
        if not isinstance(t, (int, np.integer)) or isinstance(t, bool):
            raise InvalidInputError(f"time steps must be integers, got {t!r}")
        tt = int(t) + T + 1 if t < 0 else int(t)
        if not 1 <= tt <= T:
            raise InvalidInputError(f"time step {t} outside 1..T = 1..{T}")
        out.append(tt)
    if not out:
        raise InvalidInputError("time selection is empty")
    return np.unique(np.array(out, dtype=np.intp))


def ordinal(k: int) -> str:
    """``1st``, ``2nd``, ``3rd``, ``4th``, …, ``11th``–``13th``, ``21st``, …"""
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"
