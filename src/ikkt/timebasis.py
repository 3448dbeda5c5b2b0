"""Time bases for cost weights: ``w_t = Σ_j θ_j b_j(t)`` over a term's time selection.

A cost term with a basis gets one parameter per basis function (named ``"<param>[j]"``) instead
of one constant weight. Row ``r`` of the term at time ``t`` has ``A[r, j] = s · b_j(t)``
(``s`` the term's ``effective_weight``), so learning stays linear in θ: the KKT matrix ``M``
gets one column per basis parameter, and identifiability is reported per basis parameter.

Three families, all placed over the term's own time steps ``t_first..t_last``:

* ``"rbf"``: Gaussian radial basis functions ``b_j(t) = exp(−½((t − c_j)/width)²)`` with
  ``count`` centres ``c_j`` evenly spaced from ``t_first`` to ``t_last`` (one centre: the
  middle); ``width`` is the standard deviation in time steps.
* ``"piecewise"``: piecewise-constant indicators of ``count`` equal segments of
  ``[t_first, t_last + 1)``.
* ``"hat"``: piecewise-linear hat functions on ``count`` evenly spaced knots (they sum to 1:
  ``w_t`` interpolates the knot values θ_j linearly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError

Array = NDArray[np.float64]
BasisKind = Literal["rbf", "piecewise", "hat"]
BASIS_KINDS: tuple[BasisKind, ...] = ("rbf", "piecewise", "hat")


@dataclass(frozen=True)
class TimeBasis:
    """A basis over a term's time steps (module docstring).

    Attributes:
        kind: ``"rbf"``, ``"piecewise"`` or ``"hat"``.
        count: number of basis functions (parameters), ≥ 1.
        width: RBF standard deviation [time steps], > 0 (``"rbf"`` only; ``None`` otherwise).

    Raises:
        InvalidInputError: an unknown kind, a count that is not an integer ≥ 1, a width that is
            not finite and > 0, or a width given for a non-RBF basis.
    """

    kind: BasisKind
    count: int
    width: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in BASIS_KINDS:
            raise InvalidInputError(
                f"time basis kind must be 'rbf', 'piecewise' or 'hat', got {self.kind!r}"
            )
        c = self.count
        if not isinstance(c, (int, np.integer)) or isinstance(c, bool) or c < 1:
            raise InvalidInputError(
                f"time basis count must be an integer ≥ 1 (one parameter per basis function), "
                f"got {c!r}"
            )
        if self.kind == "rbf":
            w = self.width
            if w is None:
                raise InvalidInputError(
                    "an RBF time basis needs its width (the standard deviation, a finite number "
                    '> 0 [time steps]), e.g. { kind = "rbf", count = 5, width = 3.0 }'
                )
            if (
                not isinstance(w, (int, float))
                or isinstance(w, bool)
                or not math.isfinite(w)
                or w <= 0
            ):
                raise InvalidInputError(
                    f"RBF time basis width must be a finite number > 0 [time steps], got {w!r}"
                )
        elif self.width is not None:
            raise InvalidInputError(
                f"a {self.kind!r} time basis has no width (got {self.width!r}); only 'rbf' has"
            )

    def check(self, times: NDArray[np.intp], term: str) -> None:
        """Check that the basis fits a term's ``(nt,)`` time steps.

        Raises:
            InvalidInputError: more basis functions than time steps (some parameters would
                weigh nothing), or a ``"hat"`` basis with 2+ functions on a single step.
        """
        nt = int(np.asarray(times).size)
        if self.count > nt:
            raise InvalidInputError(
                f"term {term!r}: time basis count {self.count} exceeds its {nt} time step(s); "
                f"use count ≤ {nt} or a longer time selection"
            )

    def values(self, times: NDArray[np.intp]) -> Array:
        """``(nt, count)`` basis values ``b_j(t)`` at the term's time steps ``times``."""
        t = np.asarray(times, dtype=float)
        t0, t1 = float(t.min()), float(t.max())
        J = int(self.count)
        if self.kind == "piecewise":
            s = (t - t0) / (t1 - t0 + 1.0)
            seg = np.minimum((s * J).astype(np.intp), J - 1)
            out = np.zeros((t.size, J))
            out[np.arange(t.size), seg] = 1.0
            return out
        centres = np.array([0.5 * (t0 + t1)]) if J == 1 else np.linspace(t0, t1, J)
        if self.kind == "hat":
            if J == 1:
                return np.ones((t.size, 1))
            h = (t1 - t0) / (J - 1)
            return np.asarray(np.maximum(0.0, 1.0 - np.abs(t[:, None] - centres[None]) / h))
        assert self.width is not None
        z = (t[:, None] - centres[None]) / float(self.width)
        return np.asarray(np.exp(-0.5 * z * z))

    def parameter_names(self, param: str) -> tuple[str, ...]:
        """The parameters of a term with base parameter ``param``: ``param[0]..param[J−1]``."""
        return tuple(f"{param}[{j}]" for j in range(int(self.count)))

    def describe(self) -> dict[str, object]:
        """JSON/TOML-friendly description (the ``basis`` table of a task file)."""
        d: dict[str, object] = {"kind": self.kind, "count": int(self.count)}
        if self.width is not None:
            d["width"] = float(self.width)
        return d


def rbf_basis(count: int, width: float) -> TimeBasis:
    """``count`` Gaussian RBFs of standard deviation ``width`` [time steps]."""
    return TimeBasis("rbf", count, width)


def piecewise_basis(count: int) -> TimeBasis:
    """``count`` piecewise-constant segments of equal length."""
    return TimeBasis("piecewise", count)


def hat_basis(count: int) -> TimeBasis:
    """``count`` piecewise-linear hat functions (linear interpolation of knot values)."""
    return TimeBasis("hat", count)


def basis_from_spec(spec: object) -> TimeBasis:
    """A basis from a mapping ``{"kind", "count", "width"?}`` (task files) or a TimeBasis.

    Raises:
        InvalidInputError: not a mapping, unknown keys, or bad values (see :class:`TimeBasis`).
    """
    if isinstance(spec, TimeBasis):
        return spec
    if not isinstance(spec, dict):
        raise InvalidInputError(
            f"a time basis is a table {{kind, count, width}}, got {type(spec).__name__}"
        )
    unknown = sorted(set(spec) - {"kind", "count", "width"})
    if unknown:
        raise InvalidInputError(f"unknown time basis key(s) {unknown}; allowed: kind, count, width")
    if "kind" not in spec or "count" not in spec:
        raise InvalidInputError("a time basis needs 'kind' and 'count' (and 'width' for rbf)")
    width = spec.get("width")
    return TimeBasis(spec["kind"], spec["count"], None if width is None else width)
