"""The filter a recorder applied to its readings, declared so that learning can model it.

Robot drivers low-pass their joint positions, motion-capture pipelines smooth their markers
with a zero-phase Butterworth filter: the readings are then the *filtered motion* plus noise,
and no noise model undoes that — a fit that compares the unfiltered motion with them warps θ
and the timing onto the filter's lag and smoothing (a first-order low-pass at 20 Hz biased θ
by 20–28 %, a 2nd-order Butterworth by ≈ 100 %, docs/sensor-models.json). The filter is
linear, so when it is known the fitted motion is read through it (robust learning's
:class:`~ikkt.learning.robust.timing.TimedSamples`) and the comparison is exact again.

:class:`ReadingFilter` is that declaration: a first-order low-pass (``"lowpass"``, the
exact discretisation ``y_i = a·y_{i−1} + (1 − a)·x_i`` with ``a = exp(−2π f_c/f_s)`` that
drivers run) or a Butterworth filter (``"butterworth"``, :func:`scipy.signal.butter` of the
given order; ``zero_phase``: run forwards and backwards, :func:`scipy.signal.filtfilt`, as
offline smoothing does), at the recording's rate or its own (``rate_hz``: a driver that
filters at 1 kHz and publishes at 100 Hz). Text form (:meth:`ReadingFilter.parse`,
``ikkt import --filter``): ``lowpass:20``, ``butter2:20``, ``butter4:6:zero-phase``,
``lowpass:20:rate=1000``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..checks import ordinal
from ..errors import InvalidInputError

Array = NDArray[np.float64]
Kind = Literal["lowpass", "butterworth"]
#: the highest Butterworth order accepted
MAX_ORDER = 8
#: a filter's transient has decayed below this share of its start after :meth:`settle` samples
SETTLED = 1e-10
#: :meth:`ReadingFilter.span`: the step response is this close to the step
SPAN_SHARE = 0.01
GRAMMAR = (
    "KIND:CUTOFF_HZ[:zero-phase][:rate=HZ] with KIND lowpass (first order) or butterN "
    "(Butterworth of order N), e.g. lowpass:20, butter2:20, butter4:6:zero-phase"
)


@dataclass(frozen=True)
class ReadingFilter:
    """A linear filter the recorder applied to every joint's readings.

    Attributes:
        kind: ``"lowpass"`` (first order) or ``"butterworth"``.
        cutoff_hz: the cutoff frequency [Hz].
        order: the Butterworth order (1 for ``"lowpass"``).
        zero_phase: forwards and backwards (offline smoothing; the order is applied twice).
        rate_hz: the rate the filter ran at [Hz]; ``None``: the recording's (filled in by
            the import).

    Raises:
        InvalidInputError: an unknown kind, a cutoff that is not a positive number or not
            below half the rate (Butterworth), an order outside 1…:data:`MAX_ORDER`.
    """

    kind: Kind
    cutoff_hz: float
    order: int = 1
    zero_phase: bool = False
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("lowpass", "butterworth"):
            raise InvalidInputError(
                f"reading filter: unknown kind {self.kind!r}; expected lowpass or butterworth"
            )
        for what, v in (("cutoff", self.cutoff_hz), ("rate", self.rate_hz)):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidInputError(
                    f"reading filter: the {what} must be a positive number [Hz], got {v!r}"
                )
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)):
            raise InvalidInputError(
                f"reading filter: the order must be an integer, got {self.order!r}"
            )
        if not 1 <= self.order <= MAX_ORDER or (self.kind == "lowpass" and self.order != 1):
            raise InvalidInputError(
                f"reading filter: order {self.order} for {self.kind}; a lowpass is of order 1, "
                f"a Butterworth filter of order 1…{MAX_ORDER}"
            )
        nyquist = self.rate_hz is not None and not self.cutoff_hz < 0.5 * self.rate_hz
        if nyquist and self.kind == "butterworth":  # the lowpass's a = exp(−2π f_c/f_s) is any
            raise InvalidInputError(
                f"reading filter {self.spec}: the cutoff {self.cutoff_hz:g} Hz is not below half "
                f"the rate {self.rate_hz:g} Hz (a discrete filter has no frequency above it)",
                hint="give the rate the filter ran at (rate=HZ) or a lower cutoff",
            )

    @classmethod
    def parse(cls, spec: str) -> ReadingFilter:
        """The filter of the text form (module docstring): ``lowpass:20``,
        ``butter4:6:zero-phase``, ``lowpass:20:rate=1000``."""
        parts = [p.strip() for p in str(spec).strip().split(":")]
        if len(parts) < 2:
            raise InvalidInputError(f"reading filter {spec!r}: expected {GRAMMAR}")
        head = parts[0].lower()
        if head == "lowpass":
            kind, order = "lowpass", 1
        elif head.startswith("butter") and head[6:].isdigit():
            kind, order = "butterworth", int(head[6:])
        else:
            raise InvalidInputError(
                f"reading filter {spec!r}: unknown kind {parts[0]!r}; expected {GRAMMAR}"
            )
        cutoff = _hz(parts[1], spec)
        zero_phase, rate = False, None
        for p in parts[2:]:
            if p.lower() in ("zero-phase", "zerophase", "filtfilt"):
                zero_phase = True
            elif p.lower().startswith("rate="):
                rate = _hz(p[5:], spec)
            else:
                raise InvalidInputError(
                    f"reading filter {spec!r}: unknown part {p!r}; expected {GRAMMAR}"
                )
        return cls(kind, cutoff, order, zero_phase, rate)  # type: ignore[arg-type]

    @property
    def spec(self) -> str:
        """The text form (:meth:`parse` reads it back)."""
        head = "lowpass" if self.kind == "lowpass" else f"butter{self.order}"
        out = f"{head}:{self.cutoff_hz:g}"
        if self.zero_phase:
            out += ":zero-phase"
        if self.rate_hz is not None:
            out += f":rate={self.rate_hz:g}"
        return out

    def describe(self) -> str:
        """In words, for reports: ``2nd-order Butterworth low-pass at 20 Hz (zero-phase)``."""
        if self.kind == "lowpass":
            what = "first-order low-pass"
        else:
            what = f"{ordinal(self.order)}-order Butterworth low-pass"
        out = f"{what} at {self.cutoff_hz:g} Hz"
        extra = ["zero-phase"] if self.zero_phase else []
        if self.rate_hz is not None:
            extra.append(f"run at {self.rate_hz:g} Hz")
        return out + (f" ({', '.join(extra)})" if extra else "")

    def at_rate(self, rate_hz: float) -> ReadingFilter:
        """This filter with its rate, when none was given, ``rate_hz`` (checked)."""
        return self if self.rate_hz is not None else replace(self, rate_hz=float(rate_hz))

    def coefficients(self) -> tuple[Array, Array]:
        """``(b, a)`` of the discrete filter at :attr:`rate_hz` (designed once: robust
        learning filters at every evaluation, and the design costs more than the filtering)."""
        return self._ba

    @cached_property
    def _ba(self) -> tuple[Array, Array]:
        rate = self._rate()
        if self.kind == "lowpass":
            a = math.exp(-2.0 * math.pi * self.cutoff_hz / rate)
            return np.array([1.0 - a]), np.array([1.0, -a])
        from scipy.signal import butter

        b, a = butter(self.order, self.cutoff_hz, fs=rate)
        return np.asarray(b, dtype=np.float64), np.asarray(a, dtype=np.float64)

    def settle(self) -> int:
        """Samples after which the filter's transient has decayed below :data:`SETTLED` (its
        slowest pole's): the rest the filtered motion needs around it to start and end at
        steady state."""
        return self._settle

    @cached_property
    def _settle(self) -> int:
        _, a = self.coefficients()
        r = float(np.max(np.abs(np.roots(a)))) if a.size > 1 else 0.0
        n = math.ceil(math.log(SETTLED) / math.log(r)) if 0.0 < r < 1.0 else 1
        return n + self.order

    def span(self) -> float:
        """How far [s] the filter moves a sudden step of the readings: until its step response
        stays within :data:`SPAN_SHARE` of the step (zero-phase: on each side of it). The
        import's rest trimming sees the filtered readings, whose onset and end lie that much
        off the motion's."""
        n = self.settle()
        step = np.concatenate([np.zeros(n), np.ones(n + 1)])
        y = self.apply(step)[n:]  # from the step on (zero-phase: symmetric about it)
        off = np.flatnonzero(np.abs(y - 1.0) > SPAN_SHARE)
        return float((off[-1] + 1) if off.size else 0) / self._rate()

    def apply(self, x: Array) -> Array:
        """``x`` ``(G, ...)`` sampled at :attr:`rate_hz` along its first axis, filtered, at
        steady state at its ends (the filter ran long before on the first value, and, zero-phase,
        long after on the last): linear in ``x``, so values and derivatives alike."""
        from scipy.signal import filtfilt, lfilter, lfilter_zi

        b, a = self.coefficients()
        x = np.asarray(x, dtype=np.float64)
        if self.zero_phase:
            return np.asarray(filtfilt(b, a, x, axis=0, padtype=None))
        zi = lfilter_zi(b, a).reshape((-1,) + (1,) * (x.ndim - 1)) * x[:1]
        return np.asarray(lfilter(b, a, x, axis=0, zi=zi)[0])

    def noise_correlation(self, lags: int, interval_s: float | None = None) -> Array:
        """``(lags + 1,)`` the autocorrelation ``ρ_0 = 1 … ρ_lags`` of white noise through this
        filter, read every ``interval_s`` seconds (default: each of its samples; a recorder
        slower than the filter reads every ``round(interval·rate)``-th)."""
        every = 1 if interval_s is None else max(1, round(interval_s * self._rate()))
        n = self.settle() + every * lags + 1
        # the impulse response: at rest on 0 before the impulse (zero-phase: also after it)
        delta = np.zeros(2 * n + 1 if self.zero_phase else n + 1)
        delta[n if self.zero_phase else 1] = 1.0
        h = self.apply(delta)
        r = np.array([h[: h.size - k * every] @ h[k * every :] for k in range(lags + 1)])
        return np.asarray(r / r[0], dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly (:meth:`from_dict` reads it back)."""
        return {
            "kind": self.kind,
            "cutoff_hz": self.cutoff_hz,
            "order": self.order,
            "zero_phase": self.zero_phase,
            "rate_hz": self.rate_hz,
            "spec": self.spec,
        }

    @classmethod
    def from_dict(cls, d: Any) -> ReadingFilter:
        """The filter of :meth:`to_dict`'s form."""
        if not isinstance(d, dict):
            raise InvalidInputError(f"reading filter: expected a mapping, got {type(d).__name__}")
        rate = d.get("rate_hz")
        return cls(
            d.get("kind", ""),
            float(d.get("cutoff_hz", float("nan"))),
            int(d.get("order", 1)),
            bool(d.get("zero_phase", False)),
            None if rate is None else float(rate),
        )

    def _rate(self) -> float:
        if self.rate_hz is None:
            raise InvalidInputError(
                f"reading filter {self.spec}: no rate; give rate=HZ or declare it at import, "
                "which takes the recording's"
            )
        return float(self.rate_hz)


def predictor(rho: Array, order: int) -> tuple[list[Array], Array]:
    """The best linear predictors of a stationary series from its autocorrelation ``rho``
    ``(≥ order + 1, ...)`` (Levinson–Durbin, per trailing column): for each order
    ``j = 1 … order`` the coefficients ``(j, ...)`` predicting a value from the ``j`` before it
    (nearest first), and ``(order + 1, ...)`` the prediction errors' variances relative to
    the series' (1 for order 0). ``(x_i − Σ_k φ_k x_{i−k})/√v`` with order ``min(i, order)``
    whitens an AR(order) series exactly and any other to its variance."""
    rho = np.asarray(rho, dtype=np.float64)
    phis: list[Array] = []
    v = [np.ones(rho.shape[1:])]
    phi = np.zeros((0, *rho.shape[1:]))
    for j in range(1, order + 1):
        k = (rho[j] - np.sum(phi * rho[j - 1 : 0 : -1], axis=0)) / v[-1]
        phi = np.concatenate([phi - k * phi[::-1], k[None]])
        phis.append(phi)
        v.append(np.maximum(v[-1] * (1.0 - k * k), 1e-12))
    return phis, np.array(v)


def reading_filter(value: ReadingFilter | str | None) -> ReadingFilter | None:
    """``value`` as a :class:`ReadingFilter` (its text form parsed), or ``None``."""
    if value is None or isinstance(value, ReadingFilter):
        return value
    if isinstance(value, str):
        return ReadingFilter.parse(value)
    raise InvalidInputError(
        f"reading filter: expected a ReadingFilter or its text ({GRAMMAR}), "
        f"got {type(value).__name__}"
    )


def _hz(text: str, spec: str) -> float:
    t = text.strip()
    t = t[:-2] if t.lower().endswith("hz") else t
    try:
        v = float(t)
    except ValueError:
        raise InvalidInputError(
            f"reading filter {spec!r}: {text!r} is not a frequency in Hz; expected {GRAMMAR}"
        ) from None
    if not (math.isfinite(v) and v > 0):
        raise InvalidInputError(
            f"reading filter {spec!r}: a frequency must be positive, got {text!r}"
        )
    return v
