"""What :func:`ikkt.check_jacobians` checks of a term's feature beyond its Jacobian.

Three promises a feature makes that the solver and the learners rely on, and that a wrong
one breaks without an error (the solver converges, a learner returns θ):

* **Declarations.** A feature reads only the frames it declared (``use_frames``) and the
  environment values it declared (its :class:`~ikkt.features.base.Target` attributes,
  ``env_spec()``). The problem computes the kinematics of the declared frames and passes on the
  declared values only, so an undeclared read fails — unless another term of the problem
  declares the same frame or value: then the feature works in this problem and fails in the
  next one. It is evaluated once more with a context that records every read.
* **Linearity.** A feature with ``linear = True`` has a Jacobian that depends on ``y`` (and τ)
  only: the problem computes it once per scene and reuses it. Its Jacobian is computed again
  at a second trajectory; a difference means the solver uses a stale Jacobian.
* **Curvature.** A feature's analytic :meth:`~ikkt.features.Feature.curvature` (the Hessian of
  ``Σ_r w_r φ_r`` over the window) is compared with central differences of the weighted
  Jacobian ``Σ_r w_r ∂φ_r/∂x`` for random weights, row by row as the Jacobian is (configurations
  ``o + 1`` apart perturbed together: ``2(o + 1)n`` evaluations of the feature alone). A wrong
  curvature slows the solver's endgame and makes robust learning fit a wrong θ.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .features._differences import compare_rows, strided_differences
from .features.base import Context, Feature, checked_curvature
from .layout import evaluation_context

if TYPE_CHECKING:
    from .problem import MotionProblem

Array = NDArray[np.float64]
#: the size of the second trajectory's perturbation for the linearity check [rad or m]
LINEAR_SPREAD = 0.1


class _Reads(Mapping[str, Array]):
    """The environment, recording the names read."""

    def __init__(self, env: Mapping[str, Array], read: set[str]) -> None:
        self._env, self._read = env, read

    def __getitem__(self, key: str) -> Array:
        self._read.add(key)
        return self._env[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._env)

    def __len__(self) -> int:
        return len(self._env)


class _Watching(Context):
    """A context that records the frames and environment values read."""

    frames_read: set[str]

    def _col(self, frame: str) -> int:
        self.frames_read.add(frame)
        return super()._col(frame)


def contract_problems(
    pb: MotionProblem, i: int, xe: Array, env: Mapping[str, Array], step: float, tol: float
) -> list[str]:
    """What is wrong with term ``i``'s feature beyond its Jacobian (the module docstring), one
    sentence each; ``[]`` when nothing is."""
    f = pb.terms[i].feature
    rows = pb.layout().rows[i]
    out = _undeclared(pb, f, rows, xe, env)
    if f.linear:
        out += _not_linear(pb, f, rows, xe, env, tol)
    else:
        out += _wrong_curvature(pb, i, xe, env, step, tol)
    return out


def _undeclared(
    pb: MotionProblem, f: Feature, rows: NDArray[np.intp], xe: Array, env: Mapping[str, Array]
) -> list[str]:
    read: set[str] = set()
    ctx = evaluation_context(pb, pb.layout(), xe, _Reads(env, read))
    watched = _Watching(ctx.robot, ctx.x, ctx.prefix_len, ctx.tau, ctx.env, ctx.kinematics)
    watched.frames_read = set()
    f.compute(watched, rows)
    out = []
    frames = sorted(watched.frames_read - set(f.frames()))
    if frames:
        out.append(
            f"reads frame(s) {frames} that it does not declare (use_frames): it works here only "
            "because another term declares them, and fails in a problem without that term"
        )
    values = sorted(read - set(f.env_spec()))
    if values:
        out.append(
            f"reads environment value(s) {values} that it does not declare (a Target attribute "
            "or env_spec(); CustomFeature: env=): it works here only because another term "
            "declares them, and fails in a problem without that term"
        )
    return out


def _not_linear(
    pb: MotionProblem,
    f: Feature,
    rows: NDArray[np.intp],
    xe: Array,
    env: Mapping[str, Array],
    tol: float,
) -> list[str]:
    lay = pb.layout()
    _, jac = f.compute(evaluation_context(pb, lay, xe, env), rows)
    other = xe + LINEAR_SPREAD * np.random.default_rng(1).standard_normal(xe.shape)
    _, jac2 = f.compute(evaluation_context(pb, lay, other, env), rows)
    scale = max(float(np.abs(jac).max(initial=0.0)), np.finfo(float).tiny)
    change = float(np.abs(np.asarray(jac2) - jac).max(initial=0.0)) / scale
    if change <= tol:
        return []
    return [
        f"declares linear = True but its Jacobian changes with x (by {change:.3g} relative, "
        f"at a trajectory {LINEAR_SPREAD:g} away): the problem computes it once per scene and "
        "reuses it, so the solver works with a stale Jacobian; set linear = False"
    ]


def _wrong_curvature(
    pb: MotionProblem, i: int, xe: Array, env: Mapping[str, Array], step: float, tol: float
) -> list[str]:
    f = pb.terms[i].feature
    lay = pb.layout()
    rows = lay.rows[i]
    o, n = f.order, pb.n
    w = np.random.default_rng(2).standard_normal((rows.size, f.dim))
    hess = checked_curvature(f, evaluation_context(pb, lay, xe, env), rows, w)
    if hess is None:
        return []

    def gradient(x: Array) -> Array:  # (nt, W): Σ_r w_r ∂φ_r/∂window
        _, jac = f.compute(evaluation_context(pb, lay, x, env), rows)
        return np.einsum("td,tdw->tw", w, np.asarray(jac).reshape(rows.size, f.dim, -1))

    fd = strided_differences(lambda x: [gradient(x)], xe, [rows], o + 1, step, [gradient(xe)])[0]
    width = (o + 1) * n
    flat = [a.reshape(rows.size * width, width) for a in (hess, fd[0], fd[1], fd[2])]
    err = compare_rows(*flat)
    bad = err.failing(tol)
    if not bad.any():
        return []
    r = int(np.argmax(np.where(bad, err.relative, -1.0)))
    c = int(err.column[r])
    step_i, a = divmod(r, width)
    t = int(pb.terms[i].times[step_i])
    wa, qa = divmod(a, n)
    wb, qb = divmod(c, n)
    names = pb.robot.joint_names
    return [
        f"curvature() disagrees with finite differences of its Jacobian (weighted by random "
        f"multipliers) by {err.relative[r]:.3g} relative at t={t}, d²/dx_{t - o + wa}"
        f"[{names[qa]}] dx_{t - o + wb}[{names[qb]}]: curvature {flat[0][r, c]:.6g}, "
        f"finite differences {flat[1][r, c]:.6g}; a wrong curvature slows the solver and makes "
        "robust learning fit a wrong θ (return None to use Gauss–Newton curvature)"
    ]
