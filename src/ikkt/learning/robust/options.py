"""Settings of robust learning (:class:`RobustOptions`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ...checks import as_float_array, check_fields
from ...errors import InvalidInputError, UnknownParameterError
from ...problem import MotionProblem

#: the noise levels σ [rad, m] robust learning accepts: σ² (the covariance) and 1/σ² (the
#: whitening) stay far from double precision's overflow and underflow (σ = 1e155 overflowed σ²
#: to inf, σ = 1e-160 made every KKT system singular, 1e-200 failed a Cholesky factorisation)
SIGMA_RANGE = (1e-100, 1e100)


# ---------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class RobustOptions:
    """Settings of :func:`learn_robust`.

    Attributes:
        sigma: noise standard deviation of the joint values [rad, or m for prismatic
            joints]: a scalar or ``(n,)`` per joint. ``None`` (default): estimated from the
            demonstrations (:func:`estimate_noise`).
        covariance: ``(n, n)`` noise covariance of one configuration (instead of ``sigma``).
        curvature: include the curvature of nonlinear features and constraints in the
            Lagrangian Hessian (exact sensitivities; costs ``s·n`` extra evaluations per
            demonstration once, ``s`` = 1 + the largest order of a nonlinear term). ``False``:
            Gauss–Newton Hessian only (cheaper, less efficient estimates).
        max_iterations: Levenberg–Marquardt iterations on θ (each trial θ costs a few Newton
            steps per demonstration: one evaluation and one banded factorisation each).
        max_inner: iterations of the one-step start (fixed-point iterations, or
            Levenberg–Marquardt in its fallback; each costs one banded factorisation per
            demonstration, no evaluation).
        start_tol: the one-step start stops when its misfit changes (fixed point) or would
            fall (Levenberg–Marquardt) by less than this fraction (it only has to bring θ near
            the maximum-likelihood basin).
        chi2_tol: stop fitting θ when the misfit (a χ² in noise units) would fall by less
            than this: θ then changes by a small fraction of its standard deviation.
        x_tol: stop when every corrected trajectory moves by less than this times the
            smallest noise level per step (at least 1e-10 rad, the precision of the banded
            solves), the active sets stay the same and θ has settled.
        fd_step: finite-difference step [rad] of the row Hessians.
        active_sigmas: at the start, inequality rows within this many noise standard
            deviations of 0 at ``x̂`` join the working set (rows with λ < 0 leave it later,
            violated rows join it).
        feasibility_tol: an inequality row with ``g(x̃) >`` this joins the working set.
        difference_order: order ``q`` of the differences that estimate σ (4: ``Δ⁴x̂`` has
            variance ``70σ²`` for white noise).
        curvature_refresh: recompute the row Hessians at this many later linearisations
            (the first ones are taken at ``x̂``, a noise level away from ``x̃``; the refresh
            keeps Newton's convergence quadratic).
        misfit_threshold: ``χ²/dof`` above this means the feature family cannot explain the
            demonstrations.
        support_sigmas: a parameter with ``θ_j`` at 0 or below this many standard deviations
            is reported as not supported by the data.
        prune: refit without the unsupported parameters (their θ set to 0).
        exclude: parameter names held at θ = 0.
        sigma_floor: smallest noise level used [rad] (exact demonstrations estimate ~0).
        one_step_start: start the likelihood iterations from the one-step generalised least
            squares θ (Newton from ``x̂`` needs a start whose ``x*(θ)`` is near ``x̂``).
        reweight: when σ is estimated from differences and the residual's per-joint noise
            level differs from it by more than 25 %, refit with the residual's (the
            differences also see the motion itself on coarse time grids).
        init: ``"plain"``: start from the best (lowest misfit) of plain inverse KKT's θ,
            uniform θ and their mean; ``"uniform"``: from uniform θ.
        exact_tol: demonstrations whose plain inverse KKT residual (the unexplained fraction
            of the squared cost gradient) is at most this are exact (optimal to numerical
            precision): θ is then inverse KKT's, which solves the KKT conditions exactly,
            while trajectory matching would only reach the demonstrations' own optimisation
            error divided by the sensitivities (≈ 1e-8 relative on box-slide). Noise of 1e-7
            rad already gives ≥ 1e-13.
        smoothed_start: when the fit is not explained by noise (``misfit`` above
            ``misfit_threshold``), fit the demonstrations smoothed in time first (a
            Savitzky–Golay filter, 7 samples, cubic) and fit the recordings again from that
            θ; that fit is kept when noise explains it (:attr:`RobustResult.smoothed_start` then
            says so). A lower misfit that noise does not explain is not kept: under a feature
            family that misses part of the cost (the PR2 drawer's teacher) a lower misfit can
            plan the held-out scenes worse (27 mm instead of 10 mm).
            Large noise (σ = 1e-2 rad on box-slide with 7 candidate features) leaves the
            recordings outside the basin where Newton finds ``x*(θ)`` at the usual starts,
            and the fit stops in a local minimum of the misfit (χ²/dof 107–1,370); from the
            smoothed demonstrations' θ 5 of 6 such draws reach the noise level (≈ 1).
        restart_misfit_max: the restart is made only below this ``χ²/dof``: far above it
            the family misses part of the cost (the mismatch experiment's 7e4–2e5, the
            drawer's 2e6, a reach whose teacher also kept a posture 1.6e5), a restart is not
            expected to reach the noise level, and it would cost two more fits.
        timing: for recordings whose rest the import trimmed (it keeps their samples,
            ``metadata["recording"]["timed"]``): ``"fit"`` (default) compares them at their
            recorded samples and fits each motion's onset and duration on the recorder's
            clock with θ (:mod:`ikkt.learning.robust.timing`); ``"onset"`` fits the onset
            only (the import's duration); ``"import"`` keeps the import's timing and grid
            values (the behaviour before: on recordings padded with rest χ²/dof 480–6,300
            and θ off by 25–100 %, ``benchmarks/bench_padded_recordings.py``).
    """

    sigma: float | ArrayLike | None = None
    covariance: ArrayLike | None = None
    curvature: bool = True
    max_iterations: int = 30
    max_inner: int = 30
    start_tol: float = 0.02
    one_step_start: bool = True
    reweight: bool = True
    chi2_tol: float = 1e-2
    x_tol: float = 1e-4
    fd_step: float = 1e-6
    active_sigmas: float = 0.0
    feasibility_tol: float = 1e-9
    difference_order: int = 4
    curvature_refresh: int = 1
    misfit_threshold: float = 2.0
    support_sigmas: float = 2.0
    prune: bool = False
    exclude: tuple[str, ...] = ()
    sigma_floor: float = 1e-9
    init: str = "plain"
    exact_tol: float = 1e-16
    smoothed_start: bool = True
    restart_misfit_max: float = 1e4
    timing: str = "fit"

    def __post_init__(self) -> None:
        self.check()

    def check(self) -> None:
        """Check the values that need no problem; called on construction (as the other
        options classes do, :func:`ikkt.checks.check_fields`).

        Raises:
            InvalidInputError: a bad value (names ``RobustOptions.<field>``).
        """
        check_fields(
            self,
            positive=(
                "start_tol",
                "chi2_tol",
                "x_tol",
                "fd_step",
                "misfit_threshold",
                "sigma_floor",
                "restart_misfit_max",
            ),
            nonnegative=("active_sigmas", "feasibility_tol", "support_sigmas", "exact_tol"),
            counts=("max_iterations", "max_inner"),
        )
        for name in ("curvature", "one_step_start", "reweight", "prune", "smoothed_start"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInputError(
                    f"RobustOptions.{name} must be True or False, got {getattr(self, name)!r}"
                )
        for name, lo, hi in (("difference_order", 2, 8), ("curvature_refresh", 0, None)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo or (hi and v > hi):
                want = f"in {lo}..{hi}" if hi else f"≥ {lo}"
                raise InvalidInputError(
                    f"RobustOptions.{name} must be an integer {want}, got {v!r}"
                )
        if self.timing not in ("fit", "onset", "import"):
            raise InvalidInputError(
                f"RobustOptions.timing must be 'fit', 'onset' or 'import', got {self.timing!r}"
            )
        if self.init not in ("plain", "uniform"):
            raise InvalidInputError(
                f"RobustOptions.init must be 'plain' or 'uniform', got {self.init!r}"
            )
        if isinstance(self.exclude, str) or not isinstance(self.exclude, (tuple, list)):
            raise InvalidInputError(
                f"RobustOptions.exclude must be a list of parameter names, got {self.exclude!r}"
            )
        if self.sigma is not None and self.covariance is not None:
            raise InvalidInputError("RobustOptions: give sigma or covariance, not both")
        if self.sigma is not None:
            _check_sigma(self.sigma)
        if self.covariance is not None:
            _check_covariance(self.covariance)

    def validate(self, problem: MotionProblem) -> None:
        """Check the values against ``problem`` (:meth:`check`, then ``exclude``; the shapes of
        ``sigma`` and ``covariance`` are checked against the robot when the noise model is
        built).

        Raises:
            InvalidInputError: a bad value or shape.
            UnknownParameterError: ``exclude`` names an unknown parameter.
        """
        self.check()
        unknown = [e for e in self.exclude if e not in problem.parameters]
        if unknown:
            raise UnknownParameterError(
                f"RobustOptions.exclude names unknown parameter(s) {unknown}; the problem's "
                f"parameters are {list(problem.parameters)}"
            )


def _check_sigma(sigma: object) -> None:
    """σ: finite numbers in :data:`SIGMA_RANGE`, a scalar or one per joint."""
    sig = as_float_array(sigma, "RobustOptions.sigma")  # type: ignore[arg-type]
    if sig.ndim > 1 or sig.size == 0:
        raise InvalidInputError(
            f"RobustOptions.sigma must be a scalar or (n,) per joint, got shape {sig.shape}"
        )
    if np.any(sig <= 0):
        raise InvalidInputError(
            f"RobustOptions.sigma must be > 0 [rad], got {sig.tolist()}; for exact "
            "demonstrations use ikkt.learn",
            cli_hint="for exact demonstrations use --estimator plain",
        )
    lo, hi = SIGMA_RANGE
    if np.any(sig < lo) or np.any(sig > hi):
        raise InvalidInputError(
            f"RobustOptions.sigma must be in [{lo:g}, {hi:g}] rad, got {sig.tolist()}: σ² and "
            "1/σ² (the noise covariance and its inverse) must stay far from double precision's "
            "overflow and underflow"
        )


def _check_covariance(covariance: object) -> None:
    """A finite, symmetric, positive definite square matrix with variances in range."""
    cov = as_float_array(covariance, "RobustOptions.covariance", (None, None))  # type: ignore[arg-type]
    if cov.shape[0] != cov.shape[1] or cov.shape[0] == 0:
        raise InvalidInputError(
            f"RobustOptions.covariance must be a square (n, n) matrix, got shape {cov.shape}"
        )
    if not np.allclose(cov, cov.T, rtol=1e-10, atol=0):
        raise InvalidInputError("RobustOptions.covariance must be symmetric")
    if np.min(np.linalg.eigvalsh(cov)) <= 0:
        raise InvalidInputError("RobustOptions.covariance must be positive definite")
    lo, hi = SIGMA_RANGE
    var = np.diag(cov)
    if np.any(var < lo * lo) or np.any(var > hi * hi):
        raise InvalidInputError(
            f"RobustOptions.covariance: the variances (its diagonal) must be in "
            f"[{lo * lo:g}, {hi * hi:g}] rad², got {var.tolist()} (as σ in RobustOptions.sigma)"
        )
