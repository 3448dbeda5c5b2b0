"""Rest trimming and the start ``x₀`` of a recording (steps 3 and 4 of :mod:`._convert`).

Both need the recording's noise level: :func:`noise_sigma` estimates it per joint from the
high-frequency content of the samples, so that a sample within the noise of the rest (or of
the task's ``x0``) is told from one that moved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..noise import QUANTIZATION_SIGMA, prediction_errors, quantization_step
from ._base import Array, MotionProblem, Recording, RecordingError
from ._checks import note

#: a joint whose deviation from the rest exceeds this many σ̂ has left the rest (the back-off
#: of the trimming stops at the first sample, going back, where every joint is within it)
REST_SIGMAS = 3.0
#: ``start_tol="auto"``: the first sample is the task's ``x0`` when every joint is within this
#: many σ̂ of it (or within :data:`START_FLOOR`)
START_SIGMAS = 5.0
#: the motion's first sample beyond rest_tol is followed by this many beyond it, with itself
PERSIST = 3
#: a joint leaves the rest by more than rest_tol and this many σ̂ (the difference of two noisy
#: samples has √2 σ: at 3e-4 rad of noise, rest_tol = 1e-3 is 2.4 of those, and noise
#: started the motion in the rest of 1 recording in 16)
ONSET_SIGMAS = 8.0
#: the reference the motion leaves: the median of this many first samples
REF_SAMPLES = 5
#: a rest of at least this many samples (the first half of the leading one) measures the
#: noise (:func:`rest_noise`, :func:`_onset`)
MIN_REST_SPREAD = 10
#: the rest band widens to the rest's own spread when that is this much wider (white noise:
#: within ≈ 25 % of 3 σ̂ at 10 samples)
SPREAD_RATIO = 1.5
#: ``start_tol="auto"``: offsets this small are always taken as the task's ``x0``
START_FLOOR = 1e-6
#: the noise band never goes below this [rad or m] (rounding of noise-free files)
BAND_FLOOR = 1e-9
#: difference orders of :func:`noise_sigma` (the smaller estimate wins)
ORDERS = (4, 6)
#: fewer differences per joint than this: one σ̂ pooled over the joints
MIN_PER_JOINT = 30


def noise_sigma(
    q: Array, times: Array | None = None, *, encoder_step: Array | None = None
) -> Array:
    """``(n,)`` noise σ̂ per joint of the samples ``q`` ``(K, n)`` [rad or m].

    For white noise of σ, ``Δ^m q`` has standard deviation ``√C(2m, m)·σ``, while a smooth
    motion's ``Δ^m q`` shrinks like ``step^m``: the robust scale ``1.4826·median|Δ^m q|`` divided
    by ``√C(2m, m)`` estimates σ, and the median ignores the few kinks of a motion (a stop, a
    contact). Of the 4th- and 6th-difference estimates the smaller is taken (the 6th is less
    inflated by fast motion at low rates). Per joint when there are at least
    :data:`MIN_PER_JOINT` differences, else pooled; zeros where there are too few samples.
    Readings quantised by the encoder (:func:`~ikkt.demos.noise.quantization_step`) are off
    by up to half a step even where the differences vanish (a joint at rest reads the same
    count again and again): σ̂ is at least ``step/√12`` there. With the samples' ``times``
    (read at uneven stamps), also the scale of their cubic-prediction errors at those times
    (:func:`~ikkt.demos.noise.prediction_errors`, which the motion does not inflate there).
    ``encoder_step``: ``quantization_step(q)`` when the caller has it (computed otherwise).
    """
    K, n = q.shape
    best = np.full(n, np.inf)
    for m in ORDERS:
        if K <= m:
            continue
        best = np.minimum(best, difference_sigma(q, m, pooled=K - m < MIN_PER_JOINT))
    if times is not None and K > 4:
        e = np.abs(prediction_errors(times, q))
        pooled = K - 4 < MIN_PER_JOINT
        best = np.minimum(best, 1.4826 * (np.median(e) if pooled else np.median(e, axis=0)))
    out: Array = np.where(np.isfinite(best), best, 0.0)
    qstep = quantization_step(q) if encoder_step is None else encoder_step
    return np.maximum(out, QUANTIZATION_SIGMA * qstep)


def difference_sigma(q: Array, m: int, pooled: bool = False, ticks: Array | None = None) -> Array:
    """``(n,)`` σ̂ of white noise from the ``m``-th differences of ``q`` ``(K, n)``: the robust
    scale ``1.4826·median|Δ^m q|`` over ``√C(2m, m)`` per joint (``pooled``: over all); with
    the samples' ``ticks`` ``(K,)`` (samples lost between them), of consecutive samples only."""
    d = np.abs(np.diff(q, n=m, axis=0))
    if ticks is not None and d.shape[0]:
        whole = ticks[m:] - ticks[:-m] == m
        d = d[whole] if np.any(whole) else d
    med = np.full(q.shape[1], np.median(d)) if pooled else np.median(d, axis=0)
    out: Array = 1.4826 / math.sqrt(math.comb(2 * m, m)) * med
    return out


