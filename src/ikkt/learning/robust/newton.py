"""Newton on the KKT conditions of one demonstration: from a previous point (the recording, or
a nearby θ's solution) to ``x*(θ)``, linearising and taking :func:`~.demo.qp_step` steps, the
last one reduced (:func:`demo_reduction`, the map of robust learning's map-reduce)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...errors import LearningError
from ...problem import MotionProblem
from ...solve import optimize
from . import _adapter as ad
from .demo import (
    DemoData,
    DemoReduction,
    DemoSolution,
    Linearisation,
    StepSettings,
    linearise,
    qp_step,
    reduction,
)
from .problems import with_prefix
from .terms import merit_parts

Array = NDArray[np.float64]


def merit(theta: Array, costs: Array, violation: float, nu: float) -> float:
    """The ℓ1 merit ``f(x̃) + ν (Σ|h| + Σ max(g, 0))`` of the forward problem at ``x̃`` from
    its cost per parameter and its ``Σ|h| + Σ max(g, 0)``."""
    return float(theta @ costs) + nu * violation


# ------------------------------------------------------------------------------ the per-demo map
class UndeterminedMotion(LearningError):
    """Newton converged where the Lagrangian Hessian is singular on the constraints' null
    space: ``x*(θ)`` is not a strict minimum, so θ does not determine the motion along some
    direction (a joint that no cost with ``θ_j > 0`` acts on, e.g. with zero transition
    weight). The recording then fits itself along that direction, exactly: the likelihood
    rewards such a θ for explaining the noise away, so it is not a candidate (a trial θ of
    Levenberg–Marquardt is rejected, a start fails and the next one is tried)."""

    def __init__(self, demo: str, shift: float) -> None:
        super().__init__(
            f"demonstration {demo!r}: at this θ the optimal motion is not determined (the "
            f"Lagrangian Hessian needs a shift {shift:.1e} to be positive definite on the "
            "constraints' null space: some direction of the motion has no cost, e.g. zero "
            "transition weight)"
        )
        self.demo, self.shift = demo, shift

    def __reduce__(self) -> tuple[type, tuple[str, float]]:
        return UndeterminedMotion, (self.demo, self.shift)


@dataclass
class DemoState:
    """What a demonstration's worker keeps between calls.

    Attributes:
        lin: the last linearisation.
        sol: the last step at it.
        contraction: the largest quadratic constant ``C = step_k / step_{k−1}²`` seen in this
            demonstration's Newton steps (0 until two steps were seen): the next step after a
            step ``s`` is predicted below ``C·s²``.
    """

    lin: Linearisation
    sol: DemoSolution
    contraction: float = 0.0


def _line_search(
    problem: MotionProblem,
    demo: DemoData,
    lin: Linearisation,
    sol: DemoSolution,
    theta: Array,
    settings: StepSettings,
) -> tuple[Linearisation, float]:
    """The next linearisation along the step: full step if it lowers the ℓ1 merit (``ν`` =
    twice the largest multiplier), else halved up to 8 times (far from ``x*``, e.g. from a
    very noisy ``x̂``); steps longer than ``settings.max_step`` [rad] are shortened first.
    Trial points are evaluated without Jacobians; only the accepted one is linearised."""
    nu = 2.0 * max(float(np.max(np.abs(sol.lam), initial=0.0)), 1e-12)
    m0 = merit(theta, lin.param_costs, lin.violation_l1, nu)
    big = float(np.max(np.abs(sol.dx), initial=0.0))
    alpha = min(1.0, settings.max_step / big) if big > 0 else 1.0
    for k in range(8):
        x = lin.x + alpha * sol.dx
        ev = ad.evaluate(problem, x, demo.env, demo.prefix, jacobians=False)
        if merit(theta, *merit_parts(problem, ev), nu) <= m0 or alpha < 1e-2 or k == 7:
            break
        alpha *= 0.5
    return linearise(problem, demo, x, (lin, sol), settings, trial=ev), alpha


def demo_reduction(
    problem: MotionProblem,
    demo: DemoData,
    theta: Array,
    state: DemoState,
    settings: StepSettings,
    x_tol: float,
    max_newton: int = 8,
    fisher: bool = False,
    globalise: bool = False,
) -> tuple[DemoReduction, DemoState]:
    """The ``p``-sized reduction at ``x̃ = x*(θ)``: Newton on the KKT conditions from the
    state's point until the step is below ``x_tol`` [rad] (pure function; the demonstrations
    are independent given θ, so this is the map of a map-reduce).

    Args:
        problem: the problem.
        demo: the demonstration.
        theta: ``(p,)`` parameters.
        state: the previous state (a nearby θ's solution, or the start at ``x̂``).
        settings: numerical settings.
        x_tol: Newton tolerance on ``‖dx‖∞`` [rad].
        max_newton: Newton steps at most.
        fisher: also compute the Fisher block.
        globalise: line search on the ℓ1 merit for steps longer than 3 noise levels (the
            first solve from ``x̂`` may be far from ``x*``; near ``x*`` full steps converge
            quadratically and the merit could reject them, the Maratos effect).

    Raises:
        LearningError: singular KKT system, no minimum nearby, or no convergence.
    """
    lin, C = state.lin, state.contraction

    def converged() -> bool:  # x̃ + dx is off by about C·step² (quadratic, safety factor 10)
        return step.size <= x_tol or (C > 0 and 10.0 * C * step.size**2 <= x_tol)

    def done() -> tuple[DemoReduction, DemoState]:  # only the last step is reduced
        if step.kkt.shift > 0.0:
            raise UndeterminedMotion(demo.name, step.kkt.shift)
        red, sol = reduction(lin, demo, theta, step, fisher)
        return red, DemoState(lin, sol, C)

    step = qp_step(lin, demo, theta, problem.n, state.sol, settings)
    for _ in range(max_newton):
        if converged():
            return done()
        prev, sol = step.size, step.sol
        if globalise and step.size > 3.0 * float(np.max(1.0 / np.diag(demo.whiten))):
            lin, alpha = _line_search(problem, demo, lin, sol, theta, settings)
        else:
            lin, alpha = linearise(problem, demo, lin.x + sol.dx, (lin, sol), settings), 1.0
        step = qp_step(lin, demo, theta, problem.n, None, settings)
        if alpha == 1.0 and step.size < prev:
            C = max(C, step.size / prev**2)
    if converged():
        return done()
    raise LearningError(
        f"demonstration {demo.name!r}: Newton on the KKT conditions did not converge in "
        f"{max_newton} steps (last step {step.size:.1e} rad)"
    )


def forward_motion(demo: DemoData, theta: Array) -> Array:
    """``(T, n)`` the forward solver's optimal motion for ``θ`` from the recording ``x̂`` (its
    warm start), in the demonstration's scene and prefix.

    Raises:
        LearningError: the solver did not converge (its reason).
    """
    pb = with_prefix(demo.problem, demo.prefix)
    sol = optimize(pb, theta, y=demo.env, init=demo.x)
    if not sol.converged:
        raise LearningError(
            f"demonstration {demo.name!r}: the forward solver from the recording did not "
            f"converge ({sol.reason})"
        )
    return sol.x


def forward_state(demo: DemoData, x: Array, theta: Array, settings: StepSettings) -> DemoState:
    """The Newton state at ``x``, :func:`forward_motion` at ``θ`` (when Newton on the KKT
    conditions from ``x̂`` does not converge: far from ``x*``, e.g. demonstrations of a richer
    cost than the problem's)."""
    lin = linearise(demo.problem, demo, x, None, settings)
    return DemoState(lin, qp_step(lin, demo, theta, demo.problem.n, None, settings).sol)
