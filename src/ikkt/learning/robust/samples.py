"""Where a demonstration's noise is independent: the recording's own samples.

A recording sparser than the task's grid (10 Hz onto a 25 Hz grid) is interpolated at import
(:func:`ikkt.demos.recordings.to_demonstration`), so every grid value is a weighted sum of
recorded samples: the noise on the grid is correlated and smoothed. Its 4th differences then
miss most of the noise (a cubic spline's values have none inside a recording interval: 4.8e-6
rad for noise of 1e-4 on the reach task), and an i.i.d. χ² over the grid counts each recorded
value 2.5 times. The interpolation is linear in the samples and exact at them, so the samples
are recovered from the grid values (least squares with the import's interpolation matrix,
accepted only when it reproduces the grid: values edited or noised after the import are left
on the grid), and the noise level (:func:`ikkt.learning.robust.estimate_noise`) and the misfit
are measured at them: the fitted trajectory ``x̃`` is read there by a cubic spline through its
grid values, whose error on the grid (a finer sampling than the recording's) is far below the
noise. A demonstration resampled to more steps (:meth:`ikkt.Demonstration.resample`) is the
linear interpolation of its old values, recovered the same way (:mod:`ikkt.demos.sampling`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...demos import Demonstration
from ...demos.filters import ReadingFilter
from ...demos.recordings import interpolation_matrix
from ...demos.sampling import grid_digest, sample_positions, sparser
from .timing import TimedSamples, timed_samples

Array = NDArray[np.float64]
#: the recovered samples must reproduce the grid values to this, relative to their size
CONSISTENT = 1e-9


@dataclass(frozen=True)
class RecordedSamples:
    """The samples of a recording that was interpolated onto a finer grid.

    Attributes:
        positions: ``(K,)`` where the samples lie on the grid, in steps (0 is ``x₀``, ``t`` is
            ``x_t``), increasing.
        values: ``(K, n)`` the recorded samples (recovered from the grid values).
        read: ``(m, T)`` the values of a grid trajectory ``x_1..x_T`` at the ``m`` samples
            after ``x₀`` (a cubic spline through the grid values).
        rate_hz: the recording's sampling rate [Hz] (``None`` when not recorded).
    """

    positions: Array
    values: Array
    read: Array
    rate_hz: float | None

    @property
    def count(self) -> int:
        """The samples after ``x₀`` (the fitted ones; ``x₀`` is the fixed start)."""
        return int(self.read.shape[0])

    @property
    def compared(self) -> int:
        """The values compared: ``count·n``."""
        return self.count * int(self.values.shape[1])

    #: no timing is fitted (the samples' positions are the import's)
    timing_parameters = 0

    def residual(self, x: Array, prefix: Array | None = None) -> Array:
        """``(m, n)`` the trajectory ``x`` ``(T, n)`` minus the recording, at its samples
        (``prefix``: not needed, the samples compared lie after ``x₀``)."""
        out: Array = self.read @ x - self.values[self.values.shape[0] - self.count :]
        return out

    def apply(self, d: Array) -> Array:
        """``(m, n, p)`` a derivative ``d`` ``(T, n, p)`` of the grid trajectory at the samples."""
        return np.asarray(np.einsum("mt,tjp->mjp", self.read, d))

    def project(self, whitened: Array, x: Array, prefix: Array, whiten: Array) -> Array:
        """``whitened`` itself: no timing to project out (:meth:`TimedSamples.project`)."""
        return whitened


def recorded_samples(
    demo: Demonstration, timing: str = "fit"
) -> RecordedSamples | TimedSamples | None:
    """The recorded samples of ``demo`` at their recorder times when the import kept them
    (``metadata["recording"]["timed"]``: the timing is fitted, :mod:`.timing`); else when it
    was imported from a recording sparser than its grid or resampled to more steps, its
    samples recovered from the grid; else ``None`` (also when the grid values are not the
    interpolation of any samples, e.g. noise was added after). ``timing``
    (:attr:`~ikkt.learning.robust.RobustOptions.timing`): ``"import"`` ignores the timed
    samples, ``"onset"`` fits the onset only.

    The timed samples are used only while the grid values are the import's (their digest
    matches): a demonstration smoothed, resampled or edited after the import is compared on
    its grid."""
    meta = demo.metadata.get("recording")
    timed = meta.get("timed") if isinstance(meta, Mapping) else None
    if (
        timing != "import"
        and isinstance(timed, Mapping)
        and timed.get("grid_digest") == grid_digest(demo.x)
    ):
        return _timed(demo, timed, timing == "fit")
    if not isinstance(meta, Mapping) or meta.get("method") not in ("linear", "cubic"):
        return None
    T = demo.T
    pos = sample_positions(meta, T)
    if pos is None or pos.size - 1 >= T or pos.size < 2:
        return None
    grid = np.arange(1, T + 1, dtype=np.float64)
    A = interpolation_matrix(pos, grid, meta["method"])
    q = np.asarray(np.linalg.lstsq(A, demo.x, rcond=None)[0], dtype=np.float64)
    scale = max(1.0, float(np.max(np.abs(demo.x))))
    if not float(np.max(np.abs(A @ q - demo.x))) <= CONSISTENT * scale:
        return None
    after = pos >= 1.0 - 1e-9
    read = interpolation_matrix(grid, pos[after], "cubic")  # linear below 3 grid values
    rate = meta.get("rate_hz")
    return RecordedSamples(pos, q, np.asarray(read), None if rate is None else float(rate))


def sparser_than_grid(demo: Demonstration) -> bool:
    """Whether ``demo`` was interpolated from fewer samples than its grid has (its metadata
    says so, whether or not the samples can be recovered: :func:`ikkt.demos.sampling.sparser`)."""
    return sparser(demo.metadata.get("recording"), demo.T, demo.tau)


def _timed(demo: Demonstration, timed: Mapping, duration: bool) -> TimedSamples:
    """The kept samples of ``metadata["recording"]["timed"]`` (``t_s``, ``q``, ``duration_s``;
    ``filter``: the readings' declared filter, :class:`~ikkt.demos.filters.ReadingFilter`)."""
    k = 1 if demo.prefix is None else int(demo.prefix.shape[0])
    declared = timed.get("filter")
    return timed_samples(
        np.asarray(timed["t_s"], dtype=np.float64),
        np.asarray(timed["q"], dtype=np.float64),
        demo.T,
        k,
        float(timed["duration_s"]),
        duration,
        bool(timed.get("x0_is_sample", True)),
        None if declared is None else ReadingFilter.from_dict(declared),
    )
