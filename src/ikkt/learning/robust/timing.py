"""A recording's own samples at their recorder times, with the motion's timing fitted.

Real recordings hold rest before and after the motion, and the recorder's clock is not the
motion's: the motion leaves ``x₀`` between two samples. The import places ``x₀`` and ``x_T`` on
recorded samples (:func:`ikkt.demos.recordings.to_demonstration`), which is off by up to a
sample plus what stays within the noise band; at 0.5 rad/s a shift of 1 ms moves every grid
value by 5e-4 rad, five times encoder noise (``benchmarks/bench_padded_recordings.py``).

A recording that spans the horizon has the same question at a smaller scale: a real motion is
continuous, and the grid trajectory of the task's discrete model that fits it best starts and
ends a fraction of a step away from the recording's first and last sample (on a Panda reach
solved 4× finer than the task's grid and recorded over the horizon, the grid values as
imported lose θ entirely: ``bench_padded_recordings.py --fine 4``).

So the likelihood is taken where the noise is independent — at the recorded samples — and the
motion's timing is estimated with θ. The motion of a demonstration is its grid trajectory
``x_{1−k}..x_T`` (prefix and fitted values) joined by a cubic spline (not-a-knot, through the
prefix: the motion leaves ``x₀`` at rest as the problem's prefix says), at rest at ``x₀`` before
step 0 and at ``x_T`` after step ``T``. A sample recorded at time ``s`` lies at step
``p = (s − t₀)/h``: ``t₀`` is the onset on the recorder's clock, ``h`` the recorder's time per
grid step (the motion's duration over ``T``). Both are nuisance parameters of each
demonstration, projected out of the misfit's Gauss–Newton system (variable projection:
:meth:`TimedSamples.project`), then updated by the Gauss–Newton step of the fit's residual
(:meth:`TimedSamples.step_to`) until they settle (:func:`ikkt.learning.robust.retime.retime`),
within :data:`BOUND_SAMPLES` samples and a grid step, or :data:`BOUND_SHARE` of the duration,
of the import's. The import keeps a tail of the rest after the motion and, when ``x₀`` is the
task's, a lead before it (:func:`ikkt.demos.recordings.to_demonstration`): a slow start stays
inside the noise band of the rest for long, and the import's onset is late by that much.

The whole motion determines them: the onset to ≈ σ/(speed·√samples), far below a sample.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from ...demos.filters import ReadingFilter, predictor
from ...demos.recordings._clock import clock_ticks

Array = NDArray[np.float64]
#: the largest timing change of one Gauss–Newton step: the onset by 3 grid steps, ``h`` by 5 %
MAX_STEP = np.array([3.0, 0.05])
#: the fitted onset and end stay within this many sample intervals (plus one grid step) of the
#: import's: the import is off by a sample and what stays in the noise band, a continuous
#: motion's timing differs from its grid's by a fraction of a step; a fit that wants more is
#: warping the recording onto a motion of another kind
BOUND_SAMPLES = 3.0
#: ... or within this share of the motion's duration, when more (a slow start stays within the
#: noise band of the rest for long: the import's onset of a 10 s reach was 0.28 s late)
BOUND_SHARE = 0.1
#: the order of the predictor that whitens noise through a declared filter (its prediction
#: error is within 10 % of its limit for a 2nd-order Butterworth at 20 Hz read at 500 Hz)
NOISE_ORDER = 16
#: ... at most the order whose prediction error is still this share of the noise variance:
#: noise through a zero-phase filter far below the rate is nearly deterministic (a 4th-order
#: Butterworth at 10 Hz, forwards and backwards, read at 500 Hz: the error of order 2 is 2e-5 of
#: it), and its whitening would amplify every error of the motion's model by 1/√error
V_MIN = 1e-3
#: noise through a filter is taken uncorrelated over more than this many samples beyond the
#: predictor's order (a gap that long leaves nothing of the noise before it to predict from)
LAG_CAP = 2000


@dataclass(frozen=True)
class TimedSamples:
    """The compared samples of one recording and where the motion lies on its clock.

    Attributes:
        times: ``(m,)`` recorder times of the samples [s], increasing (0 at the sample the
            import took as ``x₀``).
        values: ``(m, n)`` the recorded samples.
        onset: ``t₀`` [s], where the motion leaves ``x₀`` (grid step 0).
        step: ``h`` [s], the recorder's time per grid step.
        T: the grid's steps; k: the prefix's rows (the problem's order).
        duration_fitted: whether ``h`` is fitted (else only ``t₀``).
        imported: the import's duration [s] (its onset is 0).
        bound: the onset and the end stay within this of the import's [s]
            (:data:`BOUND_SAMPLES`).
        dropped: samples left out as glitches (:meth:`without`): per sample its time [s],
            the joint furthest off and by how many noise standard deviations.
        weights: ``(m, n)`` factors on the residual per sample and joint, or ``None`` (all
            1): ``1/√L`` on each of a run of ``L`` identical readings of a joint whose noise
            is an encoder's rounding (:func:`run_weights`), so that the run counts as one
            reading — its rounding error repeats with the count.
        ar: ``(n,)`` the noise's lag-1 autocorrelation per joint from sample to sample, or
            ``None`` (white): the residual is prewhitened, ``(r_i − φ r_{i−1})/√(1 − φ²)``
            after its first sample (``φ^g`` for ``φ`` across ``g`` ticks of a gap), so that
            noise correlated as an AR(1) process (noise through a first-order low-pass) is
            compared as independent innovations of the same variance. Readings whose motion
            is filtered too are not modelled by it (declare the filter: :attr:`filter`).
        filter: the filter the recorder applied to its readings — motion and noise —
            (declared at import, :class:`~ikkt.demos.filters.ReadingFilter`, its rate set), or
            ``None``: the motion is evaluated on the filter's grid (its rate, from its settling
            time before the first sample — at rest at ``x₀`` there —, zero-phase also after
            the last), filtered, and read at the samples by a cubic spline (exact for samples
            on that grid), so the residual compares the filtered motion with the readings.
        floor: ``(n,)`` with a :attr:`filter`, on the joints whose noise went through it (the
            sensor's noise, then the filter), the share of the noise variance that is white
            (added after the filter), NaN elsewhere; or ``None``. On those joints the residual
            is whitened with the best linear predictor of that noise
            (:func:`~ikkt.demos.filters.predictor`, of order at most :data:`NOISE_ORDER` and
            while its error holds :data:`V_MIN` of the variance) in place of :attr:`ar`;
            after a gap (:attr:`_gaps`: samples lost, or left out as glitches) by the best
            predictor from the samples before it at their ticks.
    """

    times: Array
    values: Array
    onset: float
    step: float
    T: int
    k: int
    duration_fitted: bool = True
    imported: float = float("nan")
    bound: float = float("inf")
    dropped: tuple[tuple[float, int, float], ...] = ()
    weights: Array | None = None
    ar: Array | None = None
    filter: ReadingFilter | None = None
    floor: Array | None = None

    @property
    def count(self) -> int:
        """The compared samples."""
        return int(self.times.size)

    @property
    def compared(self) -> int:
        """The values compared: ``count·n``."""
        return int(self.values.size)

    @property
    def independent(self) -> int:
        """The independent values compared (the misfit's expected size at the noise
        level): :attr:`compared`, a run of a repeated count as one (``Σ weights²``)."""
        if self.weights is None:
            return self.compared
        return max(int(round(float(np.sum(self.weights**2)))), 1)

    def _weighted(self, a: Array) -> Array:
        """``a`` ``(m, n, ...)`` times :attr:`weights`, then prewhitened along the samples
        with :attr:`ar` (both linear: residuals and their derivatives alike)."""
        extra = (1,) * (a.ndim - 2)
        if self.weights is not None:
            a = a * self.weights.reshape(self.weights.shape + extra)
        if self.ar is None:
            return a
        phi = self.ar.reshape((1, -1) + extra)
        out = a.copy()
        gaps = self._gaps  # g ticks apart: correlated by φ^g (AR(1) with samples missing)
        phi = phi ** (1.0 if gaps is None else gaps.reshape((-1, 1) + extra))
        out[1:] = (a[1:] - phi * a[:-1]) / np.sqrt(1.0 - phi**2)
        through = self._predictor
        if through is not None:
            on, phis, v, gapped = through
            out[:, on] = _innovations(a[:, on], phis, v)
            for idx, phi_g, v_g in gapped:  # after a gap: predicted from the samples there are
                lags = idx[:, None] - np.arange(1, phi_g.shape[1] + 1)
                phi_g = phi_g.reshape(phi_g.shape + extra)
                pred = np.sum(phi_g * a[lags][:, :, on], axis=1)
                out[idx[:, None], np.flatnonzero(on)[None, :]] = (a[idx][:, on] - pred) / np.sqrt(
                    v_g
                ).reshape(v_g.shape + extra)
        return out

    @cached_property
    def _gaps(self) -> Array | None:
        """``(m − 1,)`` the recorder's ticks (its median interval) from each compared
        sample to the next, or ``None`` when all are consecutive: samples the recorder lost
        or the fit left out as glitches. AR(1) noise is whitened over them exactly
        (``φ^g`` over ``g`` ticks), noise through a declared filter by the best predictor
        from the samples before a gap at their ticks (:func:`_gapped_predictors`)."""
        if self.count < 3:
            return None
        g = np.diff(clock_ticks(self.times))
        return g if np.any(g > 1) else None

    @cached_property
    def _predictor(
        self,
    ) -> tuple[NDArray[np.bool_], list[Array], Array, list[tuple[Array, Array, Array]]] | None:
        """The joints whose noise went through :attr:`filter`, its predictors there
        (:attr:`floor`) and, after gaps (:attr:`_gaps`), the samples' own
        (:func:`_gapped_predictors`); or ``None``."""
        if self.filter is None or self.floor is None or not np.any(np.isfinite(self.floor)):
            return None
        on = np.isfinite(self.floor)
        interval = float(np.median(np.diff(self.times))) if self.count > 1 else None
        order = max(1, min(NOISE_ORDER, self.count - 1))
        ticks = None if self._gaps is None else clock_ticks(self.times).astype(int)
        longest = order if ticks is None else min(_longest_lag(ticks, order), order + LAG_CAP)
        rho = self.filter.noise_correlation(longest, interval)[:, None]
        f = self.floor[on][None, :]
        rho = (1.0 - f) * rho + f * (np.arange(longest + 1) == 0)[:, None]
        phis, v = predictor(rho[: order + 1], order)
        # the order at which the prediction error still holds V_MIN of the variance (all joints)
        order = max(1, int(np.sum(np.all(v[1:] >= V_MIN, axis=1))))
        gapped = [] if ticks is None else _gapped_predictors(ticks, order, rho)
        return on, phis[:order], v[: order + 1], gapped

    @property
    def timing_parameters(self) -> int:
        """The fitted timing parameters: the onset, and ``h`` when the duration is fitted."""
        return 2 if self.duration_fitted else 1

    @property
    def duration(self) -> float:
        """The motion's duration on the recorder's clock [s]: ``T·h``."""
        return self.T * self.step

    @cached_property
    def _grid(self) -> Array:
        """The times [s] at which the motion is evaluated: the samples', or with a
        :attr:`filter` its grid at its rate around them (:attr:`filter`)."""
        f = self.filter
        if f is None:
            return self.times
        dt = 1.0 / float(f.rate_hz or 0.0)
        n = f.settle()
        last = int(np.ceil((self.times[-1] - self.times[0]) / dt - 1e-6))
        return self.times[0] + dt * np.arange(-n, last + 1 + (n if f.zero_phase else 0))

    def _read(self, a: Array) -> Array:
        """``a`` ``(G, ...)`` (motion quantities at :attr:`_grid`) as the recorder read them
        at the samples: through :attr:`filter` and at the sample times (linear)."""
        if self.filter is None:
            return a
        out: Array = CubicSpline(self._grid, self.filter.apply(a), axis=0)(self.times)
        return out

    @cached_property
    def positions(self) -> Array:
        """``(G,)`` where the motion is evaluated, in grid steps (``p = (s − t₀)/h``): the
        samples (without a :attr:`filter`; else its grid's points)."""
        out: Array = (self._grid - self.onset) / self.step
        return out

    def _spline(self, values: Array) -> CubicSpline:
        """The not-a-knot cubic spline through ``values`` ``(k + T, ...)`` at the nodes
        ``1 − k … T`` (one banded solve, O(T) for any number of samples: no dense basis)."""
        nodes = np.arange(1 - self.k, self.T + 1, dtype=np.float64)
        if nodes.size < 2:
            raise ValueError("a timed recording needs a grid of at least 2 nodes")
        return CubicSpline(nodes, values, axis=0)

    @cached_property
    def _at(self) -> tuple[Array, NDArray[np.bool_]]:
        """:attr:`positions` clipped to ``[0, T]`` (the rest outside), and which were."""
        p = self.positions
        return np.clip(p, 0.0, float(self.T)), (p <= 0.0) | (p >= self.T)

    def apply(self, d: Array) -> Array:
        """``(m, ...)`` a derivative ``d`` ``(T, ...)`` of the grid trajectory ``x_1..x_T`` at
        the samples (the prefix is fixed: its part is 0; at rest after ``T``: ``d_T``)."""
        zeros = np.zeros((self.k, *d.shape[1:]))
        at = np.asarray(self._spline(np.concatenate([zeros, d]))(self._at[0]))
        return self._weighted(self._read(at))

    def motion(self, x: Array, prefix: Array) -> Array:
        """``(m, n)`` the motion of the grid trajectory ``x`` ``(T, n)`` after ``prefix``
        ``(k, n)`` at the samples (as the recorder read it: through its :attr:`filter`)."""
        return self._read(np.asarray(self._spline(np.vstack([prefix, x]))(self._at[0])))

    def speed(self, x: Array, prefix: Array) -> Array:
        """``(m, n)`` the speed ``|dx/ds|`` [rad/s] on the recorder's clock of the motion of
        ``x`` ``(T, n)`` after ``prefix`` at the samples (0 at rest; through the :attr:`filter`
        as :meth:`motion`): what an error of a sample's time stamp moves its value by."""
        at, rest = self._at
        slope = np.asarray(self._spline(np.vstack([prefix, x]))(at, 1))
        slope[rest] = 0.0
        return np.abs(self._read(slope)) / self.step

    def residual(self, x: Array, prefix: Array) -> Array:
        """``(m, n)`` the motion of ``x`` minus the recording, at its samples (times
        :attr:`weights`, prewhitened with :attr:`ar`)."""
        return self._weighted(self.motion(x, prefix) - self.values)

    def jacobian(self, x: Array, prefix: Array) -> Array:
        """``(m, n, q)`` the residual's derivative with respect to the fitted timing: the
        onset in steps (``t₀/h``), then ``log h`` when the duration is fitted."""
        at, rest = self._at
        slope = np.asarray(self._spline(np.vstack([prefix, x]))(at, 1))  # dx/dp at the samples
        slope[rest] = 0.0
        cols = [-slope]
        if self.duration_fitted:
            cols.append(-self.positions[:, None] * slope)
        return self._weighted(self._read(np.stack(cols, axis=2)))

    def project(self, whitened: Array, x: Array, prefix: Array, whiten: Array) -> Array:
        """``whitened`` ``(m·n, c)`` (rows of whitened residuals at the samples) without its
        part along the whitened timing directions at ``x``: the misfit minimised over the
        timing to first order (variable projection)."""
        G = np.einsum("ij,mjq->miq", whiten, self.jacobian(x, prefix))
        Q = np.linalg.qr(G.reshape(whitened.shape[0], -1))[0]
        out: Array = whitened - Q @ (Q.T @ whitened)
        return out

    def step_to(self, x: Array, prefix: Array, whiten: Array) -> tuple[float, TimedSamples]:
        """The Gauss–Newton step of the timing for the trajectory ``x`` (at most
        :data:`MAX_STEP`, within :attr:`bound`): the samples retimed by it, and the largest
        change it made in units of the timing's standard deviation."""
        G = np.einsum("ij,mjq->miq", whiten, self.jacobian(x, prefix))
        r = self.residual(x, prefix) @ whiten.T
        q = G.shape[2]
        A = G.reshape(-1, q)
        d = np.linalg.lstsq(A, -r.ravel(), rcond=None)[0]
        # scaled as a whole (clipping each part would leave the Gauss–Newton direction)
        d = d * min(1.0, float(np.min(MAX_STEP[:q] / np.maximum(np.abs(d), 1e-300))))
        new = self.retimed(d)
        done = np.array([(new.onset - self.onset) / self.step, np.log(new.step / self.step)])
        std = np.sqrt(np.clip(np.diag(np.linalg.pinv(A.T @ A)), 1e-300, None))
        return float(np.max(np.abs(done[:q]) / std)), new

    def retimed(self, d: Array) -> TimedSamples:
        """These samples with the onset moved by ``d[0]`` steps and ``h`` scaled by
        ``exp(d[1])`` (when the duration is fitted), both kept within :attr:`bound`."""
        b = self.bound
        onset = float(np.clip(self.onset + float(d[0]) * self.step, -b, b))
        step = self.step * float(np.exp(d[1])) if self.duration_fitted else self.step
        if np.isfinite(self.imported):
            end = np.clip(onset + self.T * step, self.imported - b, self.imported + b)
            step = (float(end) - onset) / self.T if self.duration_fitted else step
        return replace(self, onset=onset, step=step)

    def without(self, bad: NDArray[np.bool_], z: Array) -> TimedSamples:
        """These samples without the ``bad`` ones ``(m,)``, recorded in :attr:`dropped` with
        their whitened residuals ``z`` ``(m, n)``."""
        gone = tuple(
            (float(self.times[i]), int(np.argmax(np.abs(z[i]))), float(np.max(np.abs(z[i]))))
            for i in np.flatnonzero(bad)
        )
        keep = ~bad
        return replace(
            self,
            times=self.times[keep],
            values=self.values[keep],
            dropped=self.dropped + gone,
            weights=None if self.weights is None else self.weights[keep],
        )

    def with_ar(self, phi: Array | None, floor: Array | None = None) -> TimedSamples:
        """These samples with the noise's lag-1 autocorrelation ``phi`` ``(n,)`` (``None``
        or all 0: white) and, with a :attr:`filter`, its :attr:`floor` on the joints whose
        noise went through it (there ``phi`` is not used)."""
        floor = None if floor is None or self.filter is None else np.asarray(floor, float)
        if floor is not None and phi is not None:
            phi = np.where(np.isfinite(floor), 0.0, phi)
        if phi is None or not (np.any(phi) or floor is not None):
            return replace(self, ar=None, floor=None)
        return replace(self, ar=np.asarray(phi, dtype=np.float64), floor=floor)

    def with_run_weights(self, joints: NDArray[np.bool_]) -> TimedSamples:
        """These samples with :func:`run_weights` on ``joints`` ``(n,)`` (none: unchanged)."""
        if not np.any(joints):
            return self
        return replace(self, weights=run_weights(self.values, joints))

    @property
    def at_bound(self) -> bool:
        """Whether the onset or the end is at :attr:`bound` (the fit wanted more)."""
        b = self.bound * (1 - 1e-9)
        end = self.onset + self.duration - self.imported
        return bool(abs(self.onset) >= b or (self.duration_fitted and abs(end) >= b))


def _longest_lag(ticks: NDArray[np.int_], order: int) -> int:
    """The most ticks that a sample's ``min(i, order)`` predecessors span."""
    i = np.arange(ticks.size)
    return int(np.max(ticks - ticks[i - np.minimum(i, order)]))


def _gapped_predictors(
    ticks: NDArray[np.int_], order: int, rho: Array
) -> list[tuple[Array, Array, Array]]:
    """The best linear predictors of the samples at ``ticks`` ``(m,)`` whose ``min(i,
    order)`` samples before are not on consecutive ticks (after a gap), from those samples at
    their ticks, for noise of autocorrelation ``rho`` ``(L + 1, c)`` per column (0 beyond
    lag ``L``): groups of ``(samples (N,), coefficients (N, k, c) nearest first, prediction
    error variances (N, c))``, one per ``k``. Exact for an AR process of order ``k``, as
    Levinson–Durbin's predictors on consecutive samples."""
    m, L = ticks.size, rho.shape[0] - 1
    i = np.arange(m)
    k = np.minimum(i, order)
    after = np.flatnonzero((k > 0) & (ticks - ticks[i - k] != k))
    out = []
    for kk in np.unique(k[after]):
        idx = after[k[after] == kk]
        prev = ticks[idx[:, None] - np.arange(1, kk + 1)]  # (N, k) nearest first
        lag_r = np.minimum(ticks[idx][:, None] - prev, L + 1)
        lag_R = np.minimum(np.abs(prev[:, :, None] - prev[:, None, :]), L + 1)
        ext = np.vstack([rho, np.zeros((1, rho.shape[1]))])  # lag L + 1 stands for beyond L
        r = np.moveaxis(ext[lag_r], 2, 1)  # (N, c, k)
        R = np.moveaxis(ext[lag_R], 3, 1)  # (N, c, k, k)
        try:
            phi = np.linalg.solve(R, r[..., None])[..., 0]  # (N, c, k)
        except np.linalg.LinAlgError:  # noise so smooth that lags repeat it: least squares
            phi = (np.linalg.pinv(R) @ r[..., None])[..., 0]
        v = np.maximum(1.0 - np.sum(phi * r, axis=2), 1e-12)
        out.append((idx, np.moveaxis(phi, 1, 2), v))
    return out


def _innovations(a: Array, phis: list[Array], v: Array) -> Array:
    """``a`` ``(m, c, ...)`` whitened along its samples per column ``c``: ``(a_i − Σ_k φ_k
    a_{i−k})/√v`` with the predictor of order ``min(i, p)`` (:func:`predictor`'s output)."""
    p = len(phis)
    extra = (1,) * (a.ndim - 2)
    out = np.empty_like(a)
    out[0] = a[0]
    for i in range(1, min(p, a.shape[0])):
        phi = phis[i - 1].reshape(phis[i - 1].shape + extra)
        out[i] = (a[i] - np.sum(phi * a[i - 1 :: -1][:i], axis=0)) / np.sqrt(v[i]).reshape(
            v[i].shape + extra
        )
    if a.shape[0] > p:
        phi = phis[-1].reshape(phis[-1].shape + extra)
        pred = sum(phi[k - 1] * a[p - k : a.shape[0] - k] for k in range(1, p + 1))
        out[p:] = (a[p:] - pred) / np.sqrt(v[p]).reshape(v[p].shape + extra)
    return out


def run_weights(values: Array, joints: NDArray[np.bool_]) -> Array:
    """``(m, n)`` ``1/√L`` on each sample of a run of ``L`` identical consecutive readings of
    the ``joints`` ``(n,)``, 1 elsewhere: an encoder at rest (or in slow motion) repeats its
    count and its rounding error with it, so the run holds one reading's information, not
    ``L`` readings' (weighted equally, the runs of the rest before and after a motion made
    θ's standard deviations 3–5× too small on 16- and 14-bit counts at 500 Hz)."""
    m, n = values.shape
    out = np.ones((m, n))
    for j in np.flatnonzero(joints):
        starts = np.flatnonzero(np.concatenate([[True], values[1:, j] != values[:-1, j]]))
        lengths = np.diff(np.append(starts, m))
        out[:, j] = np.repeat(1.0 / np.sqrt(lengths), lengths)
    return out


def timed_samples(
    times: Array,
    values: Array,
    T: int,
    k: int,
    duration: float,
    duration_fitted: bool = True,
    x0_is_sample: bool = True,
    reading_filter: ReadingFilter | None = None,
) -> TimedSamples:
    """The samples of a recording whose motion the import placed from time 0 (its ``x₀``)
    over ``duration`` seconds; compared all but the one that is ``x₀`` itself
    (``x0_is_sample``: the sample at time 0, and none before it is kept then), read through
    ``reading_filter`` (its rate set) when the recorder filtered them — the timing's bound
    then wider by its :meth:`~ikkt.demos.filters.ReadingFilter.span`: the import trimmed the
    filtered readings."""
    t = np.asarray(times, dtype=np.float64)
    keep = t > 0.0 if x0_is_sample else np.ones(t.size, dtype=bool)
    interval = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return TimedSamples(
        times=t[keep],
        values=np.asarray(values, dtype=np.float64)[keep],
        onset=0.0,
        step=float(duration) / T,
        T=T,
        k=k,
        duration_fitted=duration_fitted,
        imported=float(duration),
        bound=max(BOUND_SAMPLES * interval + float(duration) / T, BOUND_SHARE * float(duration))
        + (0.0 if reading_filter is None else reading_filter.span()),
        filter=reading_filter,
    )
