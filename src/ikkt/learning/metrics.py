"""Comparing parameter vectors: θ normalised to Σ = 1 and relative errors against a truth."""

from __future__ import annotations

from collections.abc import Mapping, Sequence


def normalised(theta: Mapping[str, float], names: Sequence[str]) -> dict[str, float]:
    """``theta`` restricted to ``names`` and scaled to sum 1 over them (all 0 if the sum is 0)."""
    total = sum(float(theta[k]) for k in names)
    return {k: (float(theta[k]) / total if total > 0 else 0.0) for k in names}


def fill_weights(theta: Mapping[str, float], names: Sequence[str]) -> dict[str, float]:
    """``theta`` with the parameters ``names`` set to the mean of the other positive weights
    (unchanged when ``names`` is empty or no other weight is positive)."""
    others = [float(v) for k, v in theta.items() if k not in names and v > 0]
    if not names or not others:
        return dict(theta)
    fill = sum(others) / len(others)
    return {k: (fill if k in names else float(v)) for k, v in theta.items()}


def relative_error(
    estimate: Mapping[str, float],
    truth: Mapping[str, float],
    names: Sequence[str] | None = None,
) -> dict[str, float]:
    """Per-parameter relative error ``|θ̂_j − θ*_j|/θ*_j``, both normalised to sum 1 over ``names``.

    Args:
        estimate: θ̂ by name.
        truth: θ* by name.
        names: the parameters to compare (default: all of ``truth``'s), e.g. the identifiable
            ones (``result.theta_identifiable()``'s keys).
    """
    keys = list(names if names is not None else truth.keys())
    e, t = normalised(estimate, keys), normalised(truth, keys)
    return {k: abs(e[k] - t[k]) / t[k] for k in keys}


def max_relative_error(
    estimate: Mapping[str, float],
    truth: Mapping[str, float],
    names: Sequence[str] | None = None,
) -> float:
    """Largest :func:`relative_error` over ``names`` (0 for no names)."""
    return max(relative_error(estimate, truth, names).values(), default=0.0)
