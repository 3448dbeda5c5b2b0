"""Per-demonstration work of robust learning: linearise, then reduce for any θ.

For one demonstration ``x̂`` (``N = T·n`` values), :func:`linearise` evaluates the problem at
the corrected trajectory ``x̃`` and keeps what the KKT conditions need there: ``M`` (``∇f =
2Mθ``), the working constraint rows ``J_c`` and values ``c``, and the Lagrangian Hessian split
by parameter, ``H(θ) = Σ_j θ_j H_j + H_λ`` (``H_j``: Gauss–Newton part and curvature of the cost
rows of parameter ``j``; ``H_λ``: curvature of the working constraints with the last
multipliers). :func:`reduce_at` then gives, for any θ, the Newton step of the KKT conditions::

    [H(θ) J_cᵀ; J_c 0] [dx; λ] = [−2Mθ; −c]

(one banded factorisation), so ``x̃ + dx`` is the first-order prediction of ``x*(θ)``, and its
derivative ``∂dx/∂θ_j = first block of K⁻¹[−2M_j − H_j dx; 0]``. It returns ``p``-sized
reductions only: the ``R`` factor of the whitened Gauss–Newton system of the misfit
``‖x̃ + dx(θ) − x̂‖²_{Σ⁻¹}`` on the simplex, the Fisher block ``∂dxᵀΣ⁻¹∂dx`` and scalars. At a
KKT point (``dx = 0``) ``∂dx/∂θ`` is exactly the sensitivity ``∂x*/∂θ``. Both functions are
pure; given θ the demonstrations are independent (map them over processes or machines).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from ...problem import MotionProblem
from . import _adapter as ad
from .kkt import (
    RowBlocks,
    SaddleFactor,
    banded_stack_matvec,
    r_factor,
    row_hessians,
)
from .samples import RecordedSamples
from .terms import (
    constraint_hessians,
    constraint_table,
    l1_violation,
    parameter_costs_of,
    parameter_hessians,
    row_blocks,
)
from .timing import TimedSamples

log = logging.getLogger(__name__)
Array = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class DemoData:
    """One demonstration, checked against the problem, with its noise model.

    Attributes:
        name: label.
        x: ``(T, n)`` recorded configurations ``x̂``.
        prefix: ``(k, n)`` fixed configurations before ``x_1``.
        env: validated environment values.
        whiten: ``(n, n)`` ``L⁻¹`` with ``LLᵀ = Σ`` (noise covariance of one configuration).
        problem: this demonstration's problem (the per-demonstration functions take it).
        samples: the recording's own samples when it was interpolated from a sparser
            recording (the misfit is measured there: the likelihood of independent noise at
            the samples), or at their recorder times with the motion's timing fitted
            (:mod:`.timing`), else ``None``.
    """

    name: str
    x: Array
    prefix: Array
    env: Mapping[str, Array]
    whiten: Array
    problem: MotionProblem
    samples: RecordedSamples | TimedSamples | None = None

    def residual(self, x: Array) -> Array:
        """``x − x̂`` where the noise is independent: ``(T, n)``, or ``(m, n)`` at the
        recording's ``m`` samples after ``x₀`` (:attr:`samples`)."""
        return x - self.x if self.samples is None else self.samples.residual(x, self.prefix)

    def whitened(self, x: Array) -> Array:
        """:meth:`residual` in units of the noise: ``(x − x̂) L⁻ᵀ`` rows."""
        out: Array = self.residual(x) @ self.whiten.T
        return out

    def project(self, whitened: Array, x: Array) -> Array:
        """Rows ``(m·n, c)`` of whitened residuals at the samples less their part along the
        fitted timing's directions at ``x`` (:meth:`TimedSamples.project`)."""
        s = self.samples
        return whitened if s is None else s.project(whitened, x, self.prefix, self.whiten)

    def at_samples(self, d: Array) -> Array:
        """A ``(T, n, p)`` derivative of the trajectory where the residual is: ``(m, n, p)``
        at the recorded samples (:attr:`samples`), else itself."""
        return d if self.samples is None else self.samples.apply(d)

    @property
    def timing_parameters(self) -> int:
        """The fitted timing parameters of this demonstration (the onset, and the duration
        when fitted, of :class:`TimedSamples`; else 0)."""
        return 0 if self.samples is None else self.samples.timing_parameters

    @property
    def compared(self) -> int:
        """The values the misfit compares (its expected size at the noise level)."""
        return self.x.size if self.samples is None else self.samples.compared