@dataclass(frozen=True)
class Trim:
    """Where the motion starts and ends, and why."""

    start: int  # index of x₀ (the last leading-rest sample)
    end: int  # index of x_T (the first trailing-rest sample)
    rule: str  # for metadata["recording"]["trim"]


def trim(
    rec: Recording,
    q: Array,
    sigma: Array,
    tol: float,
    horizon: float,
    duration_tol: float,
    notes: list[str] | None = None,
) -> Trim:
    """The motion between the leading and the trailing rest (docs/recordings.md, step 3).

    A recording whose span already equals ``horizon`` (within ``duration_tol``) is not
    trimmed: it has the horizon's duration, and its rest is part of the motion. A recording
    with rest before the motion that still moves at its last sample is said in ``notes``
    (:func:`moving_end`).
    """
    K, src = q.shape[0], rec.source
    span = float(rec.t[-1] - rec.t[0])
    above = np.maximum(tol, ONSET_SIGMAS * sigma)  # rest_tol, but above the noise
    if horizon > 0 and abs(span / horizon - 1) <= duration_tol:
        if notes is not None and (said := no_motion(rec, q, above)) is not None:
            note(notes, said)
        return Trim(0, K - 1, f"kept: the recording spans the horizon T·τ = {horizon:.6g} s")
    band = np.maximum(REST_SIGMAS * sigma, BAND_FLOOR)
    s, e = _onset(q, above, band, src), K - 1 - _onset(q[::-1], above, band, src)
    if e <= s:
        raise RecordingError(
            f"{src}: after trimming rest (rest_tol={tol:g}) fewer than 2 samples remain",
            path=src,
            hint="pass trim_rest=False",
            cli_hint="pass --no-trim",
        )
    if notes is not None and (said := moving_end(rec, q, s, e, above)) is not None:
        note(notes, said)
    noisy = f" and {ONSET_SIGMAS:g} σ̂" if np.any(above > tol) else ""
    rule = (
        f"rest ends where a joint leaves it by more than rest_tol = {tol:g}{noisy}, backed off "
        f"to within {REST_SIGMAS:g} σ̂ (σ̂ ≤ {sci(float(np.max(sigma)))})"
    )
    return Trim(s, e, rule)


def moving_end(rec: Recording, q: Array, s: int, e: int, above: Array) -> str | None:
    """The sentence for a recording that rests before its motion (``s`` ≥ 1 rest samples)
    but not after it (``e`` its last sample) and still moves there: a joint moved by more
    than the onset threshold ``above`` over its last :data:`REF_SAMPLES` samples — a
    recorder stopped before the motion ended, whose last sample the import takes as ``x_T``
    (where a place or reach term sits); else ``None``."""
    moved = moving_at_end(rec, q, e, above) if s >= 1 else None
    if moved is None:
        return None
    return (
        f"{rec.source}: the recording ends while the robot moves ({moved}) after {s} samples "
        "of rest before the motion and none after it: stopped before the motion ended? Its last "
        "sample is taken as x_T, the motion's end, where the task's final terms are "
        "compared, and time scaling or an own horizon cannot restore the rest of it; "
        "import a recording of the whole motion, rest after it included"
    )


