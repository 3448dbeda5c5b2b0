"""The feature interface.

A feature maps the k-order state ``(x_{t-o}, …, x_t)`` (``o`` = the feature's ``order``) and the
environment values ``y`` to a vector ``φ ∈ R^dim``. Features are evaluated for many time steps at
once: :meth:`Feature.compute` gets the indices of the current configurations in the extended
trajectory ``[prefix; x_1..x_T]`` and returns values and Jacobians for all of them, so numpy does
the loop over time.

Every feature is built for one robot: the constructor takes it first, then the feature's own
required arguments, then keyword-only options (``FramePosition(robot, "tool0", target="goal")``).
The base class records the constructor's arguments, so :meth:`Feature.describe` (for files and
reports) and :meth:`Feature.env_spec` (the environment values read, from the :class:`Target`
attributes) need no code in subclasses. A subclass states ``order`` and ``dim``, declares its
frames with :meth:`Feature.use_frames`, and implements ``compute``. Everything else (time
selection, weights, constraint kinds, banded assembly) is done by :class:`ikkt.MotionProblem`.
"""

from __future__ import annotations

import functools
import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..checks import as_float_array
from ..errors import InvalidInputError, MissingEnvironmentError
from ..files import to_jsonable
from ..robot.kinematics import log3_hessians, vector_hessians

if TYPE_CHECKING:
    from ..jacobian_check import JacobianCheck
    from ..robot import FrameKinematics, Robot
    from ..robot.trajectory import TrajectoryKinematics

Array = NDArray[np.float64]


