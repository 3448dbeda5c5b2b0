"""User-defined features from plain Python functions."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from ..checks import check_real
from ..errors import InvalidInputError
from ..robot import Robot
from ._differences import TOL, compare_rows, window_differences
from .base import Array, Context, Feature, is_order

FeatureFn = Callable[[Array, Mapping[str, Array]], object]


class CustomFeature(Feature):
    """A feature given by a function of the configuration window.

    ``fn(window, env)`` gets ``window`` ``(order + 1, n)`` (``x_{t−order}, …, x_t``, oldest
    first) and ``env``, a dict of the environment values named in ``env``; it returns the
    ``(dim,)`` feature value (a scalar is accepted when ``dim`` is 1). ``jacobian(window, env)``,
    if given, returns the ``(dim, order + 1, n)`` derivative w.r.t. ``window``; otherwise central
    finite differences with step ``fd_step`` are used (``2 (order + 1) n`` calls of ``fn`` per
    time step). A values-only evaluation (the solver's line-search trials,
    ``problem.evaluate(x, y, jacobians=False)``) calls ``fn`` once per time step and neither
    the Jacobian function nor the finite differences. Returned values are checked for shape and
    finiteness, and ``fn``'s for precision: float32 values are refused (their finite
    differences, 1e-7 / ``fd_step``, made the Jacobian check blame a correct ``jacobian``).
    ``fn`` must be a deterministic function of its arguments: the values of a
    trial point are reused when its Jacobians are asked for next.

    A wrong ``jacobian`` does not stop the solver: it converges to a wrong point, and learning
    returns wrong weights, without a word. Check it with :meth:`Feature.check_jacobian`
    (``feature.check_jacobian(y=...)``) or :func:`ikkt.check_jacobians` on the whole problem,
    or pass ``check=True``: the first evaluation then compares ``jacobian`` with central
    differences of ``fn`` at up to three of its time steps (``6 (order + 1) n`` calls of
    ``fn``, once) and raises :class:`~ikkt.InvalidInputError` naming the entry when they
    disagree by more than 1e-4 (relative to the row's size; rows on a kink of ``fn`` are
    skipped).

    Args:
        robot: the robot.
        fn: the feature function.
        dim: length of the returned vector.
        order: 0, 1 or 2, the number of previous configurations in the window.
        jacobian: the analytic Jacobian function, or ``None`` for finite differences.
        env: names and shapes of the environment values ``fn`` reads.
        frames: frames ``fn`` reads by itself (e.g. via :meth:`Robot.frame_pose`); their names
            are checked against the robot.
        name: label for reports and error messages.
        fd_step: finite-difference step [rad or m].
        check: check ``jacobian`` against finite differences at the first evaluation.
    """

    def __init__(
        self,
        robot: Robot,
        fn: FeatureFn,
        *,
        dim: int,
        order: int = 0,
        jacobian: Callable[[Array, Mapping[str, Array]], object] | None = None,
        env: Mapping[str, Sequence[int]] | None = None,
        frames: Sequence[str] = (),
        name: str = "custom",
        fd_step: float = 1e-6,
        check: bool = False,
    ) -> None:
        if not callable(fn):
            raise InvalidInputError(f"custom feature {name!r}: fn must be callable")
        if jacobian is not None and not callable(jacobian):
            raise InvalidInputError(f"custom feature {name!r}: jacobian must be callable or None")
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise InvalidInputError(
                f"custom feature {name!r}: dim must be a positive int, got {dim!r}"
            )
        if not is_order(order):
            raise InvalidInputError(
                f"custom feature {name!r}: order must be an int 0, 1 or 2, got {order!r}"
            )
        if (
            isinstance(fd_step, bool)
            or not isinstance(fd_step, (int, float, np.floating))
            or not (np.isfinite(fd_step) and fd_step > 0)
        ):
            raise InvalidInputError(
                f"custom feature {name!r}: fd_step must be > 0, got {fd_step!r}"
            )
        self.fn = fn
        self.jacobian_fn = jacobian
        self.dim = int(dim)
        self.order = int(order)
        self.name = name
        self.fd_step = float(fd_step)
        if not isinstance(check, (bool, np.bool_)):
            raise InvalidInputError(f"custom feature {name!r}: check must be True or False")
        self.check = bool(check) and jacobian is not None
        self._checked = False
        self.use_frames(*((frames,) if isinstance(frames, str) else tuple(frames)))
        self._env: dict[str, tuple[int, ...]] = {}
        if env is not None and not isinstance(env, Mapping):
            raise InvalidInputError(
                f"custom feature {name!r}: env must map each environment name fn reads to its "
                f"shape, e.g. env={{'table': (1,)}}, got {type(env).__name__} {env!r}"
            )
        for key, shape in (env or {}).items():
            try:
                dims = tuple(int(s) for s in shape)
            except (TypeError, ValueError):
                dims = (0,)
            if not all(d >= 1 for d in dims):  # (-1,): "y['a'] must have shape (-1)" at solve
                raise InvalidInputError(
                    f"custom feature {name!r}: env[{key!r}] must be a shape (tuple of ints ≥ 1), "
                    f"got {shape!r}"
                )
            self._env[str(key)] = dims

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return dict(self._env)

    def _check(self, out: object, shape: tuple[int, ...], what: str) -> Array:
        try:
            raw = np.asarray(out)
            check_real(raw, f"custom feature {self.name!r}: {what}")
            if raw.dtype.kind not in "biuf":  # None, strings: not NaN
                raise TypeError
            arr = raw.astype(np.float64, copy=False)
        except InvalidInputError:
            raise
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"custom feature {self.name!r}: {what} returned {type(out).__name__}, "
                f"expected a numeric array of shape {shape}"
            ) from None
        if what == "fn" and raw.dtype.kind == "f" and np.finfo(raw.dtype).eps > 1e-15:
            raise InvalidInputError(  # its finite differences blamed a correct jacobian
                f"custom feature {self.name!r}: fn returned {raw.dtype} values (relative "
                f"precision {np.finfo(raw.dtype).eps:.1g}): finite differences of them (the "
                "Jacobian checks, jacobian=None) are off by far more than the solver's "
                "tolerances; return float64 (e.g. np.asarray(value, dtype=float))"
            )
        if arr.shape != shape and not (arr.ndim == 0 and shape == (1,)):
            raise InvalidInputError(
                f"custom feature {self.name!r} {what} returned shape {arr.shape}, expected {shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(
                f"custom feature {self.name!r} {what} returned NaN or inf: {arr.tolist()}"
            )
        return arr.reshape(shape)

    def _call(
        self, fn: Callable[..., object], what: str, window: Array, env: Mapping[str, Array]
    ) -> object:
        try:
            return fn(window.copy(), env)
        except Exception as exc:  # user code: name the feature, keep the cause
            raise InvalidInputError(
                f"custom feature {self.name!r}: {what} raised {type(exc).__name__}: {exc}"
            ) from exc

    def _value(self, window: Array, env: Mapping[str, Array]) -> Array:
        return self._check(self._call(self.fn, "fn", window, env), (self.dim,), "fn")

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        o = self.order
        env = {key: ctx.env_value(key) for key in self._env}
        val = np.empty((rows.size, self.dim))
        for i, r in enumerate(rows):  # user code: one time step at a time, no Jacobian
            val[i] = self._value(ctx.x[r - o : r + 1].copy(), env)
        ctx.memo[id(self)] = (rows, val)  # for compute in the same context
        return val

    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        o, n = self.order, ctx.x.shape[1]
        env = {key: ctx.env_value(key) for key in self._env}
        jshape = (self.dim, o + 1, n)
        memo = ctx.memo.get(id(self))
        known = memo[1] if memo is not None and memo[0] is rows else None  # values() ran
        val = np.empty((rows.size, self.dim)) if known is None else known.copy()
        jac = np.empty((rows.size, *jshape))
        h = self.fd_step
        for i, r in enumerate(rows):  # user code: one time step at a time
            window = ctx.x[r - o : r + 1].copy()
            if known is None:
                val[i] = self._value(window, env)
            if self.jacobian_fn is not None:
                out = self._call(self.jacobian_fn, "jacobian", window, env)
                jac[i] = self._check(out, jshape, "jacobian")
                continue
            for j in range(o + 1):
                for k in range(n):
                    w = window.copy()
                    w[j, k] += h
                    plus = self._value(w, env)
                    w[j, k] -= 2 * h
                    jac[i, :, j, k] = (plus - self._value(w, env)) / (2 * h)
        if self.check and not self._checked:
            self._checked = self._check_jacobian(ctx, rows, env, val, jac)
        return val, jac

    def _check_jacobian(
        self,
        ctx: Context,
        rows: NDArray[np.intp],
        env: Mapping[str, Array],
        val: Array,
        jac: Array,
    ) -> bool:
        """``check=True``: ``jacobian`` against central differences of ``fn`` at the first,
        middle and last of ``rows``; True when some row was smooth enough to judge.

        Raises:
            InvalidInputError: names the time step, row and entry that disagree.
        """
        o, n = self.order, ctx.x.shape[1]
        judged = False
        for i in sorted({0, rows.size // 2, rows.size - 1} if rows.size else set()):
            r = int(rows[i])
            window = ctx.x[r - o : r + 1].copy()
            diffs = window_differences(lambda w: self._value(w, env), window, val[i], self.fd_step)
            analytic = jac[i].reshape(self.dim, -1)
            err = compare_rows(analytic, *diffs)
            judged |= bool((~err.non_smooth).any())
            bad = err.failing(TOL)
            if not bad.any():
                continue
            d = int(np.argmax(np.where(bad, err.relative, -1.0)))
            c = int(err.column[d])
            j, q = divmod(c, n)
            t = r - ctx.prefix_len + 1
            raise InvalidInputError(
                f"custom feature {self.name!r}: its jacobian disagrees with finite differences "
                f"of fn at t={t}, row {d}, d/dx_{t - o + j}[{ctx.robot.joint_names[q]}]: "
                f"jacobian {analytic[d, c]:.6g}, finite differences {diffs[0][d, c]:.6g} "
                f"(off by {err.relative[d]:.3g} relative to the row, more than {TOL:g})",
                hint="fix the jacobian function, or pass jacobian=None to use finite "
                "differences (check=False turns this check off)",
            )
        return judged
