"""MotionProblem: horizon, order, time step, prefix, and terms (cost | eq | ineq).

A problem is built once and solved for many environments ``y``: features read named entries of
``y``, which are given per solve (``optimize(problem, y=...)``) or per demonstration.

Costs are ``f(x) = Σ_r w_r φ_r(x)²`` with ``w = A θ``: each cost term names a parameter, and one
parameter may weight many rows and time steps (row ``r`` of a term with parameter ``j`` and
``weight`` ``s`` has ``A[r, j] = s``). Equality terms ask ``h(x) = 0``, inequality terms
``g(x) ≤ 0``. With ``scaling="auto"`` a cost term is normalised by a typical magnitude of its
feature and by its number of time steps (``A[r, j] = s / (|times| · scale²)``,
:mod:`ikkt.scaling`), so unit weights give a sensible motion and θ is unit-free.

Time: configurations ``x_1..x_T`` after a prefix of ``k`` fixed configurations
``x_{1-k}..x_0`` (default: ``x0`` repeated, i.e. starting at rest).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .checks import as_float_array, horizon_steps, not_a_result, time_steps, unread_names
from .errors import (
    InvalidInputError,
    MissingEnvironmentError,
    UnknownParameterError,
)
from .evaluation import Evaluation
from .features.base import Feature, check_usable
from .layout import Layout, evaluation_context
from .robot import Robot
from .scaling import Scaling, check_scaling, term_scale_normaliser, typical_scale
from .timebasis import TimeBasis, basis_from_spec

if TYPE_CHECKING:
    from .task import Task

log = logging.getLogger(__name__)

Array = NDArray[np.float64]
Kind = Literal["cost", "eq", "ineq"]
KINDS: tuple[Kind, ...] = ("cost", "eq", "ineq")
TimeSpec = int | str | range | Sequence[int]


@dataclass
class Term:
    """One feature, applied at some time steps, as a cost, equality or inequality.

    Attributes:
        name: unique name in the problem.
        feature: the feature.
        kind: ``"cost"``, ``"eq"`` or ``"ineq"``.
        times: ``(nt,)`` time steps ``t ∈ 1..T``, increasing.
        param: cost parameter name (costs only).
        weight: fixed factor on the parameter.
        times_spec: the time selection as given, for descriptions.
        scale: the typical magnitude the cost is normalised by (``None``: raw, not normalised).
        normaliser: ``1 / (|times| · scale²)``, or 1 for a raw term.
        scale_given: the scale was given explicitly (not computed by the rule).
        basis: a time basis (:mod:`ikkt.timebasis`): the term then has one parameter per
            basis function, ``param[0]..param[J−1]``, and ``w_t = Σ_j θ_j b_j(t)``.
    """

    name: str
    feature: Feature
    kind: Kind
    times: NDArray[np.intp]
    param: str | None = None
    weight: float = 1.0
    times_spec: object = None
    scale: float | None = None
    normaliser: float = 1.0
    scale_given: bool = False
    basis: TimeBasis | None = None

    @property
    def params(self) -> tuple[str, ...]:
        """The term's parameter names: ``(param,)``, or one per basis function."""
        if self.param is None:
            return ()
        return (self.param,) if self.basis is None else self.basis.parameter_names(self.param)

    def param_columns(self) -> list[tuple[str, Array]]:
        """Per parameter of the term: its name and its ``(nt,)`` ``A`` entry at each time step
        (``effective_weight``, times ``b_j(t)`` with a basis)."""
        nt = int(self.times.size)
        if self.basis is None:
            return [(str(self.param), np.full(nt, self.effective_weight))]
        B = self.effective_weight * self.basis.values(self.times)
        return [(name, B[:, j]) for j, name in enumerate(self.params)]

    def weighted_values(self, value: Array) -> list[tuple[str, Array]]:
        """Per parameter of the term: its name and ``A[:, j] ∘ value`` for the term's
        ``(nt, dim)`` values: :meth:`param_columns`'s products, bit for bit (without a basis,
        one scalar product instead of the ``(nt,)`` column of ``effective_weight``)."""
        if self.basis is None and value.dtype == np.float64:
            return [(str(self.param), value * float(self.effective_weight))]
        return [(name, per_step[:, None] * value) for name, per_step in self.param_columns()]

    @property
    def effective_weight(self) -> float:
        """The ``A`` entry of this term's rows: ``weight · normaliser``."""
        return self.weight * self.normaliser

    @property
    def rows(self) -> int:
        """Number of scalar rows: ``len(times) · feature.dim``."""
        return int(self.times.size * self.feature.dim)

    def describe(self) -> dict[str, object]:
        d: dict[str, object] = {
            "name": self.name,
            "kind": self.kind,
            "times": self.times_spec
            if isinstance(self.times_spec, (str, int))
            else self.times.tolist(),
            "feature": self.feature.describe(),
        }
        if self.kind == "cost":
            d["param"] = self.param
            d["weight"] = self.weight
            if self.scale is not None:
                d["scale"] = self.scale
            if self.basis is not None:
                d["basis"] = self.basis.describe()
        return d