@dataclass
class Context:
    """What features read while being evaluated on one trajectory.

    Attributes:
        robot: the robot model.
        x: ``(K + T, n)`` extended trajectory: the ``K`` prefix configurations then ``x_1..x_T``.
            Row ``i`` holds time ``t = i - K + 1``.
        prefix_len: ``K``, the number of prefix configurations (the problem's order k).
        tau: time step [s].
        env: environment values ``y`` by name.
        kinematics: poses and Jacobians of every frame any feature declared, at every row:
            eager (:class:`~ikkt.robot.FrameKinematics`) or computed on first read
            (:class:`~ikkt.robot.trajectory.TrajectoryKinematics`, the solver's path).
    """

    robot: Robot
    x: Array
    prefix_len: int
    tau: float
    env: Mapping[str, Array]
    kinematics: FrameKinematics | TrajectoryKinematics | None = None
    _frame_col: dict[str, int] = field(default_factory=dict)
    #: what a feature's ``values`` computed that its ``compute`` may reuse in the same context
    #: (a line-search trial completed to the accepted point), keyed by the feature's ``id``
    memo: dict[int, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.kinematics is not None:
            self._frame_col = {f: i for i, f in enumerate(self.kinematics.frames)}

    def _col(self, frame: str) -> int:
        try:
            return self._frame_col[frame]
        except KeyError:  # a feature that did not declare the frame: a programming error
            raise InvalidInputError(
                f"frame {frame!r} was not declared by any feature of the problem "
                "(a Feature must declare the frames it reads with use_frames())"
            ) from None

    def frame_position(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 3)`` world positions of ``frame``."""
        assert self.kinematics is not None
        return self.kinematics.positions(self._col(frame), rows)

    def frame_rotation(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 3, 3)`` world rotations of ``frame``."""
        assert self.kinematics is not None
        return self.kinematics.rotations(self._col(frame), rows)

    def frame_jacobian(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 6, n)`` world-aligned Jacobians of ``frame`` (linear rows first)."""
        assert self.kinematics is not None
        col = self._col(frame)
        lin = self.kinematics.linear_jacobians(col, rows)
        return np.concatenate([lin, self.kinematics.angular_jacobians(col, rows)], axis=1)

    def frame_linear_jacobian(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 3, n)`` linear Jacobians of ``frame``'s origin (world-aligned)."""
        assert self.kinematics is not None
        return self.kinematics.linear_jacobians(self._col(frame), rows)

    def frame_angular_jacobian(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 3, n)`` angular Jacobians of ``frame`` (world frame)."""
        assert self.kinematics is not None
        return self.kinematics.angular_jacobians(self._col(frame), rows)

    def point_jacobian(self, frame: str, rows: NDArray[np.intp], points: Array) -> Array:
        """``(len(rows), 3, n)`` linear Jacobians of world ``points`` ``(len(rows), 3)`` [m]
        that are fixed in ``frame``."""
        assert self.kinematics is not None
        return self.kinematics.point_jacobians(self._col(frame), rows, points)

    def point_hessian(
        self, frame: str, rows: NDArray[np.intp], points: Array, weights: Array
    ) -> Array | None:
        """``(len(rows), n, n)`` Hessians of ``Σ_c weights[:, c]·p_c`` for world ``points``
        ``(len(rows), 3)`` fixed in ``frame`` (``weights`` ``(len(rows), 3)``), or ``None``
        when the robot's kinematics cannot give them (the pinocchio fallback)."""
        assert self.kinematics is not None
        return self.kinematics.point_hessians(self._col(frame), rows, points, weights)

    def vector_hessian(
        self, frame: str, rows: NDArray[np.intp], vectors: Array, weights: Array
    ) -> Array | None:
        """``(len(rows), n, n)`` Hessians of ``Σ_c weights[:, c]·v_c`` for world ``vectors``
        ``(len(rows), 3)`` fixed in ``frame`` (rotating with it), or ``None`` as
        :meth:`point_hessian`."""
        if not getattr(self.kinematics, "hessians", False):
            return None
        return vector_hessians(vectors, self.frame_angular_jacobian(frame, rows), weights)

    def log_rotation_hessian(
        self, frame: str, rows: NDArray[np.intp], log_error: Array, weights: Array
    ) -> Array | None:
        """``(len(rows), n, n)`` Hessians of ``Σ_c weights[:, c]·e_c``, ``e = log3(R_0ᵀ R)``
        ``(len(rows), 3)`` the rotation error of ``frame`` from any constant ``R_0``
        (:func:`~ikkt.robot.kinematics.log3_hessians`), or ``None`` as :meth:`point_hessian`."""
        if not getattr(self.kinematics, "hessians", False):
            return None
        rot = self.frame_rotation(frame, rows)
        return log3_hessians(log_error, rot, self.frame_angular_jacobian(frame, rows), weights)

    def env_value(self, name: str) -> Array:
        """The environment value called ``name``.

        Raises:
            MissingEnvironmentError: no feature of the problem declares ``name`` (the problem
                checks ``y`` against the declared values and passes only those on).
        """
        try:
            return self.env[name]
        except KeyError:  # the problem passes on the declared values only: y has been checked
            raise MissingEnvironmentError(
                f"environment value {name!r} is read by a feature but no feature of the problem "
                "declares it (only declared values are passed on from y)",
                hint=f"declare it: in a Feature subclass a Target attribute (self.x = "
                f"Target({name!r}, shape, 'what')) or env_spec(); in a CustomFeature "
                f"env={{{name!r}: shape}}",
            ) from None


class Target:
    """A feature target: a constant array, or the name of an environment value in ``y``.

    Args:
        value: the constant (any shape-``shape`` array), an environment name, or ``None``
            (zeros).
        shape: the target's shape (an int is a vector length).
        what: how the target is called in error messages.
        check: applied to a constant (and to an environment value when it is read), e.g. a
            unit-vector or rotation check; returns the (normalised) array.
    """

    def __init__(
        self,
        value: str | ArrayLike | None,
        shape: int | tuple[int, ...],
        what: str,
        check: Callable[[ArrayLike, str], Array] | None = None,
    ) -> None:
        self.shape = (shape,) if isinstance(shape, int) else tuple(shape)
        self.what = what
        self.check = check
        self.name: str | None = value if isinstance(value, str) else None
        self.const: Array | None = None
        self._checked: tuple[Array, Array, Array] | None = None
        if value is None:
            self.const = np.zeros(self.shape)
        elif self.name is None:
            arr = as_float_array(value, what, self.shape)
            self.const = arr if check is None else check(arr, what)

    @property
    def dim(self) -> int:
        """Number of entries."""
        return int(np.prod(self.shape))

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        """``{name: shape}`` for an environment target, else empty."""
        return {self.name: self.shape} if self.name is not None else {}

    def resolve(self, ctx: Context) -> Array:
        """The target's value in ``ctx`` (checked when read from the environment)."""
        if self.name is not None:
            value = ctx.env_value(self.name)
            if self.check is None:
                return value
            seen = self._checked  # the same, unchanged array as last time: checked already
            if seen is not None and seen[0] is value and np.array_equal(seen[1], value):
                return seen[2]
            out = self.check(value, f"{self.what} (y[{self.name!r}])")
            if isinstance(value, np.ndarray):
                self._checked = (value, value.copy(), out)
            return out
        assert self.const is not None
        return self.const


class Feature(ABC):
    """Base class of all features.

    Attributes:
        robot: the robot the feature was built for.
        order: number of previous configurations read (0: ``x_t``; 1: also ``x_{t-1}``; 2: also
            ``x_{t-2}``).
        dim: length of the feature vector.
        name: a short label used in reports.
        linear: True when ``φ`` is affine in ``x`` (zero curvature; e.g. joint-space features).
            The Jacobian of a linear feature may depend only on the environment values it
            reads (and on τ): the problem computes it once per environment and reuses it.
    """

    order: int = 0
    dim: int = 1
    name: str = "feature"
    linear: ClassVar[bool] = False
    robot: Robot

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        init = cls.__dict__.get("__init__")
        if init is None:
            return
        sig = inspect.signature(init)
        # the robot is the first argument, whatever its parameter is called (`rob`, `*args`)
        first = next(iter(list(sig.parameters.values())[1:]), None)
        star = first is not None and first.kind in (first.VAR_POSITIONAL, first.VAR_KEYWORD)
        name = "robot" if first is None or star else first.name

        @functools.wraps(init)
        def recording_init(self: Feature, *args: Any, **kw: Any) -> None:
            if "_arguments" not in self.__dict__:  # the outermost constructor records
                robot = args[0] if args else kw.get(name)
                _check_robot(cls.__name__, robot)
                try:
                    bound = sig.bind(self, *args, **kw)
                except TypeError as exc:
                    raise InvalidInputError(f"{cls.__name__}: {exc}") from None
                bound.apply_defaults()
                arguments = dict(bound.arguments)
                arguments.pop("self", None)
                _drop_robot(sig, arguments, name if not star else None, bool(args))
                self.__dict__["_arguments"] = arguments
                self.robot = robot  # type: ignore[assignment]  # checked above
                init(self, *args, **kw)
                check_feature(self)
                return
            init(self, *args, **kw)

        cls.__init__ = recording_init  # type: ignore[method-assign,assignment]

    def use_frames(self, *frames: str) -> None:
        """Declare the robot frames :meth:`compute` reads (checked against the robot)."""
        for f in frames:
            self.robot.frame_id(f)
        self._frames = tuple(dict.fromkeys(frames))

    def frames(self) -> tuple[str, ...]:
        """Names of the robot frames whose kinematics this feature reads."""
        return getattr(self, "_frames", ())

    def targets(self) -> list[Target]:
        """The :class:`Target` attributes (constants or environment values) of the feature."""
        return [v for v in vars(self).values() if isinstance(v, Target)]

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        """Environment values (entries of ``y``) this feature reads, with their shapes."""
        spec: dict[str, tuple[int, ...]] = {}
        for t in self.targets():
            spec.update(t.env_spec())
        return spec

    @property
    def arguments(self) -> dict[str, Any]:
        """The constructor's arguments (robot excluded), defaults filled in."""
        return dict(self.__dict__.get("_arguments", {}))

    @abstractmethod
    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        """Values and Jacobians at the configurations in ``rows`` of ``ctx.x``.

        Args:
            ctx: the evaluation context.
            rows: ``(nt,)`` rows of the current configurations ``x_t`` in ``ctx.x``; the feature
                may read ``rows - j`` for ``j ≤ order``. Any subset of a term's rows may be
                asked for (the solver computes the Jacobians of active constraint rows alone).

        Returns:
            ``value`` ``(nt, dim)`` and ``jac`` ``(nt, dim, order + 1, n)``, where
            ``jac[:, :, j]`` is the derivative w.r.t. ``x`` at ``rows - order + j`` (oldest first).
        """

    def values(self, ctx: Context, rows: NDArray[np.intp]) -> Array:
        """The values of :meth:`compute` without the Jacobians, ``(nt, dim)``.

        The solver evaluates line-search trial points with this; a feature whose Jacobian is
        costly overrides it (the default calls :meth:`compute`)."""
        return self.compute(ctx, rows)[0]

    def curvature(self, ctx: Context, rows: NDArray[np.intp], weights: Array) -> Array | None:
        """Hessian of ``Σ_r weights[:, r] · φ_r`` over the window, or ``None`` (not provided).

        The solver's constrained endgame adds this for the few constraint rows with non-zero
        multipliers; without it (``None``) it uses Gauss–Newton curvature for them (correct,
        converging more slowly). Linear features are never asked.

        Args:
            ctx: the evaluation context.
            rows: ``(nt,)`` rows of ``ctx.x`` as for :meth:`compute`.
            weights: ``(nt, dim)`` the weights (multipliers).

        Returns:
            ``(nt, W, W)`` symmetric, ``W = (order + 1)·n``, variables ordered as the window of
            :meth:`compute` (oldest configuration first).
        """
        return None

    def check_jacobian(
        self,
        y: Mapping[str, ArrayLike] | None = None,
        x: ArrayLike | None = None,
        **options: Any,
    ) -> JacobianCheck:
        """Compare :meth:`compute`'s Jacobian with central finite differences of its values.

        The feature is checked as the only term of a small problem (``T = 4`` or ``len(x)``
        steps after a prefix at the robot's home): :func:`ikkt.check_jacobians` with this
        feature, e.g. ``assert f.check_jacobian(y={"goal": g}).passed``.

        Args:
            y: the environment values the feature reads.
            x: ``(T, n)`` configurations to check at (default: home plus noise).
            **options: ``tol``, ``step``, ``seed``, ``spread``, ``tau`` of
                :func:`ikkt.check_jacobians`.

        Returns:
            the :class:`ikkt.JacobianCheck` (``passed``, ``summary()``, ``to_dict()``).
        """
        from ..jacobian_check import check_jacobians

        return check_jacobians(self, x, y, **options)

    def describe(self) -> dict[str, object]:
        """The type and constructor arguments, JSON-friendly (for model files and reports)."""
        args = {k: _describe_value(v) for k, v in self.arguments.items()}
        return {"type": type(self).__name__, **to_jsonable(args), "name": self.name}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, order={self.order})"


