"""What the robust fit's iterations (:mod:`ikkt.learning.robust.fit`) share: the fixed
inputs of a fit (:class:`FitSetup`) and the point it has reached (:class:`FitState`).

Both are frozen: a step of the fit returns a new :class:`FitState` (and the reweighting a new
:class:`FitSetup`, with the residual's noise level) via :func:`dataclasses.replace`, so a
state handed to a function is never changed behind the caller's back.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ...problem import MotionProblem
from .demo import DemoData, DemoReduction, DemoSolution, Linearisation, StepSettings
from .noise import NoiseEstimate
from .options import RobustOptions

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FitSetup:
    """The inputs of a robust fit, fixed over its iterations.

    Attributes:
        problem: the (first) motion problem: its parameters ``(p,)`` and joint count ``n``;
            each demonstration's own problem is ``data[i].problem``.
        data: the whitened demonstrations, one :class:`DemoData` each (recording ``(T, n)``
            [rad], its problem).
        noise: the noise model the misfit is whitened with (σ ``(n,)`` [rad]).
        opt: the learner's settings.
        settings: the Newton step settings of every demonstration.
        fit: ``(p,)`` mask of the fitted parameters (the others stay at θ = 0).
    """

    problem: MotionProblem
    data: Sequence[DemoData]
    noise: NoiseEstimate
    opt: RobustOptions
    settings: StepSettings
    fit: NDArray[np.bool_]


@dataclass(frozen=True)
class FitState:
    """Where a robust fit is: θ, per demonstration its KKT point and reductions, and how it
    got there.

    Attributes:
        theta: ``(p,)`` θ on the simplex (``Σθ = 1``, ``θ ≥ 0``, 0 outside ``FitSetup.fit``).
        lins: per demonstration the linearisation of the KKT conditions at its current
            trajectory ``x`` ``(T, n)`` [rad].
        reds: per demonstration the ``p``-sized reductions at θ (misfit, Gauss–Newton
            factor, Fisher information).
        sols: per demonstration the Newton correction ``dx`` ``(T, n)`` [rad] and multipliers
            (``x̃ = lin.x + sol.dx``).
        iterations: Levenberg–Marquardt iterations taken (over all refits).
        converged: whether the last Levenberg–Marquardt run converged.
        history: one record per accepted step (iteration, misfit, gain, ratio, μ, max |Δθ|).
        exact: the demonstrations are exact (θ is plain inverse KKT's, no iterations).
        from_forward: the fit started from the forward solver's motions (every start from
            the recordings failed; :attr:`RobustResult.from_forward`).
    """

    theta: Array
    lins: list[Linearisation]
    reds: list[DemoReduction]
    sols: list[DemoSolution]
    iterations: int = 0
    converged: bool = True
    history: list[dict[str, float]] = field(default_factory=list)
    exact: bool = False
    from_forward: bool = False

    def continued_by(self, refit: FitState) -> FitState:
        """``refit`` (a fit started from this state: a refit at another noise level, timing
        or sample set) with this state's iterations and history before its own, not exact,
        and started from the forward motions when this state was."""
        return replace(
            refit,
            iterations=self.iterations + refit.iterations,
            history=self.history + refit.history,
            exact=False,
            from_forward=self.from_forward,
        )
