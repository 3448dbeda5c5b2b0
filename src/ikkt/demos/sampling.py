"""Where a demonstration's values were sampled, from its ``metadata["recording"]``.

A demonstration interpolated from fewer samples than its grid has (a recording sparser than
the task's grid, :func:`ikkt.demos.recordings.to_demonstration`; a demonstration resampled to a
larger ``T``, :meth:`ikkt.Demonstration.resample`) records where those samples lie on its grid
(``sample_steps``, in steps: 0 is ``x₀``, ``t`` is ``x_t``) and how it was interpolated
(``method``). Robust learning measures the noise and the misfit at them
(:mod:`ikkt.learning.robust.samples`).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def sample_positions(meta: Mapping[str, Any], T: int) -> Array | None:
    """Where the recording's kept samples lie on a grid of ``T`` steps: its ``sample_steps``
    (imports since this release), else for uniform timing the kept samples spread evenly
    over the horizon (the import maps the first kept sample to ``x₀`` and the last to
    ``x_T``); ``None`` when unknown (stamped timing of an older import)."""
    if "sample_steps" in meta:
        return np.asarray(meta["sample_steps"], dtype=np.float64)
    keys = ("samples", "trimmed_start", "trimmed_end", "start", "timing")
    if any(k not in meta for k in keys) or meta["timing"] != "uniform":
        return None
    kept = int(meta["samples"]) - int(meta["trimmed_start"]) - int(meta["trimmed_end"])
    kept += 1 if str(meta["start"]).startswith("x1 after") else 0
    return np.linspace(0.0, float(T), kept) if kept >= 2 else None


def sparser(meta: Any, T: int, tau: float | None) -> bool:
    """Whether ``meta`` (a ``metadata["recording"]``) describes fewer samples than a grid of
    ``T`` steps of ``tau`` seconds has (whether or not the samples can be recovered)."""
    if not isinstance(meta, Mapping):
        return False
    pos = sample_positions(meta, T)
    if pos is not None:
        return bool(pos.size - 1 < T)
    rate, scale = meta.get("rate_hz"), meta.get("time_scale")
    if rate is None or scale is None or tau is None:
        return False
    return bool(float(rate) * float(tau) / float(scale) < 1.0 - 1e-9)


def upsampled_recording(
    meta: Any, T_rec: int, T: int, tau_rec: float | None, start_known: bool
) -> dict[str, Any] | None:
    """``metadata["recording"]`` of a demonstration of ``T_rec`` steps of ``tau_rec`` seconds
    resampled by linear interpolation to ``T > T_rec`` steps (:meth:`ikkt.Demonstration.resample`;
    ``start_known``: with its ``x₀`` at time 0, else its ``x_1`` there); ``None``: nothing to
    record.

    Its values become the samples of the new grid (``method = "linear"``, ``sample_steps``
    where they land; without a record also ``source``, ``samples`` and ``rate_hz``). Values
    that were themselves interpolated from sparser samples keep their record: interpolated
    twice, those samples are not recovered, and their ``sample_steps`` (moved onto the new
    grid) say that they are sparser than it.
    """
    if start_known:  # x_t (t = 0…T_rec) at t/T_rec of the duration
        steps = np.arange(T_rec + 1.0)

        def to_new(p: Array) -> Array:
            return p * T / T_rec

    elif T_rec >= 2:  # x_t (t = 1…T_rec) at (t − 1)/(T_rec − 1) of it
        steps = np.arange(1.0, T_rec + 1)

        def to_new(p: Array) -> Array:
            return 1 + (p - 1) * (T - 1) / (T_rec - 1)

    else:
        return None
    old = dict(meta) if isinstance(meta, Mapping) else {}
    pos = sample_positions(old, T_rec) if old else None
    if pos is not None and pos.size - 1 < T_rec:
        return {**old, "sample_steps": [float(v) for v in to_new(pos)]}
    if pos is None and sparser(old, T_rec, tau_rec):
        return old
    return {
        "source": "Demonstration.resample",
        "samples": int(steps.size),
        "rate_hz": None if tau_rec is None else 1.0 / tau_rec,
        **old,  # an import's record stays (its source, rate, …)
        "method": "linear",
        "sample_steps": [float(v) for v in to_new(steps)],
    }


def grid_digest(x: Array) -> str:
    """A digest of grid values ``x`` (their float64 bytes): a record made for them (the
    import's ``timed`` samples) is used only while the values are the same."""
    data = np.ascontiguousarray(np.asarray(x, dtype=np.float64)).tobytes()
    return hashlib.sha1(data, usedforsecurity=False).hexdigest()[:16]