def is_order(order: object) -> bool:
    """Whether ``order`` is a feature order: an int (not a bool, not ``1.0``) 0, 1 or 2."""
    return (
        not isinstance(order, bool) and isinstance(order, (int, np.integer)) and order in (0, 1, 2)
    )


def check_feature(feature: Feature) -> None:
    """The checks every feature passes after its constructor: a name, ``order`` in 0..2 and
    ``dim ≥ 1`` (a feature without rows would add nothing to a problem).

    Raises:
        InvalidInputError: names the feature and what to change.
    """
    cls = type(feature).__name__
    name = feature.name
    if not isinstance(name, str) or not name:
        raise InvalidInputError(f"{cls}: name must be a non-empty string, got {name!r}")
    order, dim = feature.order, feature.dim
    if not is_order(order):
        raise InvalidInputError(f"{cls} {name!r}: order must be an int 0, 1 or 2, got {order!r}")
    if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
        raise InvalidInputError(
            f"{cls} {name!r} has {dim!r} rows (dim): it would add nothing to a problem; "
            "select joints, frames or spheres that give it at least one row (e.g. JointLimits "
            "of continuous joints has none)"
        )


def checked_curvature(
    feature: Feature, ctx: Context, rows: NDArray[np.intp], weights: Array
) -> Array | None:
    """``feature.curvature(ctx, rows, weights)``, checked: ``None`` or a finite
    ``(len(rows), W, W)`` array, ``W = (order + 1)·n`` (the solver's endgame and robust
    learning read it).

    Raises:
        InvalidInputError: another type or shape, or NaN/inf, naming the feature.
    """
    h = feature.curvature(ctx, rows, weights)
    if h is None:
        return None
    w = (feature.order + 1) * ctx.x.shape[1]
    shape = (rows.size, w, w)
    if not isinstance(h, np.ndarray) or h.shape != shape:
        got = h.shape if isinstance(h, np.ndarray) else type(h).__name__
        raise InvalidInputError(
            f"feature {feature.name!r}: curvature() returned {got}; expected None or an array "
            f"of shape {shape} (one (order + 1)·n square Hessian of Σ_r weights[:, r]·φ_r per row)"
        )
    if not np.isfinite(h).all():
        raise InvalidInputError(f"feature {feature.name!r}: curvature() returned NaN or inf")
    return h