@dataclass(frozen=True)
class StepSettings:
    """Numerical settings (see :class:`ikkt.learning.robust.RobustOptions`)."""

    curvature: bool = True
    fd_step: float = 1e-6
    active_sigmas: float = 0.0
    candidate_sigmas: float = 10.0
    candidate_margin: float = 1e-6
    feasibility_tol: float = 1e-9
    multiplier_tol: float = 1e-12
    rank_tol: float = 1e-10
    max_active_set: int = 20
    max_multiplier_passes: int = 4
    curvature_refresh: int = 1
    refresh_distance: float = 1e-2
    max_step: float = 0.1


@dataclass
class Linearisation:
    """The KKT data of one demonstration at one point ``x̃`` (independent of θ).

    Attributes:
        x: ``(T, n)`` the point ``x̃``.
        M: ``(N, p)``.
        Hj: ``(p, b+1, N)`` per-parameter Hessians (lower banded).
        con_hess: ``(flat, values, positions)``: the nonzero lower-band entries of the
            candidate rows' Hessians ``∇²g_i`` (flat indices into extended banded storage,
            values, candidate position), so that ``H_λ = Σ_i λ_i ∇²g_i`` is one bincount.
        lam0: ``(a,)`` multipliers to start from (the previous step's, 0 at the start).
        cand: ``(a,)`` indices (into all constraint rows, time order) of the candidate rows:
            every equality and the inequalities near activity.
        jc: ``(a, N)`` sparse candidate rows; c: ``(a,)`` their values.
        inequality: ``(a,)`` True for inequality candidates.
        guess: ``(a,)`` the active set to start the step's active-set loop from.
        rows: ``(term, step, row)`` of the candidate rows.
        violation: largest constraint violation at ``x̃`` over all rows.
        curvature: frozen row Hessians (see :func:`ikkt.learning.robust.kkt.row_hessians`).
        evaluations: problem evaluations spent on this demonstration so far.
        prefix_cols: number of prefix columns of the extended variable vector.
        linear_hessian: the affine cost terms' part of ``Hj`` (constant, carried over).
        verified: candidates known to be independent (the previous active set), or None.
        count: this is the ``count``-th linearisation of the demonstration.
        separable: the row Hessians are block diagonal in time (cheaper refreshes).
        cost_values: per cost term its parameter columns and values (for
            :attr:`param_costs`).
        violation_l1: ``Σ|h| + Σ max(g, 0)`` at ``x̃``.
        x_curv: where the row Hessians were computed.
    """

    x: Array
    M: Array
    Hj: Array
    con_hess: tuple[IntArray, Array, IntArray]
    lam0: Array
    cand: IntArray
    jc: RowBlocks
    c: Array
    inequality: BoolArray
    guess: BoolArray
    rows: tuple[IntArray, IntArray, IntArray]
    violation: float
    curvature: dict[int, Array] | None
    evaluations: int
    prefix_cols: int = 0
    linear_hessian: Array | None = None
    verified: BoolArray | None = None
    count: int = 1
    separable: bool = False
    cost_values: tuple[tuple[list[tuple[int, Array]], Array], ...] = ()
    violation_l1: float = 0.0
    x_curv: Array | None = None

    @cached_property
    def param_costs(self) -> Array:
        """``(p,)`` cost per parameter at ``x̃`` (``f = θ·param_costs``), from the cost terms'
        values when first asked for (only the line search's merit needs it)."""
        return parameter_costs_of(self.M.shape[1], list(self.cost_values))

    @cached_property
    def Hj_columns(self) -> Array:
        """``Hj`` stored by column, ``(p, N, b+1)`` (made once, for the sensitivities'
        ``H_j dx`` by BLAS, :func:`~ikkt.learning.robust.kkt.banded_stack_matvec`)."""
        return np.ascontiguousarray(self.Hj.transpose(0, 2, 1))