def no_motion(rec: Recording, q: Array, above: Array) -> str | None:
    """The sentence for a recording in which no joint leaves its first samples (the median of
    :data:`REF_SAMPLES`) by more than ``above`` (per joint: rest_tol and the noise), kept
    whole because it spans the horizon (trimming one refuses it), else ``None``."""
    moved = np.max(np.abs(q - np.median(q[:REF_SAMPLES], axis=0)), axis=0)
    if np.any(moved > above):
        return None
    lo, hi = float(np.min(above)), float(np.max(above))
    limit = f"{lo:.2g}" if f"{lo:.2g}" == f"{hi:.2g}" else f"{lo:.2g}–{hi:.2g}"
    return (
        f"{rec.source}: the recording holds no motion: no joint moves by more than "
        f"{float(np.max(moved)):.2g} from its first samples (the rest threshold: {limit}, "
        f"rest_tol or {ONSET_SIGMAS:g} σ̂ of the noise); the robot stood still while it was "
        "recorded (started or stopped at the wrong time, another recording's file?), and no θ "
        "makes that this task's motion: leave it out"
    )


def moving_at_end(rec: Recording, q: Array, e: int, above: Array) -> str | None:
    """How the robot still moves at the last sample of a recording without rest after its
    motion (``e``, the motion's last sample, is the recording's): "a joint moved by X in its
    last S s" when a joint moved by more than ``above`` over its last :data:`REF_SAMPLES`
    samples, else ``None``."""
    K = q.shape[0]
    if e < K - 1 or K <= REF_SAMPLES:
        return None
    moved = np.abs(q[-1] - q[-REF_SAMPLES])
    if not np.any(moved > above):
        return None
    span = float(rec.t[-1] - rec.t[-REF_SAMPLES])
    return f"a joint moved by {float(np.max(moved)):.3g} in its last {span:.3g} s"