def check_usable(feature: object) -> None:
    """What a problem checks of a feature it is given: a :class:`Feature` built for a robot.

    Raises:
        InvalidInputError: not a feature, or a feature without a robot (a subclass without a
            constructor taking it), naming the class.
    """
    from ..robot import Robot

    if not isinstance(feature, Feature):
        raise InvalidInputError(f"expected a Feature, got {type(feature).__name__}")
    if not isinstance(getattr(feature, "robot", None), Robot):
        cls = type(feature).__name__
        raise InvalidInputError(
            f"{cls} {feature.name!r} has no robot: a Feature subclass needs a constructor that "
            f"takes the robot first, e.g. def __init__(self, robot, frame): ..., called as "
            f"{cls}(robot, ...) (the base class records the robot and the other arguments)"
        )


def _drop_robot(
    sig: inspect.Signature, arguments: dict[str, Any], name: str | None, positional: bool
) -> None:
    """Remove the robot from a constructor's bound ``arguments``: the parameter ``name``, or
    (``None``: a ``*args``/``**kwargs`` constructor) the first of ``*args`` when it was given
    positionally, else ``robot=`` in ``**kwargs``."""
    if name is not None:
        arguments.pop(name, None)
        return
    for p in sig.parameters.values():
        if p.kind == p.VAR_POSITIONAL and positional and p.name in arguments:
            arguments[p.name] = arguments[p.name][1:]
            return
        if p.kind == p.VAR_KEYWORD and p.name in arguments:
            arguments[p.name] = {k: v for k, v in arguments[p.name].items() if k != "robot"}