@dataclass
class DemoReduction:
    """The ``p``-sized outcome of :func:`reduce_at` at one θ.

    Attributes:
        R: ``(p, p)``: ``‖R θ'‖² = ‖ρ + J(θ' − θ)‖²`` for ``Σθ' = 1`` (Gauss–Newton model of
            the whitened misfit ``ρ = Σ^{-1/2}(x̃ + dx(θ) − x̂)``, ``J = Σ^{-1/2}∂dx/∂θ``).
        fisher: ``(p, p)`` ``DᵀΣ⁻¹D`` with ``D = ∂x*/∂θ`` (the first block of
            ``K⁻¹[−2M; 0]``; equals ``∂dx/∂θ`` at a KKT point).
        gn_diag: ``(p,)`` ``diag(JᵀJ)`` (Levenberg–Marquardt scaling).
        misfit: ``‖ρ‖²``.
        step: ``‖dx‖∞`` [rad].
        n_active: active rows of the step.
    """

    R: Array
    fisher: Array
    gn_diag: Array
    misfit: float
    step: float
    n_active: int


@dataclass
class DemoSolution:
    """The SQP step at one θ (kept by the worker, not reduced).

    Attributes:
        dx: ``(T, n)`` step.
        lam: ``(a,)`` multipliers of the candidate rows (0 when inactive; inequalities ≥ 0).
        active: ``(a,)`` the step's active set over the candidates.
        active_rows: indices (into all constraint rows) of the active rows.
        theta: ``(p,)`` the θ of this step.
        dlam: ``(a, p)`` ``∂λ/∂θ`` (to predict the multipliers at a nearby θ).
    """

    dx: Array
    lam: Array
    active: BoolArray
    active_rows: IntArray
    theta: Array | None = None
    dlam: Array | None = None


# ------------------------------------------------------------------------------ linearise
def linearise(
    problem: MotionProblem,
    demo: DemoData,
    x: Array,
    previous: tuple[Linearisation, DemoSolution] | None,
    settings: StepSettings,
    trial: ad.Evaluation | None = None,
) -> Linearisation:
    """Evaluate at ``x`` and build the θ-independent KKT data (pure function).

    Args:
        problem: the problem.
        demo: the demonstration.
        x: ``(T, n)`` the new point ``x̃`` (``demo.x`` at the start).
        previous: the previous linearisation and its last step (active set, multipliers and
            row Hessians are carried over), or None at the start.
        settings: numerical settings.
        trial: a values-only evaluation at ``x`` already made (a line-search trial): only
            its Jacobians are added.
    """
    ev = trial.complete() if trial is not None else ad.evaluate(problem, x, demo.env, demo.prefix)
    blocks = ad.term_blocks(problem, ev)
    rows = constraint_table(problem, blocks, demo)
    values = rows.values
    noise = rows.noise
    lam_all = np.zeros(values.size)
    act = np.zeros(values.size, dtype=bool)
    verified = None
    if previous is None:
        act |= rows.inequality & (values >= -settings.active_sigmas * noise)
    else:
        lin0, sol0 = previous
        lam_all[lin0.cand] = sol0.lam
        act[sol0.active_rows] = True
        verified = act.copy()
    act |= ~rows.inequality
    act |= rows.inequality & (values > settings.feasibility_tol)
    near = values >= -(settings.candidate_sigmas * noise + settings.candidate_margin)
    cand = np.flatnonzero(~rows.inequality | act | near)
    count = 1 if previous is None else previous[0].count + 1
    curv, sep, x_curv, evals = _row_curvature(
        problem, demo, x, previous, count, settings, blocks, ev
    )
    linear_h = None if previous is None else previous[0].linear_hessian
    if linear_h is None:
        linear_h = np.ascontiguousarray(parameter_hessians(problem, blocks, {}, only_linear=True))
    term, step, row = rows.term[cand], rows.step[cand], rows.row[cand]
    viol = l1_violation(values, rows.inequality)
    return Linearisation(
        x=x,
        M=ad.gradient_matrix(problem, ev),
        Hj=linear_h + parameter_hessians(problem, blocks, curv or {}, only_linear=False),
        con_hess=constraint_hessians(problem, blocks, curv or {}, term, step, row),
        lam0=lam_all[cand],
        cand=cand,
        jc=row_blocks(problem, blocks, term, step, row),
        c=values[cand],
        inequality=rows.inequality[cand],
        guess=act[cand],
        verified=None if verified is None else verified[cand],
        rows=(term, step, row),
        violation=float(np.max(viol, initial=0.0)),
        curvature=curv,
        evaluations=evals,
        prefix_cols=problem.prefix_len * problem.n,
        linear_hessian=linear_h,
        count=count,
        separable=sep,
        cost_values=tuple((b.columns, b.value) for b in blocks if b.kind == "cost"),
        violation_l1=float(np.sum(viol)),
        x_curv=x_curv,
    )


