"""Settings of :func:`ikkt.learn` (inverse KKT learning)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..errors import InvalidInputError, UnknownParameterError

if TYPE_CHECKING:
    from ..problem import MotionProblem

Method = Literal["simplex", "sphere", "joint"]


@dataclass
class LearnOptions:
    """Settings of :func:`learn`.

    Attributes:
        method: ``"simplex"``: ``min θᵀQθ`` s.t. ``θ ≥ 0, Σθ = 1`` (convex, exact).
            ``"sphere"``: the paper's ``θ ≥ 0, ‖θ‖² ≥ 1`` (non-convex; projected Newton from
            several starts). ``"joint"``: ``min Σ_d ‖2M_dθ + J_{c,d}ᵀλ_d‖²`` over ``θ ≥ 0,
            Σθ = 1`` and the multipliers, with inequality multipliers ``≥ 0`` (dense in the
            number of active inequality rows: for moderate ``a``). The result's θ is always
            reported normalised to ``Σθ = 1``.
        active_tol: an inequality row is active at a demonstration when ``g ≥ −active_tol``
            [the feature's unit]; equalities are always active. With noisy demonstrations use
            a few times the noise's effect on ``g``.
        rank_tol: an active row whose part orthogonal to the earlier rows (in time order) has
            squared norm below ``rank_tol`` times its own squared norm is redundant and dropped
            (its multiplier is reported 0).
        refine: one step of iterative refinement of the projection (recommended).
        projection: ``"banded"`` (banded Cholesky of ``J_c J_cᵀ``, linear in T) or
            ``"dense"`` (pivoted QR of the dense ``J_cᵀ``, ``O(N·a²)``, a reference for tests).
        excitation_tol: a parameter whose projected feature gradient is this small relative to
            its feature gradient (``‖PM_j‖/‖M_j‖`` over all demonstrations) is unidentifiable:
            the constraints explain its gradient. It is left out of the fit (θ_j = 0).
        identifiability_tol: eigenvalues of ``Q`` on the simplex's tangent space below this
            fraction of the largest mark directions the data cannot distinguish.
        component_tol: in such a direction (unit vector), parameters with a component of at
            least this fraction of the largest one are named unidentifiable.
        zero_features: a parameter whose feature gradient ``M_j`` is zero at every
            demonstration: ``"error"`` (default, :class:`LearningError`) or ``"report"``
            (left out of the fit and named unidentifiable).
        exclude: parameter names held at θ = 0 and not learned.
        ridge: ``ρ`` of ``min θᵀ(Q + ρI)θ`` (``"simplex"`` and the start of ``"sphere"``),
            relative to the mean diagonal of ``Q`` over the fitted parameters (``ρ =
            ridge·tr(Q)/p``). 0 (default) is the paper's problem. On demonstrations that no θ
            makes optimal (a human's or another generator's), ``θᵀQθ`` is nearly flat over the
            features they satisfy and the plain QP returns an arbitrary vertex of that flat
            set (often one feature); a small ridge (1e-4) picks its minimum-norm point instead,
            spreading the weight over those features, while features the demonstrations
            contradict (``Q_jj ≫ ρ``) still get little. It biases exact recoveries by
            ``O(ridge)``, so leave it 0 for optimal demonstrations.
        newton_max_iterations: projected Newton iterations per start (``"sphere"``).
        newton_tol: projected-gradient tolerance of projected Newton (``"sphere"``).
    """

    method: Method = "simplex"
    active_tol: float = 1e-4
    rank_tol: float = 1e-10
    refine: bool = True
    projection: Literal["banded", "dense"] = "banded"
    excitation_tol: float = 1e-6
    identifiability_tol: float = 1e-8
    component_tol: float = 0.3
    zero_features: Literal["error", "report"] = "error"
    exclude: tuple[str, ...] = ()
    ridge: float = 0.0
    newton_max_iterations: int = 200
    newton_tol: float = 1e-12

    def validate(self, problem: MotionProblem | None = None) -> None:
        """Check the values (and ``exclude`` against ``problem``).

        Raises:
            InvalidInputError: a bad value.
            UnknownParameterError: ``exclude`` names a parameter the problem does not have.
        """
        if self.method not in ("simplex", "sphere", "joint"):
            raise InvalidInputError(
                f"LearnOptions.method must be 'simplex', 'sphere' or 'joint', got {self.method!r}"
            )
        if self.projection not in ("banded", "dense"):
            raise InvalidInputError(
                f"LearnOptions.projection must be 'banded' or 'dense', got {self.projection!r}"
            )
        if self.zero_features not in ("error", "report"):
            raise InvalidInputError(
                "LearnOptions.zero_features must be 'error' or 'report', "
                f"got {self.zero_features!r}"
            )
        for name in ("active_tol", "rank_tol", "excitation_tol", "identifiability_tol", "ridge"):
            v = float(getattr(self, name))
            if not np.isfinite(v) or v < 0:
                raise InvalidInputError(f"LearnOptions.{name} must be finite and ≥ 0, got {v}")
        if not 0 < float(self.component_tol) <= 1:
            raise InvalidInputError("LearnOptions.component_tol must be in (0, 1]")
        if int(self.newton_max_iterations) < 1 or not float(self.newton_tol) > 0:
            raise InvalidInputError("LearnOptions: newton_max_iterations ≥ 1, newton_tol > 0")
        if isinstance(self.exclude, str):
            raise InvalidInputError("LearnOptions.exclude must be a sequence of names, not a str")
        if problem is not None:
            unknown = [e for e in self.exclude if e not in problem.parameters]
            if unknown:
                raise UnknownParameterError(
                    f"LearnOptions.exclude names unknown parameter(s) {unknown}; the problem's "
                    f"parameters are {list(problem.parameters)}"
                )