def _check_robot(feature: str, robot: object) -> None:
    from ..robot import Robot

    if not isinstance(robot, Robot):
        raise InvalidInputError(
            f"{feature} takes the robot as its first argument, got {type(robot).__name__}: "
            f"e.g. {feature}(robot, ...)"
        )


def _describe_value(v: object) -> object:
    if callable(v) and not isinstance(v, type):
        return getattr(v, "__qualname__", repr(v))
    if hasattr(v, "describe") and callable(v.describe):
        return v.describe()
    if isinstance(v, (list, tuple)):
        return [_describe_value(e) for e in v]
    return v


def difference_coefficients(order: int, tau: float) -> Array:
    """Finite-difference weights of ``(x_{t-o}, …, x_t)`` giving the o-th derivative.

    ``order`` 0: ``[1]``; 1: ``[-1, 1]/τ``; 2: ``[1, -2, 1]/τ²``.
    """
    if order not in _DIFFERENCES:
        raise InvalidInputError(f"difference order must be 0..3, got {order}")
    return _difference_coefficients(order, float(tau))


_DIFFERENCES = {0: [1.0], 1: [-1.0, 1.0], 2: [1.0, -2.0, 1.0], 3: [-1.0, 3.0, -3.0, 1.0]}


@functools.lru_cache(maxsize=64)
def _difference_coefficients(order: int, tau: float) -> Array:
    """The cached (read-only) coefficients of :func:`difference_coefficients`."""
    out: Array = np.asarray(_DIFFERENCES[order]) / tau**order
    out.flags.writeable = False
    return out


def joint_indices(robot: Robot, joints: Sequence[str] | str | None) -> NDArray[np.intp]:
    """Coordinate indices of ``joints`` (all joints when ``None``)."""
    if joints is None:
        return np.arange(robot.n)
    if isinstance(joints, str):
        joints = [joints]
    return np.array([robot.joint_index(j) for j in joints], dtype=np.intp)