def _row_curvature(
    problem: MotionProblem,
    demo: DemoData,
    x: Array,
    previous: tuple[Linearisation, DemoSolution] | None,
    count: int,
    settings: StepSettings,
    blocks: list[ad.TermBlocks],
    ev: ad.Evaluation,
) -> tuple[dict[int, Array] | None, bool, Array | None, int]:
    """The row Hessians at ``x``, the ``count``-th linearisation (recomputed at the first
    ``1 + curvature_refresh`` linearisations and when ``x`` moved by more than
    ``refresh_distance`` from where they were taken, else the previous ones), the
    time-separability flag, where they were taken and the evaluation count."""
    evals = 1 if previous is None else previous[0].evaluations + 1
    curv = None if previous is None else previous[0].curvature
    sep = ad.separable_in_time(problem) if previous is None else previous[0].separable
    x_curv = x if previous is None else previous[0].x_curv
    stale = x_curv is not None and float(np.max(np.abs(x - x_curv))) > settings.refresh_distance
    if settings.curvature and (curv is None or count <= 1 + settings.curvature_refresh or stale):
        curv, sep, spent = row_hessians(
            problem, x, demo.env, demo.prefix, settings.fd_step, blocks, sep, ev.context
        )
        evals += spent
        x_curv = x
    return curv, sep, x_curv, evals


# ------------------------------------------------------------------------------ reduce
def reduce_at(
    lin: Linearisation,
    demo: DemoData,
    theta: Array,
    n: int,
    warm: DemoSolution | None = None,
    settings: StepSettings | None = None,
    fisher: bool = False,
    frozen: bool = False,
) -> tuple[DemoReduction, DemoSolution]:
    """The SQP step at θ and the ``p``-sized Gauss–Newton reduction of the misfit (pure).

    The step solves the QP ``min ½dxᵀH dx + (2Mθ)ᵀdx`` s.t. ``c_E + J_E dx = 0``,
    ``c_I + J_I dx ≤ 0`` over the candidate rows by a primal–dual active-set loop (drop rows
    with ``λ < 0``, add violated rows; one banded factorisation each).

    Args:
        lin: the linearisation.
        demo: the demonstration (``x̂`` and the whitening).
        theta: ``(p,)`` parameters.
        n: configuration size.
        warm: a previous step at this linearisation (active set and multipliers to start
            from; default ``lin.guess`` and ``lin.lam0``).
        settings: numerical settings.
        fisher: also compute the Fisher block (``p`` more right-hand sides).
        frozen: the reduction of the step with the KKT matrix held at this θ (and the
            active set fixed): ``dx`` is then affine in θ, ``dx(θ') = dx + K⁻¹[−2M(θ' − θ); 0]``,
            and ``R`` describes the misfit exactly, not to first order (it drops the
            ``−H_j dx`` term of the exact derivative). The one-step start iterates it.

    Raises:
        LearningError: the KKT matrix is singular.
    """
    st = settings or StepSettings()
    return reduction(lin, demo, theta, qp_step(lin, demo, theta, n, warm, st), fisher, frozen)


@dataclass
class QPStep:
    """The SQP step at one θ before its reduction (:func:`qp_step`): the KKT factor of its
    working set, the step and multipliers, and ``size = ‖dx‖∞`` [rad]."""

    kkt: SaddleFactor
    sol: DemoSolution
    size: float


def qp_step(
    lin: Linearisation,
    demo: DemoData,
    theta: Array,
    n: int,
    warm: DemoSolution | None,
    st: StepSettings,
) -> QPStep:
    """The step of :func:`reduce_at` without its reduction (a Newton step that is not the
    last needs only ``dx`` and ``λ``)."""
    T = demo.x.shape[0]
    N = T * n
    b1 = lin.Hj.shape[1]
    Htheta = (theta @ lin.Hj.reshape(theta.size, -1)).reshape(b1, N)
    act, lam, verified, informed = _warm_start(lin, warm, theta)
    for _ in range(st.max_multiplier_passes):
        lam_prev = lam
        H = Htheta + _constraint_curvature(lin, lam, N, b1)
        # the minimum test needs the constraint curvature, i.e. known multipliers
        kkt, dx, lam, act = _active_set_step(lin, H, theta, act, verified, n, st, informed)
        verified = act
        big = max(float(np.max(np.abs(lam), initial=0.0)), 1e-300)
        if informed:
            break  # predicted or previous multipliers: one pass (the lag vanishes as θ settles)
        informed = True
        if float(np.max(np.abs(lam - lam_prev), initial=0.0)) <= 1e-8 * big:
            break
    sol = DemoSolution(dx.reshape(T, n), lam, act, lin.cand[act], theta.copy())
    return QPStep(kkt, sol, float(np.max(np.abs(dx), initial=0.0)))


