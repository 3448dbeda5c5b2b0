"""The feature interface.

A feature maps the k-order state ``(x_{t-o}, …, x_t)`` (``o`` = the feature's ``order``) and the
environment values ``y`` to a vector ``φ ∈ R^dim``. Features are evaluated for many time steps at
once: :meth:`Feature.compute` gets the indices of the current configurations in the extended
trajectory ``[prefix; x_1..x_T]`` and returns values and Jacobians for all of them, so numpy does
the loop over time.

A subclass states ``order``, ``dim``, the frames and environment values it reads, and implements
``compute``. Everything else (time selection, weights, constraint kinds, banded assembly) is done
by :class:`ikkt.MotionProblem`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array
from ..errors import InvalidInputError, MissingEnvironmentError

if TYPE_CHECKING:
    from ..robot import FrameKinematics, Robot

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
        kinematics: poses and Jacobians of every frame any feature asked for, at every row.
    """

    robot: Robot
    x: Array
    prefix_len: int
    tau: float
    env: Mapping[str, Array]
    kinematics: FrameKinematics | None = None
    _frame_col: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kinematics is not None:
            self._frame_col = {f: i for i, f in enumerate(self.kinematics.frames)}

    def _col(self, frame: str) -> int:
        try:
            return self._frame_col[frame]
        except KeyError:  # a feature that did not declare the frame: a programming error
            raise InvalidInputError(
                f"frame {frame!r} was not declared by any feature of the problem "
                "(a Feature must list the frames it reads in frames())"
            ) from None

    def frame_position(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 3)`` world positions of ``frame``."""
        assert self.kinematics is not None
        return self.kinematics.position[rows, self._col(frame)]

    def frame_rotation(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 3, 3)`` world rotations of ``frame``."""
        assert self.kinematics is not None
        return self.kinematics.rotation[rows, self._col(frame)]

    def frame_jacobian(self, frame: str, rows: NDArray[np.intp]) -> Array:
        """``(len(rows), 6, n)`` world-aligned Jacobians of ``frame`` (linear rows first)."""
        assert self.kinematics is not None
        return self.kinematics.jacobian[rows, self._col(frame)]

    def env_value(self, name: str) -> Array:
        """The environment value called ``name``."""
        try:
            return self.env[name]
        except KeyError:
            raise MissingEnvironmentError(
                f"environment value {name!r} is needed but was not given in y"
            ) from None


class Target:
    """A feature target: a constant vector, or the name of an environment value in ``y``."""

    def __init__(self, value: str | ArrayLike | None, dim: int, what: str) -> None:
        self.dim = dim
        self.name: str | None = None
        self.const: Array | None = None
        if value is None:
            self.const = np.zeros(dim)
        elif isinstance(value, str):
            self.name = value
        else:
            self.const = as_float_array(value, what, (dim,))

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        return {self.name: (self.dim,)} if self.name is not None else {}

    def resolve(self, ctx: Context) -> Array:
        if self.name is not None:
            return ctx.env_value(self.name)
        assert self.const is not None
        return self.const

    def describe(self) -> object:
        return (
            self.name
            if self.name is not None
            else (self.const.tolist() if self.const is not None else None)
        )


class Feature(ABC):
    """Base class of all features.

    Attributes:
        order: number of previous configurations read (0: ``x_t``; 1: also ``x_{t-1}``; 2: also
            ``x_{t-2}``).
        dim: length of the feature vector.
        name: a short label used in reports.
    """

    order: int = 0
    dim: int = 1
    name: str = "feature"

    def frames(self) -> tuple[str, ...]:
        """Names of the robot frames whose kinematics this feature reads."""
        return ()

    def env_spec(self) -> dict[str, tuple[int, ...]]:
        """Environment values (entries of ``y``) this feature reads, with their shapes."""
        return {}

    def bind(self, robot: Robot) -> None:  # noqa: B027 - optional hook
        """Check the feature against a robot (frame and joint names); raise on mismatch."""
        for f in self.frames():
            robot.frame_id(f)

    @abstractmethod
    def compute(self, ctx: Context, rows: NDArray[np.intp]) -> tuple[Array, Array]:
        """Values and Jacobians at the configurations in ``rows`` of ``ctx.x``.

        Args:
            ctx: the evaluation context.
            rows: ``(nt,)`` rows of the current configurations ``x_t`` in ``ctx.x``; the feature
                may read ``rows - j`` for ``j ≤ order``.

        Returns:
            ``value`` ``(nt, dim)`` and ``jac`` ``(nt, dim, order + 1, n)``, where
            ``jac[:, :, j]`` is the derivative w.r.t. ``x`` at ``rows - order + j`` (oldest first).
        """

    def describe(self) -> dict[str, object]:
        """A JSON-friendly description (type and settings) for model files and reports."""
        return {"type": type(self).__name__, "name": self.name}

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, order={self.order})"


def difference_coefficients(order: int, tau: float) -> Array:
    """Finite-difference weights of ``(x_{t-o}, …, x_t)`` giving the o-th derivative.

    ``order`` 0: ``[1]``; 1: ``[-1, 1]/τ``; 2: ``[1, -2, 1]/τ²``.
    """
    table = {0: [1.0], 1: [-1.0, 1.0], 2: [1.0, -2.0, 1.0], 3: [-1.0, 3.0, -3.0, 1.0]}
    if order not in table:
        raise InvalidInputError(f"difference order must be 0..3, got {order}")
    return np.asarray(table[order]) / tau**order


def joint_indices(robot: Robot, joints: Sequence[str] | None) -> NDArray[np.intp]:
    """Coordinate indices of ``joints`` (all joints when ``None``)."""
    if joints is None:
        return np.arange(robot.n)
    if isinstance(joints, str):
        joints = [joints]
    return np.array([robot.joint_index(j) for j in joints], dtype=np.intp)
