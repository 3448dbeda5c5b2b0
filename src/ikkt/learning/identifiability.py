"""Which parameters the demonstrations determine (never print the others as learned).

Two reasons make a parameter unidentifiable:

* no excitation: its feature gradient is zero at every demonstration, or the active constraints
  explain it entirely (``‖PM_j‖/‖M_j‖ ≤ excitation_tol``, :func:`excitation_analysis`);
* near-zero curvature of the KKT loss on the simplex's tangent space, relative to the largest
  tangent curvature or absolute (relative to the largest diagonal of ``Q``): the data cannot
  tell the parameter apart from others (:func:`tangent_analysis`, :func:`flat_direction_reasons`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ..errors import LearningError
from .options import LearnOptions

Array = NDArray[np.float64]


#: the reason of a parameter whose cost features vanish at every demonstration
ZERO_FEATURES = "its cost features are zero at every demonstration"
#: the reason of a parameter the options hold at θ = 0
EXCLUDED = "excluded by LearnOptions.exclude (held at θ = 0)"


@dataclass
class IdentifiabilityReport:
    """Which parameters the demonstrations determine.

    Attributes:
        parameters: all parameter names (θ order).
        identifiable: per parameter: True when its (normalised) value is learned.
        reasons: per unidentifiable parameter, why.
        excitation: per parameter ``‖PM_j‖/‖M_j‖`` over all demonstrations (0: the active
            constraints explain its feature gradient; NaN: zero features or excluded).
        fitted: parameters the QP was solved over (the others are θ = 0).
        tangent_eigenvalues: ``(q−1,)`` ascending eigenvalues of ``Q`` restricted to the
            tangent space ``{v: Σv = 0}`` of the simplex over ``fitted``.
        tangent_relative: the same divided by the largest.
        directions: near-null tangent directions (eigenvalue ≤ ``identifiability_tol`` times
            the largest tangent eigenvalue or the largest diagonal entry of ``Q``), each as
            named unit-vector components.
    """

    parameters: tuple[str, ...]
    identifiable: dict[str, bool]
    reasons: dict[str, str]
    excitation: dict[str, float]
    fitted: tuple[str, ...]
    tangent_eigenvalues: Array
    tangent_relative: Array
    directions: list[dict[str, float]] = field(default_factory=list)

    @property
    def unidentifiable(self) -> list[str]:
        """Names of the parameters whose value the data do not determine."""
        return [p for p in self.parameters if not self.identifiable[p]]

    @property
    def zero_features(self) -> list[str]:
        """Parameters whose cost features are zero at every demonstration (e.g. held at zero
        by an equality constraint): any weight on them leaves every demonstration optimal."""
        return [p for p in self.parameters if self.reasons.get(p) == ZERO_FEATURES]

    @property
    def inert(self) -> list[str]:
        """Parameters left out of the fit because no weight on them changes whether a
        demonstration is optimal: zero features, or a feature gradient the active constraints
        explain entirely (a cost on the final hand position an equality fixes). Not the
        excluded ones (held at 0 by the options), nor the trade-offs of near-null directions
        (fitted; only a combination of them is determined). These are the parameters
        :meth:`ikkt.LearnResult.planning_theta` fills."""
        return [
            p
            for p in self.parameters
            if p not in self.fitted and self.reasons.get(p, EXCLUDED) != EXCLUDED
        ]

    @property
    def condition(self) -> float:
        """Largest over smallest tangent eigenvalue (inf when singular, 1 with one parameter)."""
        ev = self.tangent_eigenvalues
        if ev.size == 0:
            return 1.0
        return float(ev[-1] / ev[0]) if ev[0] > 0 else float("inf")

    def summary(self) -> str:
        lines = [f"tangent-space condition number {self.condition:.3g}"]
        for name in self.parameters:
            state = "identifiable" if self.identifiable[name] else "NOT identifiable"
            extra = f": {self.reasons[name]}" if name in self.reasons else ""
            lines.append(f"  {name}: {state} (excitation {self.excitation[name]:.2e}){extra}")
        return "\n".join(lines)


def tangent_analysis(
    Rf: Array, names: Sequence[str], opt: LearnOptions
) -> tuple[Array, Array, list[dict[str, float]]]:
    """Eigenvalues of ``Q = RᵀR`` on ``{v: Σv = 0}`` and its near-null directions.

    A direction is flat when its eigenvalue is at most ``identifiability_tol`` times the
    largest tangent eigenvalue (relative) **or** times the largest diagonal entry of ``Q``
    (absolute: the curvature a single parameter has). The absolute test is what finds two
    parameters on the same feature when only those two are fitted: the tangent space is then
    one-dimensional and the relative test compares the eigenvalue with itself.
    """
    q = Rf.shape[1]
    if q < 2:
        return np.zeros(0), np.zeros(0), []
    diag_q = float(np.max(np.sum(Rf * Rf, axis=0), initial=0.0))
    B = sla.null_space(np.ones((1, q)))  # (q, q-1) orthonormal
    _, sv, vt = np.linalg.svd(Rf @ B, full_matrices=True)
    s_pad = np.zeros(q - 1)
    s_pad[: sv.size] = sv
    ev = (s_pad**2)[::-1]  # ascending
    vecs = vt[::-1]
    top = float(ev[-1])
    rel = ev / top if top > 0 else np.ones_like(ev)
    directions = []
    for k in range(q - 1):
        flat_abs = ev[k] <= opt.identifiability_tol * diag_q
        if rel[k] <= opt.identifiability_tol or flat_abs:
            v = B @ vecs[k]
            v = v / np.max(np.abs(v))
            directions.append({names[i]: float(v[i]) for i in range(q) if abs(v[i]) > 1e-3})
    return ev, rel, directions


def excitation_analysis(
    names: Sequence[str], Q: Array, gram: Array, opt: LearnOptions
) -> tuple[dict[str, str], dict[str, float]]:
    """Parameters left out of the fit (with the reason) and ``‖PM_j‖/‖M_j‖`` per parameter.

    Args:
        names: parameter names (θ order).
        Q: ``(p, p)`` ``Σ_d Q_d``.
        gram: ``(p, p)`` ``Σ_d 4 M_dᵀM_d``.
        opt: the settings (``excitation_tol``, ``zero_features``, ``exclude``).

    Raises:
        LearningError: all features are zero, or (``zero_features="error"``) some are.
    """
    p = len(names)
    diag_g = np.diag(gram).copy()
    diag_q = np.clip(np.diag(Q), 0.0, None)
    largest = float(np.sqrt(diag_g.max())) if diag_g.size else 0.0
    if not largest > 0:
        raise LearningError(
            "all cost features (or their Jacobians) are zero at every demonstration: the "
            "demonstrations carry no information about θ"
        )
    zero = [names[j] for j in range(p) if not np.sqrt(diag_g[j]) > 1e-12 * largest]
    if zero and opt.zero_features == "error":
        raise LearningError(
            f"parameter(s) {zero} have zero cost features (or zero feature Jacobians) at every "
            "demonstration, so the demonstrations say nothing about their weights; remove "
            "those terms, list them in LearnOptions.exclude, or set zero_features='report'"
        )
    reasons: dict[str, str] = {}
    excitation: dict[str, float] = {}
    for j, name in enumerate(names):
        if name in opt.exclude:
            excitation[name] = float("nan")
            reasons[name] = EXCLUDED
        elif name in zero:
            excitation[name] = float("nan")
            reasons[name] = ZERO_FEATURES
        else:
            rho = float(np.sqrt(diag_q[j] / diag_g[j]))
            excitation[name] = rho
            if rho <= opt.excitation_tol:
                reasons[name] = (
                    f"the active constraints explain its feature gradient at every "
                    f"demonstration (‖PM‖/‖M‖ = {rho:.1e} ≤ {opt.excitation_tol:.0e})"
                )
    return reasons, excitation


def flat_direction_reasons(
    directions: Sequence[dict[str, float]], reasons: dict[str, str], opt: LearnOptions
) -> None:
    """Name the parameters of near-null tangent directions unidentifiable (in ``reasons``)."""
    for direc in directions:
        for name, comp in direc.items():
            big = max(abs(v) for v in direc.values())
            if abs(comp) >= opt.component_tol * big and name not in reasons:
                others = [k for k, v in direc.items() if k != name and abs(v) >= 0.3 * big]
                reasons[name] = (
                    "the data cannot tell it apart from "
                    + (", ".join(others) if others else "the other parameters")
                    + " (near-zero curvature of the KKT loss on the simplex)"
                )


def identifiability_report(
    names: Sequence[str],
    Rf: Array,
    fitted: Sequence[str],
    reasons: dict[str, str],
    excitation: dict[str, float],
    opt: LearnOptions,
) -> IdentifiabilityReport:
    """The report: excitation reasons plus the near-null directions of ``Q`` on the tangent space.

    Args:
        names: all parameter names (θ order).
        Rf: ``(r, q)`` with ``RfᵀRf = Q`` over the ``fitted`` parameters.
        fitted: the parameters the QP was solved over.
        reasons: why the others were left out (extended in place by the flat directions).
        excitation: ``‖PM_j‖/‖M_j‖`` per parameter.
        opt: the settings.
    """
    tangent_ev, tangent_rel, directions = tangent_analysis(Rf, list(fitted), opt)
    flat_direction_reasons(directions, reasons, opt)
    return IdentifiabilityReport(
        parameters=tuple(names),
        identifiable={n: n not in reasons for n in names},
        reasons=reasons,
        excitation=excitation,
        fitted=tuple(fitted),
        tangent_eigenvalues=tangent_ev,
        tangent_relative=tangent_rel,
        directions=directions,
    )