def reduction(
    lin: Linearisation,
    demo: DemoData,
    theta: Array,
    step: QPStep,
    fisher: bool = False,
    frozen: bool = False,
) -> tuple[DemoReduction, DemoSolution]:
    """The ``p``-sized reduction of a :func:`qp_step` (see :func:`reduce_at`), and its
    solution with ``∂λ/∂θ``."""
    T, n = demo.x.shape
    p = theta.size
    sol = step.sol
    dx, act = sol.dx.ravel(), sol.active
    idx = np.flatnonzero(act)
    Jw, F, dlam = _sensitivities(lin, demo, step.kkt, dx, idx, p, fisher, frozen)
    rho = _whitened_residual(lin, demo, sol)
    B = Jw + (rho - Jw @ theta)[:, None]
    R = r_factor(B)
    if R.shape[0] < p:
        R = np.vstack([R, np.zeros((p - R.shape[0], p))])
    red = DemoReduction(
        R=np.asarray(R),
        fisher=F,
        gn_diag=np.sum(Jw * Jw, axis=0),
        misfit=float(rho @ rho),
        step=step.size,
        n_active=int(idx.size),
    )
    return red, replace(sol, dlam=dlam)


def _whitened_residual(lin: Linearisation, demo: DemoData, sol: DemoSolution) -> Array:
    """``ρ = Σ^{-1/2}(x̃ + dx − x̂)``, flat (at the recorded samples, :meth:`DemoData.residual`)."""
    x = lin.x + sol.dx
    rho = demo.whitened(x).ravel()
    return demo.project(rho[:, None], x)[:, 0]


def step_misfit(lin: Linearisation, demo: DemoData, step: QPStep) -> float:
    """The misfit ``‖ρ‖²`` of a step (its reduction's :attr:`DemoReduction.misfit`)."""
    rho = _whitened_residual(lin, demo, step.sol)
    return float(rho @ rho)


def _sensitivities(
    lin: Linearisation,
    demo: DemoData,
    kkt: SaddleFactor,
    dx: Array,
    idx: IntArray,
    p: int,
    fisher: bool,
    frozen: bool,
) -> tuple[Array, Array, Array]:
    """The whitened derivative of the step's ``x̃ + dx`` with respect to θ ``(N, p)`` (exact, or
    with the KKT matrix frozen: without ``−H_j dx``), the Fisher block ``(p, p)`` (NaN unless
    ``fisher``) and ``∂λ/∂θ`` ``(a, p)`` of the candidate rows (``idx``: the active ones)."""
    T, n = demo.x.shape
    N = T * n
    both = fisher and not frozen  # frozen: the Fisher block's right-hand sides are the same
    rhs_j = np.zeros((N + idx.size, 2 * p if both else p))
    rhs_j[:N, :p] = -2.0 * lin.M
    if not frozen:
        rhs_j[:N, :p] -= banded_stack_matvec(lin.Hj_columns, dx)
    if both:
        rhs_j[:N, p:] = -2.0 * lin.M
    full = kkt.solve(rhs_j, refine=False)
    sol = full[:N]
    dlam = np.zeros((lin.c.size, p))
    dlam[idx] = full[N:, :p]
    Lw, m, x = demo.whiten, demo.compared, lin.x + dx.reshape(T, n)
    Jw = np.einsum("ij,tjp->tip", Lw, demo.at_samples(sol[:, :p].reshape(T, n, p))).reshape(m, p)
    Jw = demo.project(Jw, x)
    if fisher and frozen:
        F = Jw.T @ Jw
    elif fisher:
        Dw = np.einsum("ij,tjp->tip", Lw, demo.at_samples(sol[:, p:].reshape(T, n, p)))
        Dw = demo.project(Dw.reshape(m, p), x)
        F = Dw.T @ Dw
    else:
        F = np.full((p, p), np.nan)
    return Jw, F, dlam


