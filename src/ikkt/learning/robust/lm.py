"""Levenberg–Marquardt over the simplex on the ``p``-sized reductions of the demonstrations
(the step of the robust fit and of its one-step start's fallback)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _adapter as ad
from .demo import DemoReduction
from .kkt import r_factor

Array = NDArray[np.float64]


def stacked_r(reds: Sequence[DemoReduction], idx: NDArray[np.intp]) -> Array:
    """The ``R`` factor of the demonstrations' stacked reductions over the columns ``idx``."""
    return r_factor(np.vstack([r.R[:, idx] for r in reds]))


@dataclass(frozen=True)
class LMStep:
    """Outcome of :func:`lm_step`: ``status`` ``"accepted"`` (``theta``, ``trial``, ``f``: the
    new point; ``ratio`` its gain ratio, ``mu_tried`` the damping it was found with),
    ``"converged"`` (the model predicts a decrease ≤ the tolerance) or ``"failed"`` (no
    decrease up to damping 1e12); ``mu``, ``nu``: the damping state for the next step."""

    status: str
    theta: Array
    trial: Any
    f: float
    ratio: float
    mu_tried: float
    mu: float
    nu: float


def lm_step(
    reds: Sequence[DemoReduction],
    idx: NDArray[np.intp],
    theta: Array,
    f0: float,
    mu: float,
    nu: float,
    tol: float,
    evaluate: Callable[[Array, float], tuple[float, Any]],
) -> LMStep:
    """One Levenberg–Marquardt step over the simplex on the Gauss–Newton model
    ``Σ_d ‖ρ_d + R_d(θ' − θ)‖²`` of the reductions, with Nielsen's damping update;
    ``evaluate(θ', predicted decrease)`` gives the true misfit and what the caller keeps of
    the trial."""
    R = stacked_r(reds, idx)
    d = np.clip(np.sum([r.gn_diag for r in reds], axis=0)[idx], 0.0, None)
    rejected = None
    while mu <= 1e12:
        th = np.zeros_like(theta)
        th[idx] = lm_simplex(R, d, mu, theta[idx])
        predicted = f0 - float(np.sum((R @ th[idx]) ** 2))
        if predicted <= tol:
            return LMStep("converged", theta, None, f0, 0.0, mu, mu, nu)
        if rejected is not None and _same_step(th, rejected, theta):
            mu, nu = mu * nu, 2.0 * nu  # the damping is still too small to change the step
            continue
        f, trial = evaluate(th, predicted)
        if f < f0:
            ratio = (f0 - f) / predicted
            new_mu = mu * max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
            return LMStep("accepted", th, trial, f, ratio, mu, new_mu, 2.0)
        mu, nu, rejected = mu * nu, 2.0 * nu, th
    return LMStep("failed", theta, None, f0, 0.0, mu, mu, nu)


#: a trial θ closer than this fraction of the rejected step to the rejected θ is the same step
SAME_STEP = 1e-3


def _same_step(th: Array, rejected: Array, theta: Array) -> bool:
    """Whether ``th`` repeats the rejected trial ``rejected`` from ``theta`` (to
    :data:`SAME_STEP` of its length): far below the damping's scale, raising ``μ`` leaves the
    step unchanged, and a step that was rejected is rejected again without evaluating it."""
    length = float(np.max(np.abs(rejected - theta)))
    return float(np.max(np.abs(th - rejected))) <= SAME_STEP * length


def lm_simplex(R: Array, d: Array, mu: float, theta: Array) -> Array:
    """``argmin ‖Rθ'‖² + μ Σ_j d_j(θ'_j − θ_j)²`` over the simplex (homogeneous form)."""
    q = theta.size
    if q == 1:
        return np.ones(1)
    damp = np.sqrt(mu * np.maximum(d, 1e-300))[:, None] * (np.eye(q) - np.outer(theta, np.ones(q)))
    th = ad.simplex_least_squares(np.vstack([R, damp]))
    th = np.maximum(th, 0.0)
    return th / th.sum()