def _onset(q: Array, tol: Array, band: Array, src: str) -> int:
    """Index of the last rest sample before the motion (the rest is ``q``'s first sample).

    The motion starts at the first sample that leaves the first samples (the median of
    :data:`REF_SAMPLES`: one glitchy first sample is no reference) by more than ``tol`` (per
    joint: ``rest_tol``, or :data:`ONSET_SIGMAS` σ̂ when that is more) and stays
    out for :data:`PERSIST` samples (or, when none does, at the first that leaves it); from
    there the start moves back while any joint is outside ``band`` of the rest value (the
    median of the first half of the samples before that point: the rest with less noise than
    one sample), so a smooth start from rest that stays below ``tol`` for a while is kept.
    When the first half of the rest (at least :data:`MIN_REST_SPREAD` samples) spreads more
    than :data:`SPREAD_RATIO` times that band, the band is its spread: the differences' σ̂
    sees only the noise's high frequencies, and correlated noise is mostly low (noise through
    a 20 Hz low-pass at 500 Hz: the start walked back 0.15 s into the rest, and θ was lost).
    """
    ref = np.median(q[:REF_SAMPLES], axis=0)  # one glitchy first sample is no reference
    out = np.any(np.abs(q - ref) > tol, axis=1)
    # a motion stays out: noise that strays past tol for a sample or two is not its start
    # (noise of 2e-4 rad through a low-pass at 100 Hz did, 0.4 s before the motion)
    held = out.copy()
    for lag in range(1, PERSIST):
        held[:-lag] &= out[lag:]
    moving = np.flatnonzero(held) if np.any(held) else np.flatnonzero(out)
    if not moving.size:
        raise RecordingError(
            f"{src}: no joint moves by more than rest_tol={float(np.min(tol)):g}"
            + (
                f" (and {ONSET_SIGMAS:g} σ̂ of its noise, up to {float(np.max(tol)):.2g})"
                if np.max(tol) > np.min(tol)
                else ""
            )
            + "; the recording holds no motion",
            path=src,
            hint="lower rest_tol, or pass trim_rest=False to keep it as it is",
            cli_hint="lower --rest-tol, or pass --no-trim to keep it as it is",
        )
    first = int(moving[0])
    head = q[: max(1, first // 2)]
    rest = np.median(head, axis=0)
    if head.shape[0] >= MIN_REST_SPREAD:  # correlated noise: the rest's spread, not σ̂'s
        spread = REST_SIGMAS * np.std(head, axis=0, ddof=1)
        band = np.where(spread > SPREAD_RATIO * band, spread, band)
    s = max(first - 1, 0)
    while s > 0 and np.any(np.abs(q[s] - rest) > band):
        s -= 1
    return s


def snap_tolerance(
    start_tol: float | str, sigma: Array, n: int = 1, step: Array | None = None
) -> Array:
    """``(n,)`` largest offset per joint of a start taken as the task's ``x0``.

    ``auto``: :data:`START_SIGMAS` standard errors of the start, at least :data:`START_FLOOR`:
    ``σ̂/√n`` for a start that is the mean of ``n`` rest samples, but not below the
    encoder's quantisation ``step/√12`` (a joint at rest reads the same count throughout:
    that error does not average out)."""
    if start_tol == "auto":
        err = sigma / np.sqrt(max(n, 1))
        if step is not None:
            err = np.maximum(err, QUANTIZATION_SIGMA * step)
        return np.maximum(START_SIGMAS * err, START_FLOOR)
    return np.full(sigma.shape, float(start_tol))


def rest_head(s: int) -> int:
    """How many of the leading rest's first samples make the start after ``s`` ≥ 1 rest
    samples (the first half of the rest: the last rest samples can already lie inside a
    slow start)."""
    return (s + 2) // 2


def rest_mean(q: Array, s: int) -> Array:
    """The mean of the leading rest's first :func:`rest_head` samples, per joint; a joint
    that reads one value throughout them keeps it bit for bit (no rounding of the sum)."""
    head = q[: rest_head(s)]
    out: Array = np.where(np.all(head == head[0], axis=0), head[0], head.mean(axis=0))
    return out


def start_rule(
    rec: Recording,
    q: Array,
    s: int,
    problem: MotionProblem,
    includes_start: bool | str,
    step: float,
    start_tol: float | str,
    sigma: Array,
    rest_tol: float,
    encoder_step: Array | None = None,
) -> tuple[str, bool]:
    """``(rule, snapped)``: which sample is ``x₀`` (docs/recordings.md, step 4) and whether it
    is replaced by the task's ``x0`` (its offset is sensor noise).

    After leading rest the start is the mean of the rest's first half, so its offset from
    the task's ``x0`` is judged against that mean's standard error: a robot that rests
    1e-4 rad from its commanded start (a controller's steady-state error, a calibration
    offset) is told from one at the start with 1e-4 rad of noise. Snapped to the task's
    ``x0``, a rest 2e-4 rad off put θ 17–19 % off (median of 5 draws, up to 55 %; χ²/dof ≈ 4)
    on the padded workflow task at 100 and 500 Hz; as its own start, 3.1 / 0.5 %.
    ``encoder_step``: ``quantization_step(q)`` when the caller has it."""
    if includes_start is True:
        return "first sample is x0 (includes_start=True)", False
    if includes_start is False:
        return "x1 after problem.x0", False
    n = rest_head(s) if s > 0 else 1
    start = rest_mean(q, s) if s > 0 else q[s]
    off = np.abs(start - problem.x0)
    d0 = float(np.max(off))
    which = f"the leading rest's mean of {n} samples" if s > 0 else "first sample"
    qstep = quantization_step(q) if encoder_step is None else encoder_step
    tol = snap_tolerance(start_tol, sigma, n, qstep)
    within = bool(np.all(off <= tol))
    exact = d0 <= (START_FLOOR if start_tol == "auto" else float(start_tol))
    if s == 0 and not exact:
        first_step = float(np.max(np.abs(q[1] - q[0])))
        ikkt_csv = abs(rec.t_start - step) <= 0.25 * step  # ikkt's own CSV: time 0 is x₀'s
        if ikkt_csv and d0 <= 3 * first_step + rest_tol:
            return "x1 after problem.x0", False
    if within:
        return _snapped(which, d0, start_tol, sigma, float(np.max(tol))), True
    return ("last rest sample is x0" if s > 0 else "first sample is x0"), False


def _snapped(which: str, d0: float, start_tol: float | str, sigma: Array, tol: float) -> str:
    if d0 == 0:
        return f"task's x0 ({which} equals it)"
    if start_tol != "auto":
        return f"task's x0 ({which} within {float(start_tol):g} of it)"
    if d0 <= START_FLOOR:
        return f"task's x0 ({which} within {sci(d0)} of it)"
    return (
        f"task's x0 ({which} within {sci(d0)} of it: sensor noise σ̂ ≈ {sci(np.max(sigma))}, "
        f"tolerance {sci(tol)})"
    )


def sci(v: float) -> str:
    """``v`` with two significant digits, as ``2.1e-4`` (no exponent padding)."""
    m, _, e = f"{float(v):.1e}".partition("e")
    return f"{m.removesuffix('.0')}e{int(e)}"


#: the difference order of :func:`rest_noise`'s white-scaled σ̂ of the rest
REST_ORDER = 4


def rest_noise(q: Array, s: int, ticks: Array | None = None) -> dict | None:
    """The noise as the leading rest shows it, without a model: per joint the standard
    deviation and the lag-1 autocorrelation of the first :func:`rest_head` samples of the
    ``s`` ≥ 1 rest samples about their mean (``metadata["recording"]["rest_noise"]``), or
    ``None`` below :data:`MIN_REST_SPREAD` samples. White noise has lag-1 ≈ 0; filtered
    readings (a driver's low-pass) far more; an encoder at rest repeats one count (standard
    deviation 0, lag-1 0). ``differences``: the robust σ̂ of its 4th differences, scaled as
    for white noise (robust learning tells white noise after a declared filter from the
    filter's own by it: no motion in them). With the samples' ``ticks`` (samples lost), the
    lag-1 products and the differences are of consecutive samples only."""
    n = rest_head(s) if s > 0 else 0
    if n < MIN_REST_SPREAD:
        return None
    e = q[:n] - rest_mean(q, s)  # exactly 0 on a joint that reads one value
    den = np.sum(e * e, axis=0)
    pairs = np.ones(n - 1, dtype=bool) if ticks is None else np.diff(ticks[:n]) == 1
    num = np.sum((e[1:] * e[:-1])[pairs], axis=0) * (n - 1) / max(int(np.sum(pairs)), 1)
    lag = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    head = None if ticks is None else ticks[:n]
    return {
        "samples": n,
        "sigma": [float(v) for v in np.sqrt(den / (n - 1))],
        "lag1": [float(v) for v in lag],
        "differences": {  # the noise's high frequencies, no motion in them
            "order": REST_ORDER,
            "count": n - REST_ORDER,
            "sigma": [float(v) for v in difference_sigma(q[:n], REST_ORDER, ticks=head)],
        },
    }


def noise_facts(
    q: Array,
    s: int,
    sigma: Array,
    trimmed: bool,
    ticks: Array | None = None,
    encoder_step: Array | None = None,
) -> dict:
    """The noise entries of ``metadata["recording"]``: ``noise_sigma`` (σ̂ per joint),
    ``encoder_step`` (an encoder's step per joint where the readings are whole counts, 0
    elsewhere: :func:`~ikkt.demos.noise.quantization_step`) and ``rest_noise``
    (:func:`rest_noise`, when leading rest was trimmed; ``ticks``: the samples' on the
    recorder's clock when it lost some)."""
    return {
        "noise_sigma": [float(v) for v in sigma],
        "encoder_step": [
            float(v) for v in (quantization_step(q) if encoder_step is None else encoder_step)
        ],
        "rest_noise": rest_noise(q, s, ticks) if trimmed else None,
    }