def _warm_start(
    lin: Linearisation, warm: DemoSolution | None, theta: Array
) -> tuple[BoolArray, Array, BoolArray | None, bool]:
    """The active set, multipliers (predicted to first order in θ when the previous step's
    sensitivities are known), rows already tested, and whether the multipliers are informed
    (so that the constraint curvature is known and one active-set pass suffices)."""
    act = (lin.guess if warm is None else warm.active).copy() | ~lin.inequality
    if warm is None:
        lam = lin.lam0.copy()
    elif warm.dlam is not None and warm.theta is not None:
        lam = warm.lam + warm.dlam @ (theta - warm.theta)
    else:
        lam = warm.lam.copy()
    verified = lin.verified if warm is None else warm.active
    informed = warm is not None or bool(np.any(lin.lam0)) or lin.con_hess[0].size == 0
    return act, lam, verified, informed


def _active_set_step(
    lin: Linearisation,
    H: Array,
    theta: Array,
    act: BoolArray,
    verified: BoolArray | None,
    n: int,
    st: StepSettings,
    check_minimum: bool = True,
) -> tuple[SaddleFactor, Array, Array, BoolArray]:
    """Primal–dual active-set loop of the step's QP; returns the factor, ``dx``, ``λ``, set.

    ``verified``: a set known to have independent rows (its subsets are not checked again).
    """
    N = H.shape[1]
    grad = 2.0 * (lin.M @ theta)
    act = act.copy()
    last = st.max_active_set - 1
    seen: dict[bytes, int] = {}  # working set at the top of iteration → the iteration
    done: list[tuple[SaddleFactor, Array, Array, BoolArray]] = []
    for it in range(st.max_active_set):
        key = act.tobytes()
        if key in seen:  # a cycle: each iteration is a function of its set, so the last
            j = seen[key]  # allowed iteration's outcome is known without repeating it
            log.debug("robust: active set cycles (period %d from iteration %d)", it - j, j)
            return done[j + (last - j) % (it - j)]
        seen[key] = it
        if verified is None or np.any(act & ~verified):
            act = _independent(lin.jc, act, st.rank_tol)
            verified = act.copy()  # its subsets (the next sets that only drop rows) are too
        idx = np.flatnonzero(act)
        kkt = SaddleFactor(H, lin.jc.take(idx), n, check_minimum)
        z = kkt.solve(np.concatenate([-grad, -lin.c[idx]])[:, None])[:, 0]
        dx = z[:N]
        lam = np.zeros(lin.c.size)
        lam[idx] = z[N:]
        done.append((kkt, dx, lam, act.copy()))
        lin_c = lin.c + lin.jc.matvec(dx)
        scale = max(float(np.max(np.abs(lam), initial=0.0)), 1e-300)
        drop = act & lin.inequality & (lam < -st.multiplier_tol * scale)
        add = ~act & lin.inequality & (lin_c > st.feasibility_tol)
        if not (np.any(drop) or np.any(add)) or it == last:
            break
        if np.any(drop):  # release the most negative multiplier first
            act[np.flatnonzero(drop)[np.argmin(lam[drop])]] = False
        act |= add
    return kkt, dx, lam, act


def _constraint_curvature(lin: Linearisation, lam: Array, N: int, b1: int) -> Array:
    """``Σ_i λ_i ∇²g_i`` over the candidate rows, lower banded ``(b+1, N)`` (free variables)."""
    flat, vals, pos = lin.con_hess
    if flat.size == 0 or not np.any(lam):
        return np.zeros((b1, N))
    first = lin.prefix_cols
    ab = np.asarray(np.bincount(flat, weights=vals * lam[pos], minlength=b1 * (N + first)))
    return np.asarray(ab, dtype=float).reshape(b1, N + first)[:, first:]


def _independent(jc: RowBlocks, act: BoolArray, rank_tol: float) -> BoolArray:
    """``act`` without the rows that depend on earlier active rows."""
    idx = np.flatnonzero(act)
    if idx.size == 0:
        return act
    keep = jc.take(idx).independent(rank_tol)
    out = act.copy()
    out[idx[~keep]] = False
    return out
