"""Small spatial-algebra helpers shared by the robot kinematics and the features."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def skew(v: Array) -> Array:
    """``(..., 3, 3)`` cross-product matrices of ``(..., 3)`` vectors: ``[v]× w = v × w``."""
    s = np.zeros((*v.shape[:-1], 3, 3))
    s[..., 0, 1], s[..., 0, 2] = -v[..., 2], v[..., 1]
    s[..., 1, 0], s[..., 1, 2] = v[..., 2], -v[..., 0]
    s[..., 2, 0], s[..., 2, 1] = -v[..., 1], v[..., 0]
    return s


def rotation_defect(rot: Array, tol: float) -> str | None:
    """Why the ``(3, 3)`` matrix ``rot`` is not a rotation (``None`` when it is one): not
    orthonormal (``RᵀR`` farther than ``tol`` from ``I``), or a reflection (``det = −1``: an
    orthonormal frame that is left-handed)."""
    err = float(np.abs(rot.T @ rot - np.eye(3)).max())
    if err > tol:
        return f"RᵀR deviates from I by {err:.2g}"
    det = float(np.linalg.det(rot))
    if det <= 0:
        return (
            f"it is orthonormal but det R = {det:.3g}: a reflection (a left-handed frame, e.g. "
            "one axis flipped), not a rotation; check the axes' handedness (z = x × y)"
        )
    return None


#: below this rotation angle [rad] the coefficients of :func:`log3_jacobians` use their series
_SMALL_ANGLE = 0.1


def _log3_coefficients(theta: Array) -> tuple[Array, Array]:
    """``β(θ) = 1/θ² − cot(θ/2)/(2θ)`` and ``γ(θ) = β′(θ)/θ`` (series below 0.1 rad, where the
    closed forms cancel)."""
    small = theta < _SMALL_ANGLE
    t = np.where(small, 1.0, theta)  # placeholder where the series is used
    cot = 1.0 / np.tan(0.5 * t)
    beta = 1.0 / t**2 - cot / (2.0 * t)
    dbeta = -2.0 / t**3 + cot / (2.0 * t**2) + 1.0 / (4.0 * t * np.sin(0.5 * t) ** 2)
    t2 = theta**2
    beta = np.where(small, 1.0 / 12.0 + t2 / 720.0 + t2**2 / 30240.0 + t2**3 / 1209600.0, beta)
    gamma = np.where(small, 1.0 / 360.0 + t2 / 7560.0 + t2**2 / 201600.0, dbeta / t)
    return beta, gamma


def log3_jacobians(e: Array) -> tuple[Array, Array, Array]:
    """``(nt, 3, 3)`` Jacobians ``J(e) = I + ½[e]× + β(|e|)[e]×²`` of ``log3`` (pinocchio's
    ``Jlog3``: ``d log3(R) = J(log3 R) δ`` for ``R → R exp([δ]×)``) at the rotation vectors
    ``e`` ``(nt, 3)`` (angles below π), with the coefficients ``β`` and ``γ = β′(θ)/θ``
    ``(nt,)`` of its derivative."""
    beta, gamma = _log3_coefficients(np.linalg.norm(e, axis=1))
    s = skew(e)
    jl = np.eye(3) + 0.5 * s + beta[:, None, None] * (s @ s)
    return jl, beta, gamma