@dataclass
class Structure:
    """The problem's sparsity structure, inspectable before solving.

    Attributes:
        N: number of free variables ``T·n``.
        bandwidth: half-bandwidth of the Gauss–Newton matrix, ``(k+1)·n − 1``.
        rows: number of scalar rows per kind.
        terms: per term: name, kind, feature, dim, number of time steps, rows.
    """

    N: int
    bandwidth: int
    rows: dict[str, int]
    terms: list[dict[str, object]] = field(default_factory=list)


class MotionProblem:
    """A k-order constrained trajectory optimization problem.

    Args:
        robot: the robot model.
        T: number of optimised configurations (1 ≤ T ≤ :data:`ikkt.task.MAX_T`).
        tau: time step [s] (> 0).
        order: k ∈ {0, 1, 2}: the highest feature order (velocities need 1, accelerations 2).
        x0: start configuration; the prefix is ``x0`` repeated ``k`` times (at rest).
            Default: ``robot.home``.
        prefix: ``(k, n)`` explicit prefix ``x_{1-k}..x_0`` (e.g. to start with a velocity);
            overrides ``x0``.
        name: label for reports.
        scaling: ``"none"`` (default: raw costs ``θ·weight·Σ‖φ‖²``) or ``"auto"`` (each cost
            term normalised by its feature's typical magnitude and its number of time steps,
            :mod:`ikkt.scaling`); :meth:`add_cost` can choose per term.

    Attributes:
        task: the :class:`ikkt.task.Task` the problem was built from, if any.

    Raises:
        InvalidInputError: T < 1, tau ≤ 0, order outside 0..2, or bad x0/prefix shapes/values
            (NaN/inf, complex, or a configuration outside the joint limits).
    """

    def __init__(
        self,
        robot: Robot,
        T: int,
        tau: float = 0.1,
        order: int = 2,
        x0: ArrayLike | None = None,
        prefix: ArrayLike | None = None,
        name: str = "problem",
        scaling: Scaling = "none",
    ) -> None:
        if not isinstance(robot, Robot):
            raise InvalidInputError(
                f"MotionProblem needs a Robot first, got {type(robot).__name__}: e.g. "
                "MotionProblem(ikkt.robots.panda(), T=50)"
            )
        if not isinstance(name, str):
            raise InvalidInputError(f"problem name must be a string, got {name!r}")
        T = horizon_steps(T, "horizon T")
        if not isinstance(order, (int, np.integer)) or order not in (0, 1, 2):
            raise InvalidInputError(f"order k must be 0, 1 or 2, got {order!r}")
        tau_f = float(as_float_array(tau, "tau", ()))
        if tau_f <= 0:
            raise InvalidInputError(f"time step tau must be > 0, got {tau}")
        self.robot = robot
        self.n = robot.n
        self.T = T
        self.tau = tau_f
        self.order = int(order)
        self.name = name
        self.scaling: Scaling = check_scaling(scaling)
        self.task: Task | None = None
        self.terms: list[Term] = []
        self._params: list[str] = []
        self._layout: Layout | None = None
        self.set_prefix(x0=x0, prefix=prefix)

    # ------------------------------------------------------------------ setup
    @property
    def prefix_len(self) -> int:
        return self.order

    @property
    def N(self) -> int:
        """Number of free variables ``T·n``."""
        return self.T * self.n

    @property
    def extended_size(self) -> int:
        """Length ``(k + T)·n`` of the extended variable vector ``[prefix; x_1; …; x_T]``."""
        return (self.T + self.order) * self.n

    @property
    def first_free(self) -> int:
        """Index of ``x_1``'s first coordinate in the extended variable vector (``k·n``)."""
        return self.order * self.n

    @property
    def term_names(self) -> tuple[str, ...]:
        """Names of the terms, in order."""
        return tuple(t.name for t in self.terms)

    @property
    def bandwidth(self) -> int:
        """Half-bandwidth of the Gauss–Newton matrix."""
        return (self.order + 1) * self.n - 1

    def set_prefix(self, x0: ArrayLike | None = None, prefix: ArrayLike | None = None) -> None:
        """Set the fixed configurations before ``x_1`` (see the class docstring).

        Raises:
            InvalidInputError: a wrong shape, NaN/inf, or a configuration outside the joint
                limits (naming the joint, its value and its limits; as ``Robot(home=...)``).
        """
        k, n = self.order, self.n
        start = self.robot.home if x0 is None else self.robot.check_configuration(x0, "x0")
        if prefix is not None:
            pre = as_float_array(prefix, "prefix", (k, n))
            for i, row in enumerate(pre):
                self.robot.check_limits(row, f"prefix[{i}]")
        else:
            pre = np.tile(start, (k, 1))
        if k == 0 or prefix is None:
            self.robot.check_limits(start, "x0")
        self.prefix = pre
        self.x0 = pre[-1].copy() if k > 0 else start.copy()

    def resolve_times(self, times: TimeSpec) -> NDArray[np.intp]:
        """Time steps of a selection.

        ``"all"``: 1..T; ``"final"``: T; an int ``t`` in 1..T or negative from the end (−1 = T);
        a ``range`` or sequence of such ints (``range(C, T + 1)`` = from C to the end).
        """
        return time_steps(times, self.T)

    def _add(
        self,
        feature: Feature,
        times: TimeSpec,
        kind: Kind,
        name: str | None,
        param: str | None = None,
        weight: float = 1.0,
        default_name: str | None = None,
    ) -> Term:
        check_usable(feature)  # a Feature, with a robot
        for what, value in (("name", name), ("param", param or default_name)):
            if value is not None and (not isinstance(value, str) or not value):
                raise InvalidInputError(
                    f"term {what} must be a non-empty string, got {value!r} "
                    f"(feature {feature.name!r})"
                )
        if feature.order > self.order:
            raise InvalidInputError(
                f"feature {feature.name!r} has order {feature.order} but the problem has order "
                f"k={self.order}; create the MotionProblem with order={feature.order}"
            )
        if not self.robot.same_model(feature.robot):
            raise InvalidInputError(
                f"feature {feature.name!r} was built for robot {feature.robot.name!r} "
                f"({feature.robot.identity['model_sha256']}), not for this problem's robot "
                f"{self.robot.name!r} ({self.robot.identity['model_sha256']}); build the feature "
                "with the problem's robot"
            )
        base = name or default_name or feature.name
        tname, i = base, 2
        existing = {t.name for t in self.terms}
        if name is not None and name in existing:
            raise InvalidInputError(f"a term named {name!r} exists already")
        while tname in existing:
            tname, i = f"{base}#{i}", i + 1
        ts = self.resolve_times(times)
        w = float(as_float_array(weight, "weight", ()))
        if kind == "cost" and w < 0:
            raise InvalidInputError(f"cost weight must be ≥ 0, got {weight}")
        term = Term(tname, feature, kind, ts, param, w, times)
        self.terms.append(term)
        if param is not None and param not in self._params:
            self._params.append(param)
        self._layout = None
        return term

    def add_cost(
        self,
        feature: Feature,
        times: TimeSpec = "all",
        param: str | None = None,
        weight: float = 1.0,
        name: str | None = None,
        scaling: Scaling | None = None,
        scale: float | None = None,
        basis: TimeBasis | Mapping[str, object] | None = None,
    ) -> Term:
        """Add ``θ_param · weight · Σ_t ‖φ_t‖²`` (raw) or its normalised form.

        Args:
            feature: the feature.
            times: time selection (see :meth:`resolve_times`).
            param: parameter name (default: the term's name). Terms sharing a name share θ.
            weight: a fixed factor on the parameter.
            name: term name (default: ``param`` if given, else the feature's name; made unique).
            scaling: ``"auto"`` or ``"none"`` for this term (default: the problem's).
            scale: the feature's typical magnitude [its unit], > 0: the term is normalised by it
                (``θ·weight·Σ_t‖φ_t‖² / (|times|·scale²)``) instead of by the rule's.
            basis: a time basis (:class:`ikkt.timebasis.TimeBasis` or its table
                ``{kind, count, width}``): parameters ``param[0..J−1]`` with
                ``w_t = Σ_j θ_j b_j(t)`` instead of one constant θ.

        Raises:
            InvalidInputError: a negative weight, a scale ≤ 0, or a bad basis (count < 1,
                width ≤ 0, more basis functions than time steps).
        """
        tb = (
            None
            if basis is None
            else basis_from_spec(dict(basis) if isinstance(basis, Mapping) else basis)
        )
        if tb is not None:
            tb.check(self.resolve_times(times), name or param or feature.name)
        mode = self.scaling if scaling is None else check_scaling(scaling)
        s = None if scale is None else float(as_float_array(scale, "scale", ()))
        if s is not None and s <= 0:
            raise InvalidInputError(f"cost scale must be > 0, got {scale!r}")
        term = self._add(feature, times, "cost", name, None, weight, default_name=param)
        term.param = param or term.name
        term.basis = tb
        for pname in term.params:
            if pname not in self._params:
                self._params.append(pname)
        if s is None and mode == "auto":
            s = typical_scale(feature, self.T * self.tau, self.x0).scale
        if s is not None:
            term.scale, term.scale_given = s, scale is not None
            term.normaliser = term_scale_normaliser(s, int(term.times.size))
        return term

    def add_eq(self, feature: Feature, times: TimeSpec = "all", name: str | None = None) -> Term:
        """Add the equality constraint ``φ_t = 0`` at the selected times."""
        return self._add(feature, times, "eq", name)

    def add_ineq(self, feature: Feature, times: TimeSpec = "all", name: str | None = None) -> Term:
        """Add the inequality constraint ``φ_t ≤ 0`` at the selected times."""
        return self._add(feature, times, "ineq", name)

    def term(self, name: str) -> Term:
        """The term called ``name``."""
        for t in self.terms:
            if t.name == name:
                return t
        raise InvalidInputError(f"no term {name!r}; terms: {', '.join(self.term_names)}")

    # ------------------------------------------------------------------ parameters
    @property
    def parameters(self) -> tuple[str, ...]:
        """Cost parameter names, in order of first use (the order of θ)."""
        return tuple(self._params)

    def theta_vector(self, theta: ArrayLike | Mapping[str, float] | None) -> Array:
        """θ as a ``(p,)`` vector from a mapping by name, an array, or None (all ones).

        Raises:
            UnknownParameterError: a name not in :attr:`parameters`, or a missing one.
            InvalidInputError: wrong length, NaN/inf or negative values.
        """
        names = self.parameters
        if theta is None:
            return np.ones(len(names))
        if isinstance(theta, Mapping):
            unknown = [k for k in theta if k not in names]
            if unknown:
                raise UnknownParameterError(
                    f"unknown parameter(s) {unknown}; the problem's parameters are {list(names)}"
                )
            missing = [k for k in names if k not in theta]
            if missing:
                raise UnknownParameterError(f"theta has no value for parameter(s) {missing}")
            vec = as_float_array([theta[k] for k in names], "theta", (len(names),))
        else:
            vec = as_float_array(not_a_result(theta), "theta", (len(names),))
        if np.any(vec < 0):
            raise InvalidInputError(f"theta must be ≥ 0, got {vec}")
        return vec

    def param_matrix(self) -> sp.csr_matrix:
        """``A`` (``(m, p)`` sparse): cost row weights are ``w = A θ``."""
        lay = self.layout()
        return lay.A

    def weights(self, theta: ArrayLike | Mapping[str, float] | None) -> Array:
        """Row weights ``w = A θ`` of all cost rows."""
        return np.asarray(self.layout().A @ self.theta_vector(theta))

    def cost_weights(self, theta: ArrayLike | Mapping[str, float] | None) -> list[Array]:
        """Row weights ``w = A θ`` per cost term, each ``(nt, dim)``, in term order."""
        w = self.weights(theta)
        out, off = [], 0
        for t in self.terms:
            if t.kind == "cost":
                out.append(w[off : off + t.rows].reshape(t.times.size, t.feature.dim))
                off += t.rows
        return out

    # ------------------------------------------------------------------ environment
    def env_spec(self) -> dict[str, tuple[int, ...]]:
        """Environment values the features read, with their shapes."""
        if self._layout is not None and self._layout.env_spec is not None:
            return dict(self._layout.env_spec)
        spec: dict[str, tuple[int, ...]] = {}
        for t in self.terms:
            for k, shape in t.feature.env_spec().items():
                if k in spec and spec[k] != shape:
                    raise InvalidInputError(
                        f"environment value {k!r} is read with shapes {spec[k]} and {shape}"
                    )
                spec[k] = shape
        if self._layout is not None:
            self._layout.env_spec = dict(spec)  # cached with the structure (reset by _add)
        return spec

    def check_env(self, y: Mapping[str, ArrayLike] | None) -> dict[str, Array]:
        """Validate ``y`` against :meth:`env_spec` and convert to float arrays.

        Raises:
            MissingEnvironmentError: a needed value is missing (names it, the terms using it and
                a given name close to it, a likely typo).
            InvalidInputError: wrong shape or NaN/inf.
        """
        if y is not None and not isinstance(y, Mapping):
            raise InvalidInputError(
                f"y must be a mapping from environment names to values, got {type(y).__name__}"
            )
        y = dict(y or {})
        out: dict[str, Array] = {}
        for k, shape in self.env_spec().items():
            if k not in y:
                users = [t.name for t in self.terms if k in t.feature.env_spec()]
                raise MissingEnvironmentError(
                    f"environment value {k!r} (shape {shape}) is needed by term(s) {users} "
                    f"but missing from y{unread_names(y, self.env_spec())}"
                )
            out[k] = as_float_array(y[k], f"y[{k!r}]", shape)
        extra = [k for k in y if k not in out]
        if extra:  # one y may serve several problems: values no feature reads are ignored
            log.debug("environment values not read by %s: %s", self.name, extra)
        return out

    # ------------------------------------------------------------------ structure
    def layout(self) -> Layout:
        """The cached structure (:class:`ikkt.layout.Layout`), built on first use."""
        if self._layout is None:
            if not self.terms:
                raise InvalidInputError("the problem has no terms; add costs or constraints")
            self._layout = Layout(self)
        return self._layout

    def structure(self) -> Structure:
        """The sparsity structure (rows per kind, bandwidth, term table)."""
        rows: dict[str, int] = {k: sum(t.rows for t in self.terms if t.kind == k) for k in KINDS}
        return Structure(
            N=self.N,
            bandwidth=self.bandwidth,
            rows=rows,
            terms=[
                {
                    "name": t.name,
                    "kind": t.kind,
                    "feature": type(t.feature).__name__,
                    "dim": t.feature.dim,
                    "steps": int(t.times.size),
                    "rows": t.rows,
                    "param": t.param,
                }
                for t in self.terms
            ],
        )

    def describe(self) -> dict[str, object]:
        """JSON-friendly description of the problem."""
        return {
            "name": self.name,
            "robot": {
                "name": self.robot.name,
                "joints": list(self.robot.joint_names),
                "source": self.robot.source,
                "identity": self.robot.identity,
            },
            "T": self.T,
            "tau": self.tau,
            "order": self.order,
            "scaling": self.scaling,
            "prefix": self.prefix.tolist(),
            "parameters": list(self.parameters),
            "env": {k: list(v) for k, v in self.env_spec().items()},
            "terms": [t.describe() for t in self.terms],
        }

    # ------------------------------------------------------------------ evaluation
    def check_trajectory(self, x: ArrayLike, name: str = "x") -> Array:
        """``x`` as a finite ``(T, n)`` array, or raise :class:`InvalidInputError`."""
        return as_float_array(x, name, (self.T, self.n))

    def extended(self, x: Array, prefix: Array | None = None) -> Array:
        """``[prefix; x]`` as ``(k + T, n)`` (``prefix`` default: the problem's)."""
        pre = self.prefix if prefix is None else prefix
        if not self.order:
            return np.array(x, copy=True)
        if isinstance(x, np.ndarray) and isinstance(pre, np.ndarray) and x.ndim == pre.ndim == 2:
            # np.vstack's result without its Python overhead (called every evaluation)
            return np.concatenate([pre, x], axis=0)
        return np.vstack([pre, x])

    def evaluate(
        self,
        x: ArrayLike,
        y: Mapping[str, ArrayLike] | None = None,
        env_checked: bool = False,
        prefix: ArrayLike | None = None,
        jacobians: bool = True,
    ) -> Evaluation:
        """Evaluate every term at trajectory ``x`` (``(T, n)``) and environment ``y``.

        Args:
            x: ``(T, n)`` configurations.
            y: environment values by name.
            env_checked: ``y`` was already validated by :meth:`check_env` (skip the checks).
            prefix: ``(k, n)`` configurations before ``x_1`` (default: the problem's), e.g. a
                demonstration that started elsewhere.
            jacobians: also compute the Jacobians (``False``: values only, e.g. for a
                line-search trial; :meth:`Evaluation.complete` adds them later).
        """
        xa = self.check_trajectory(x)
        pre = None if prefix is None else as_float_array(prefix, "prefix", (self.order, self.n))
        env: dict[str, Array] = (
            {k: np.asarray(v, dtype=float) for k, v in (y or {}).items()}
            if env_checked
            else self.check_env(y)
        )
        lay = self.layout()
        pre_used = self.prefix if pre is None else pre
        ctx = evaluation_context(self, lay, self.extended(xa, pre_used), env)
        terms = lay.term_evaluations(self.terms, ctx, jacobians)
        return Evaluation(self, xa, pre_used, env, terms, context=ctx)

    def initial_trajectory(self) -> Array:
        """The default initialisation: ``x0`` repeated ``T`` times."""
        return np.tile(self.x0, (self.T, 1))

    # ------------------------------------------------------------------ task files
    def to_task(self, **extra: Any) -> Task:
        """The problem as a :class:`ikkt.task.Task` (:func:`ikkt.task.problem_to_task`)."""
        from .task import problem_to_task

        return problem_to_task(self, **extra)

    @classmethod
    def from_task(cls, task: Task | str | Path) -> MotionProblem:
        """The problem of a task (a :class:`ikkt.task.Task` or a task file's path)."""
        from .task import Task, load_task

        return (task if isinstance(task, Task) else load_task(task)).problem()
