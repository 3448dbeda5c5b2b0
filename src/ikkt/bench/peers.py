"""Peer comparisons: ikkt's solver against KOMO (rai's ``robotic`` 0.4.2), crocoddyl +
mim-solvers (CSQP), CasADi + IPOPT and SciPy SLSQP; its learning against bilevel CMA-ES and a
KKT-residual Adam.

Run ``python benchmarks/bench_peers.py [--json PATH] [--quick]`` (or ``ikkt bench peers``). Returns
and writes a JSON list of rows::

    {"benchmark", "task", "T", "tool", "median_s", "runs", "ratio_to_ikkt",
     "solution_max_diff", "param_rel_error", ...extra diagnostics}

``ratio_to_ikkt`` = the tool's median wall time / ikkt's median on the same benchmark, task
and ``T`` (both timed alternately, A B A B, after one untimed warm-up run of each).

Forward benchmarks (task ``panda_reach``: :func:`ikkt.experiments.reach.reach_problem`):

* ``forward-komo``: the same problem built in KOMO (:func:`komo_reach`) and solved with
  ``ry.NLP_Solver`` at ``stopTolerance = 1e-8`` (:data:`KOMO_TOL`), ikkt at its default
  :class:`~ikkt.OptimizerOptions`. ``forward-komo-default-tol``: KOMO at its default
  ``stopTolerance = 1e-2`` (full run only). ``solution_max_diff`` is ``max |x_tool − x_ikkt|``
  [rad] over all joints and times.
* ``forward-scipy``: the same ikkt problem through ``scipy.optimize.minimize(method="SLSQP")``
  with ikkt's own feature values and Jacobians (:func:`solve_slsqp`).

Inverse benchmark (task ``panda_reach_3param``: :func:`inverse_problem`, exact optimal
demonstrations at a known θ*):

* ``ikkt``: :func:`ikkt.learn` (simplex QP);
* ``kkt-gd``: projected Adam on the same KKT residual ``Σ_d ‖2M_dθ + J_dᵀλ_d‖²`` over θ (on
  the simplex) and λ (≥ 0 on inequalities) jointly (:func:`learn_kkt_gd`);
* ``cma-es``: bilevel CMA-ES (``cma``) over θ = softmax(z) with ``ikkt.optimize`` inside
  (warm-started from each demonstration), minimising the mean squared joint distance to the
  demonstrations (:func:`learn_cma`).

  ``param_rel_error`` is ``max_j |θ̂_j − θ*_j| / θ*_j`` (both normalised to ``Σθ = 1``);
  ``solution_max_diff`` is ``max_j |θ̂_j − θ̂_ikkt,j|``.

The same three learners on the box-sliding task (task ``box_slide``:
:func:`box_slide_inverse_setup`, the reduced scene of ``ikkt reproduce box-slide --quick``,
T = 20, with exact demonstrations at its θ*; :func:`inverse_box_slide`). ``pos C`` is
unidentifiable by construction (the ``touch`` equality fixes what it measures): CMA-ES holds
it fixed, kkt-gd leaves it out, ikkt's learn flags it, and the errors are over the other seven
parameters (normalised to Σ = 1 over them). The CMA-ES and kkt-gd rows also report
``seconds_to_error`` (first time their θ̂ reached each error level) and kkt-gd's error after
100× ikkt's time.

KOMO and CMA-ES are optional: ``pip install -e '.[bench]'`` and, for ``robotic``, the system
LAPACK (``apt-get install -y liblapack3``). See docs/benchmarks.md ("Peers") for the alignment
and results.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ikkt import progress
from ikkt.cli.args import ArgumentParser, output_path
from ikkt.errors import IkktError

Array = NDArray[np.float64]

#: KOMO's stopTolerance for the main comparison (its default 1e-2 stops far from the optimum)
KOMO_TOL = 1e-8
KOMO_DEFAULT_TOL = 1e-2
#: forward rows report ``same_solution`` when ``max |x_tool − x_ikkt| ≤`` this [rad]
SAME_SOLUTION_TOL = 1e-3
INSTALL_HINT = (
    "install the benchmark extras with `pip install -e '.[bench]'` (robotic==0.4.2, cma, lxml) "
    "and the system LAPACK that robotic links against with `apt-get install -y liblapack3`"
)
ROW_KEYS = (
    "benchmark",
    "task",
    "T",
    "tool",
    "median_s",
    "runs",
    "ratio_to_ikkt",
    "solution_max_diff",
    "param_rel_error",
)


class PeerDependencyError(IkktError, ImportError):
    """An optional peer package (robotic, lxml, cma) is missing or cannot be loaded."""


def _import_robotic() -> Any:
    try:
        import robotic as ry  # type: ignore[import-not-found]
        from robotic.tools import urdf_io  # type: ignore[import-not-found]  # noqa: F401
    except (ImportError, OSError) as exc:
        raise PeerDependencyError(
            f"the KOMO comparison needs rai's `robotic` package and `lxml` ({exc}); " + INSTALL_HINT
        ) from exc
    return ry


def _import_cma() -> Any:
    try:
        import cma  # type: ignore[import-not-found]
    except ImportError as exc:
        raise PeerDependencyError(
            f"the CMA-ES comparison needs the `cma` package ({exc}); " + INSTALL_HINT
        ) from exc
    return cma


# ============================================================================ KOMO: the robot
def komo_panda_config() -> Any:
    """example-robot-data's ``panda.urdf`` loaded into a rai ``ry.Config``.

    Loaded with rai's own importer (``robotic.tools.urdf_io.URDFLoader``) after removing the
    ``visual``/``collision`` elements (meshes are irrelevant for kinematics and would need
    ``package://`` resolution) and turning the two finger joints into fixed joints (ikkt's
    :func:`ikkt.robots.panda` locks them at 0). The joint state is left at 0; set it with
    ``C.setJointState``.
    """
    ry = _import_robotic()
    from lxml import etree  # type: ignore[import-not-found]
    from robotic.tools.urdf_io import URDFLoader  # type: ignore[import-not-found]

    from ikkt.robots import robots_dir

    src = robots_dir() / "panda_description" / "urdf" / "panda.urdf"
    tree = etree.parse(str(src))
    root = tree.getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for j in root.findall("joint"):
        if j.attrib.get("name", "").startswith("panda_finger_joint"):
            j.attrib["type"] = "fixed"
            for tag in ("limit", "axis", "mimic", "safety_controller", "dynamics"):
                for e in j.findall(tag):
                    j.remove(e)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "panda.urdf")
        tree.write(path)
        with contextlib.redirect_stdout(io.StringIO()):  # the loader prints link/joint lists
            loader = URDFLoader(path, visualsOnly=True)
    C = loader.C
    assert isinstance(C, ry.Config)
    return C


# ============================================================================ KOMO: the problem
@dataclass
class KomoProblem:
    """A KOMO built from an ikkt problem (see :func:`komo_reach`).

    Attributes:
        komo: the ``ry.KOMO``.
        config: the ``ry.Config`` it was built from (keep it alive with the KOMO).
        rows: per ikkt term name, ``(nt, dim)`` indices of the matching rows of
            ``komo.nlp().evaluate(x)`` (joint limits have none: KOMO uses box bounds).
        cost_scale: per term with rows, the factor with ``φ_komo = cost_scale · φ_ikkt``
            (constraint terms: the constraint scale, 1 in the aligned form).
        types: ``(rows,)`` the NLP row types as strings (``"sos"``, ``"eq"``, ``"ineq"``).
    """

    komo: Any
    config: Any
    rows: dict[str, NDArray[np.intp]]
    cost_scale: dict[str, float]
    types: NDArray[np.str_] = field(default_factory=lambda: np.zeros(0, dtype=str))


def _times(pb: Any, term: Any) -> list[list[float]]:
    """KOMO time arguments covering exactly ``term.times`` (1..T ↔ slices 0..T−1 ↔ t/T)."""
    T = pb.T
    ts = term.times
    if ts.size == T:
        return [[]]  # all slices
    out: list[list[float]] = []
    start = prev = int(ts[0])
    for t in [*map(int, ts[1:]), None]:
        if t is not None and t == prev + 1:
            prev = t
            continue
        out.append([start / T] if start == prev else [start / T, prev / T])
        if t is not None:
            start = prev = t
    return out


def _resolve(target: Any, y: Mapping[str, Any]) -> Array:
    if target.name is not None:
        return np.asarray(y[target.name], dtype=float)
    return np.asarray(target.const, dtype=float)


def komo_reach(
    pb: Any,
    y: Mapping[str, Any],
    theta: Mapping[str, float] | None = None,
    config: Any = None,
    *,
    control_scale: float | None = None,
    constraint_scale: float = 1.0,
) -> KomoProblem:
    """The ikkt problem ``pb`` (the reach task's terms) in KOMO, with the same objective.

    ``control_scale`` and ``constraint_scale`` give rai's tutorial form instead (see
    :mod:`ikkt.bench.peer_komo_tutorial`): the acceleration cost as
    ``addControlObjective([], 2, control_scale)`` (then ``φ_komo = cost_scale · φ_ikkt`` with
    ``cost_scale = control_scale · √τ_K · (τ/τ_K)²``, the objective ``cost_scale²/w`` times
    ikkt's) and every constraint row multiplied by ``constraint_scale`` (recorded in
    ``cost_scale`` under the term's name; the feasible set is the same).

    Supported terms (the ones of :func:`ikkt.experiments.reach.reach_problem`), translated as:

    * cost ``JointAcceleration`` (all joints, target 0) with weight ``w = θ·s`` →
      ``addObjective(times, FS.qItself, [], OT.sos, scale, order=2)`` with
      ``scale = √w · τ_K²/τ²``, ``τ_K = 1/T`` being KOMO's step with one phase of ``T``
      slices (KOMO divides by ``τ_K²``; ikkt by ``τ² = (duration/T)²``). Not
      ``addControlObjective``, which multiplies by an extra ``√τ_K``.
    * eq ``FramePosition`` (no offset) → ``FS.position`` with the same target, scale 1.
    * ineq ``SphereDistance`` (robot spheres vs a world sphere) → one sphere shape per robot
      sphere attached to the same link frame (same radius and offset), an obstacle sphere at
      ``y[center]`` with ``radius_b``, and ``FS.negDistance`` between each pair, target
      ``−margin``: KOMO's row is ``−(‖c_a − c_b‖ − r_a − r_b) + margin``, exactly ikkt's ``g``.
    * ineq ``JointLimits`` (margin 0) → KOMO's box bounds (the same URDF limits).

    Time ``t ∈ 1..T`` is KOMO slice ``t − 1`` (``times = [t/T]``); KOMO's prefix is the joint
    state of the config, set to ``pb.x0`` (ikkt's prefix is ``x0`` repeated: at rest).

    Raises:
        NotImplementedError: a term this translation does not cover.
    """
    ry = _import_robotic()
    C = config if config is not None else komo_panda_config()
    if tuple(C.getJointNames()) != tuple(pb.robot.joint_names):
        raise NotImplementedError(
            f"rai's joints {C.getJointNames()} differ from ikkt's {pb.robot.joint_names}"
        )
    if pb.order != 2 or not np.allclose(pb.prefix, pb.prefix[-1]):
        raise NotImplementedError("only order-2 problems starting at rest are translated")
    C.setJointState(pb.x0)
    # sphere shapes first (KOMO copies the configuration when it is constructed)
    sphere_names = _komo_spheres(ry, C, pb, y)
    b = _KomoBuilder(
        ry,
        ry.KOMO(C, 1.0, pb.T, 2, False),
        C,
        pb,
        y,
        sphere_names,
        control_scale,
        constraint_scale,
    )
    weights = iter(pb.cost_weights(theta))
    for term in pb.terms:
        if term.kind == "cost":
            b.cost(term, next(weights))
        else:
            b.constraint(term)
    return KomoProblem(b.komo, C, b.row_map(), b.cost_scale, b.types().astype(str))


def _komo_spheres(
    ry: Any, C: Any, pb: Any, y: Mapping[str, Any]
) -> dict[str, list[tuple[str, str]]]:
    """Sphere shapes in the rai configuration for every ``SphereDistance`` term: pair names."""
    from ikkt.features import SphereDistance

    sphere_names: dict[str, list[tuple[str, str]]] = {}
    for term in pb.terms:
        f = term.feature
        if term.kind == "ineq" and isinstance(f, SphereDistance):
            if f.other is not None or f.center is None:
                raise NotImplementedError("SphereDistance between two robot frames")
            ob = C.addFrame(f"peers_{term.name}_b")
            ob.setShape(ry.ST.sphere, [f.radius_b])
            ob.setPosition(_resolve(f.center, y).tolist())
            ob.setContact(1)
            pairs = []
            for k, sph in enumerate(f.spheres):
                sa = C.addFrame(f"peers_{term.name}_a{k}", sph.frame)
                sa.setShape(ry.ST.sphere, [float(sph.radius)])
                if sph.offset is not None:
                    sa.setRelativePosition(np.asarray(sph.offset).tolist())
                sa.setContact(1)
                pairs.append((f"peers_{term.name}_a{k}", f"peers_{term.name}_b"))
            sphere_names[term.name] = pairs
    return sphere_names


@dataclass
class _KomoBuilder:
    """Adds ikkt's terms to a KOMO object and remembers where each term's rows go."""

    ry: Any
    komo: Any
    C: Any
    pb: Any
    y: Mapping[str, Any]
    sphere_names: dict[str, list[tuple[str, str]]]
    control_scale: float | None
    constraint_scale: float
    cost_scale: dict[str, float] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=lambda: {"sos": 0, "eq": 0, "ineq": 0})
    blocks: list[tuple[str, str, Any]] = field(default_factory=list)  # (kind, term, row index)

    def _rows(self, kind: str, name: str, nt: int, dim: int) -> None:
        idx = self.counters[kind] + np.arange(nt * dim).reshape(nt, dim)
        self.counters[kind] += nt * dim
        self.blocks.append((kind, name, idx))

    def cost(self, term: Any, wt: Array) -> None:
        """A uniform-weight joint-acceleration cost (the only cost the translation covers)."""
        from ikkt.features import JointAcceleration

        ry, f, pb = self.ry, term.feature, self.pb
        if not (
            isinstance(f, JointAcceleration)
            and f.target.name is None
            and not np.any(f.target.const)
            and f.dim == pb.n
        ):
            raise NotImplementedError(f"cost term {term.name!r} ({type(f).__name__})")
        if not np.allclose(wt, wt.flat[0]):
            raise NotImplementedError("non-uniform cost weights")
        w0, tau_k = float(wt.flat[0]), 1.0 / pb.T
        if self.control_scale is None:
            scale = math.sqrt(w0) * tau_k**2 / pb.tau**2
            for times in _times(pb, term):
                self.komo.addObjective(times, ry.FS.qItself, [], ry.OT.sos, [scale], order=2)
            self.cost_scale[term.name] = math.sqrt(w0)  # φ_komo = √w · φ_ikkt
        else:  # KOMO's control objective: s·√τ_K·Δ²x/τ_K² (KOMO-NOTES.md)
            for times in _times(pb, term):
                self.komo.addControlObjective(times, 2, float(self.control_scale))
            cs = self.control_scale * math.sqrt(tau_k) * (pb.tau / tau_k) ** 2
            self.cost_scale[term.name] = cs
        self._rows("sos", term.name, term.times.size, f.dim)

    def constraint(self, term: Any) -> None:
        """A final-position equality, a sphere-obstacle inequality, or the joint limits."""
        from ikkt.features import FramePosition, JointLimits, SphereDistance

        ry, f, pb, nt, s = self.ry, term.feature, self.pb, term.times.size, self.constraint_scale
        if term.kind == "eq" and isinstance(f, FramePosition) and f.offset is None:
            target = _resolve(f.target, self.y)
            for times in _times(pb, term):
                self.komo.addObjective(times, ry.FS.position, [f.frame], ry.OT.eq, [s], target)
            self.cost_scale[term.name] = s
            self._rows("eq", term.name, nt, 3)
        elif term.kind == "ineq" and isinstance(f, SphereDistance):
            idx = np.empty((nt, f.dim), dtype=np.intp)
            for k, (a, b) in enumerate(self.sphere_names[term.name]):
                for times in _times(pb, term):
                    self.komo.addObjective(
                        times, ry.FS.negDistance, [a, b], ry.OT.ineq, [s], [-f.margin]
                    )
                idx[:, k] = self.counters["ineq"] + np.arange(nt)  # one objective per sphere
                self.counters["ineq"] += nt
            self.cost_scale[term.name] = s
            self.blocks.append(("ineq", term.name, idx))
        elif term.kind == "ineq" and isinstance(f, JointLimits):
            if f.margin != 0.0 or term.times.size != pb.T or f.dim != 2 * pb.n:
                raise NotImplementedError("joint limits with a margin or on some joints/times")
            lim = np.asarray(self.C.getJointLimits())
            if not (
                np.allclose(lim[0], pb.robot.lower, atol=1e-12)
                and np.allclose(lim[1], pb.robot.upper, atol=1e-12)
            ):
                raise NotImplementedError("rai's joint limits differ from ikkt's")
        else:
            raise NotImplementedError(f"term {term.name!r}: {term.kind} {type(f).__name__}")

    def types(self) -> Array:
        return np.array([str(t).split(".")[-1] for t in self.komo.nlp().getTypes()])

    def row_map(self) -> dict[str, NDArray[np.intp]]:
        """KOMO orders rows by objective, then time, then feature dimension: map per kind."""
        types = self.types()
        pos = {k: np.flatnonzero(types == k) for k in ("sos", "eq", "ineq")}
        rows: dict[str, NDArray[np.intp]] = {}
        for kind, name, idx in self.blocks:
            if idx.size and idx.max() >= pos[kind].size:
                raise RuntimeError(f"KOMO has fewer {kind} rows than expected")
            rows[name] = pos[kind][idx]
        for kind in pos:
            if pos[kind].size != self.counters[kind]:
                raise RuntimeError(
                    f"KOMO has {pos[kind].size} {kind} rows, the translation expected "
                    f"{self.counters[kind]}"
                )
        return rows


def _komo_eval(kp: KomoProblem, x: Array) -> tuple[Array, sp.csr_matrix]:
    phi, J = kp.komo.nlp().evaluate(np.ascontiguousarray(x, dtype=float).ravel())
    phi = np.asarray(phi, dtype=float)
    J = np.asarray(J, dtype=float)  # (nnz, 3) triplets (row, col, value)
    jac = sp.csr_matrix(
        (J[:, 2], (J[:, 0].astype(np.intp), J[:, 1].astype(np.intp))),
        shape=(phi.size, x.size),
    )
    return phi, jac


def komo_cost(kp: KomoProblem, x: Array) -> float:
    """KOMO's own objective (sum of squared ``sos`` rows) at trajectory ``x``."""
    phi, _ = _komo_eval(kp, x)
    s = phi[kp.types == "sos"]
    return float(s @ s)


def komo_alignment(pb: Any, y: Mapping[str, Any], kp: KomoProblem, x: Array) -> dict[str, float]:
    """Largest differences between ikkt's and KOMO's rows and Jacobians at trajectory ``x``.

    Cost rows are compared as ``cost_scale · φ_ikkt`` (KOMO's rows of the same objective).
    """
    ev = pb.evaluate(x, y)
    phi, jac = _komo_eval(kp, x)
    size, first = pb.extended_size, pb.prefix_len * pb.n
    dv = dj = 0.0
    for te in ev.terms:
        name = te.term.name
        if name not in kp.rows:
            continue
        s = kp.cost_scale.get(name, 1.0)
        idx = kp.rows[name].ravel()
        dv = max(dv, float(np.max(np.abs(phi[idx] - s * te.value.ravel()))))
        ji = te.blocks.to_sparse(size, first) * s
        dj = max(dj, float(abs(jac[idx] - ji).max()))
    return {"alignment_value_diff": dv, "alignment_jacobian_diff": dj}


@dataclass
class KomoResult:
    x: Array
    multipliers: dict[str, Array]
    seconds: float
    evals: int
    feasible: bool


def solve_komo(kp: KomoProblem, init: Array, tol: float = KOMO_TOL) -> KomoResult:
    """Solve with ``ry.NLP_Solver`` (rai's default method) from ``init``; duals per term."""
    ry = _import_robotic()
    t0 = time.perf_counter()
    solver = ry.NLP_Solver(kp.komo.nlp(), verbose=0)
    solver.setOptions(stopTolerance=tol)
    solver.setInitialization(np.ascontiguousarray(init, dtype=float).ravel())
    ret = solver.solve()
    dt = time.perf_counter() - t0
    x = np.asarray(ret.x, dtype=float).reshape(init.shape)
    dual = np.asarray(solver.dual, dtype=float)
    mult = {name: dual[idx] for name, idx in kp.rows.items() if kp.types[idx.flat[0]] != "sos"}
    return KomoResult(x, mult, dt, int(ret.evals), bool(ret.feasible))


# ============================================================================ KKT measures
def kkt_measures(
    pb: Any,
    y: Mapping[str, Any],
    x: Array,
    multipliers: Mapping[str, Array],
    theta: Mapping[str, float] | None = None,
) -> dict[str, float]:
    """Violation and KKT residual of ``x`` with the given multipliers, the same for all tools.

    ``∇L = ∇f + Σ J_hᵀκ + Σ J_gᵀλ`` over the terms with multipliers; a joint-limit term without
    multipliers (KOMO's box bounds) is handled as bounds: components of ``∇L`` at an active
    bound (``|x − bound| ≤ 1e-9``) pointing out of the box are dropped (their bound multiplier
    absorbs them). ``kkt_rel = ‖∇L‖∞ / ‖∇f‖∞``.
    """
    from ikkt.features import JointLimits

    ev = pb.evaluate(x, y)
    size, first = pb.extended_size, pb.prefix_len * pb.n
    w = pb.weights(theta)
    phi = ev.values("cost")
    gf = 2.0 * (ev.jacobian("cost").T @ (w * phi))
    gl = gf.copy()
    viol = 0.0
    bounds = False
    for te in ev.terms:
        t = te.term
        if t.kind == "cost":
            continue
        v = te.value
        viol = max(viol, float(np.max(np.abs(v)) if t.kind == "eq" else max(np.max(v), 0.0)))
        if t.name in multipliers:
            gl += te.blocks.to_sparse(size, first).T @ np.asarray(multipliers[t.name]).ravel()
        elif isinstance(t.feature, JointLimits):
            bounds = True
        else:
            raise KeyError(f"no multipliers for constraint term {t.name!r}")
    if bounds:
        xf = np.asarray(x).ravel()
        lo = np.tile(pb.robot.lower, pb.T)
        hi = np.tile(pb.robot.upper, pb.T)
        at_hi = (xf >= hi - 1e-9) & (gl < 0)
        at_lo = (xf <= lo + 1e-9) & (gl > 0)
        gl[at_hi | at_lo] = 0.0
    kkt = float(np.max(np.abs(gl)))
    gn = float(np.max(np.abs(gf)))
    return {
        "max_violation": viol,
        "kkt_abs": kkt,
        "kkt_rel": kkt / gn if gn > 0 else kkt,
        "cost_gradient_norm": gn,
    }


# ============================================================================ SciPy SLSQP
@dataclass
class ScipyResult:
    x: Array
    seconds: float
    iterations: int
    success: bool
    message: str


def solve_slsqp(
    pb: Any,
    y: Mapping[str, Any],
    theta: Mapping[str, float] | None = None,
    init: Array | None = None,
    maxiter: int = 2000,
    ftol: float = 1e-10,
) -> ScipyResult:
    """The ikkt problem through ``scipy.optimize.minimize(method="SLSQP")``.

    ``f = Σ wφ²`` with gradient ``2JᵀWΦ`` from ``problem.evaluate`` (cached per ``x``);
    equality rows as ``eq`` constraints and inequality rows (``g ≤ 0``) as ``−g ≥ 0``; the
    joint-limit rows (``JointLimits``) are passed as SLSQP's bounds instead (the same feasible
    set, and SLSQP treats bounds natively). SLSQP needs dense constraint Jacobians.
    """
    from scipy.optimize import Bounds, minimize

    from ikkt.features import JointLimits

    env = pb.check_env(y)
    w = pb.weights(theta)
    size, first = pb.extended_size, pb.prefix_len * pb.n
    T, n = pb.T, pb.n
    for t in pb.terms:
        if isinstance(t.feature, JointLimits) and (t.feature.margin != 0 or t.times.size != T):
            raise NotImplementedError("joint limits with margins or on some times")
    cache: dict[str, Any] = {}

    def ev_at(z: Array) -> Any:
        key = z.tobytes()
        if cache.get("key") != key:
            cache["key"] = key
            cache["ev"] = pb.evaluate(z.reshape(T, n), env, env_checked=True)
        return cache["ev"]

    def ineqs(ev: Any) -> list[Any]:
        return [te for te in ev.of_kind("ineq") if not isinstance(te.term.feature, JointLimits)]

    def fun(z: Array) -> float:
        p = ev_at(z).values("cost")
        return float(w @ (p * p))

    def jac(z: Array) -> Array:
        ev = ev_at(z)
        return np.asarray(2.0 * (ev.jacobian("cost").T @ (w * ev.values("cost"))))

    def h(z: Array) -> Array:
        return np.asarray(ev_at(z).values("eq"))

    def hj(z: Array) -> Array:
        return ev_at(z).jacobian("eq").toarray()

    def c(z: Array) -> Array:
        parts = [te.value.ravel() for te in ineqs(ev_at(z))]
        return -np.concatenate(parts) if parts else np.zeros(0)

    def cj(z: Array) -> Array:
        mats = [te.blocks.to_sparse(size, first) for te in ineqs(ev_at(z))]
        return -sp.vstack(mats).toarray() if mats else np.zeros((0, z.size))

    cons = []
    if any(t.kind == "eq" for t in pb.terms):
        cons.append({"type": "eq", "fun": h, "jac": hj})
    if any(t.kind == "ineq" and not isinstance(t.feature, JointLimits) for t in pb.terms):
        cons.append({"type": "ineq", "fun": c, "jac": cj})
    x0 = (pb.initial_trajectory() if init is None else np.asarray(init)).ravel().astype(float)
    lo, hi = np.tile(pb.robot.lower, T), np.tile(pb.robot.upper, T)
    t0 = time.perf_counter()
    r = minimize(
        fun,
        x0,
        jac=jac,
        method="SLSQP",
        bounds=Bounds(lo, hi),
        constraints=cons,
        options={"maxiter": maxiter, "ftol": ftol},
    )
    dt = time.perf_counter() - t0
    return ScipyResult(r.x.reshape(T, n), dt, int(r.nit), bool(r.success), str(r.message))


# ============================================================================ timing helpers
def _alternate(fns: Sequence[Callable[[], Any]], runs: int, warmup: bool = True) -> list[Any]:
    """Call each function ``runs`` times, alternating (A B A B …), after one warm-up each.

    Returns per function ``(times, last_result)``.
    """
    if warmup:
        for f in fns:
            f()
    times: list[list[float]] = [[] for _ in fns]
    last: list[Any] = [None] * len(fns)
    for _ in range(runs):
        for i, f in enumerate(fns):
            t0 = time.perf_counter()
            last[i] = f()
            times[i].append(time.perf_counter() - t0)
    return [(t, r) for t, r in zip(times, last, strict=True)]


def _row(
    benchmark: str,
    task: str,
    T: int,
    tool: str,
    times: list[float],
    ikkt_median: float,
    solution_max_diff: float | None,
    param_rel_error: float | None = None,
    **extra: Any,
) -> dict[str, Any]:
    med = float(statistics.median(times))
    row: dict[str, Any] = {
        "benchmark": benchmark,
        "task": task,
        "T": int(T),
        "tool": tool,
        "median_s": med,
        "runs": len(times),
        "ratio_to_ikkt": med / ikkt_median,
        "solution_max_diff": None if solution_max_diff is None else float(solution_max_diff),
        "param_rel_error": None if param_rel_error is None else float(param_rel_error),
    }
    for k, v in extra.items():
        if isinstance(v, (np.floating, np.integer, np.bool_)):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            v = None
        row[k] = v
    return row


# ============================================================================ forward benchmarks
def forward_komo(
    T: int, runs: int, tol: float = KOMO_TOL, benchmark: str = "forward-komo"
) -> list[dict[str, Any]]:
    """ikkt vs KOMO on the reach task at horizon ``T``: two rows."""
    from ikkt.experiments.reach import reach_problem
    from ikkt.solve import optimize

    pb, y = reach_problem(T=T)
    kp = komo_reach(pb, y)
    rng = np.random.default_rng(0)
    x_test = pb.initial_trajectory() + 0.1 * rng.standard_normal((pb.T, pb.n))
    align = komo_alignment(pb, y, kp, x_test)
    x0 = pb.initial_trajectory()
    (t_i, sol), (t_k, kr) = _alternate(
        [lambda: optimize(pb, None, y), lambda: solve_komo(kp, x0, tol)], runs
    )
    med_i = float(statistics.median(t_i))
    m_i = kkt_measures(pb, y, sol.x, sol.multipliers)
    m_k = kkt_measures(pb, y, kr.x, kr.multipliers)
    diff = float(np.max(np.abs(kr.x - sol.x)))
    task = "panda_reach"
    common = {"tau": pb.tau, "N": pb.N, **align}
    return [
        _row(
            benchmark,
            task,
            T,
            "ikkt",
            t_i,
            med_i,
            0.0,
            cost_ikkt=sol.cost,
            cost_komo=komo_cost(kp, sol.x),
            converged=sol.converged,
            iterations=sol.iterations,
            options="OptimizerOptions() defaults (tol 1e-6)",
            **m_i,
            **common,
        ),
        _row(
            benchmark,
            task,
            T,
            "komo",
            t_k,
            med_i,
            diff,
            cost_ikkt=pb.evaluate(kr.x, y).cost(),
            cost_komo=komo_cost(kp, kr.x),
            converged=kr.feasible,
            iterations=kr.evals,
            options=f"NLP_Solver stopTolerance={tol:g}, other options default",
            **m_k,
            **common,
        ),
    ]


def forward_scipy(T: int, runs: int, maxiter: int = 2000) -> list[dict[str, Any]]:
    """ikkt vs SciPy SLSQP on the reach task at horizon ``T``: two rows."""
    from ikkt.experiments.reach import reach_problem
    from ikkt.solve import optimize

    pb, y = reach_problem(T=T)
    optimize(pb, None, y)  # warm-up ikkt only (SLSQP has nothing to warm up and is slow)
    (t_i, sol), (t_s, sr) = _alternate(
        [lambda: optimize(pb, None, y), lambda: solve_slsqp(pb, y, maxiter=maxiter)],
        runs,
        warmup=False,
    )
    med_i = float(statistics.median(t_i))
    m_i = kkt_measures(pb, y, sol.x, sol.multipliers)
    ev_s = pb.evaluate(sr.x, y)
    viol_s = max(
        float(np.max(np.abs(ev_s.values("eq")), initial=0.0)),
        float(max(np.max(ev_s.values("ineq"), initial=0.0), 0.0)),
    )
    task = "panda_reach"
    rows = [
        _row(
            "forward-scipy",
            task,
            T,
            "ikkt",
            t_i,
            med_i,
            0.0,
            cost_ikkt=sol.cost,
            converged=sol.converged,
            iterations=sol.iterations,
            options="OptimizerOptions() defaults (tol 1e-6)",
            **m_i,
        ),
        _row(
            "forward-scipy",
            task,
            T,
            "scipy-slsqp",
            t_s,
            med_i,
            float(np.max(np.abs(sr.x - sol.x))),
            cost_ikkt=ev_s.cost(),
            converged=sr.success,
            iterations=sr.iterations,
            message=sr.message,
            max_violation=viol_s,
            options=f"SLSQP ftol=1e-10 maxiter={maxiter}, joint limits as bounds",
        ),
    ]
    # a failed peer's time is a time to failure, not a speed ratio (peer_rows.set_status)
    from .peer_rows import set_status

    set_status(rows[0], True, 0.0)
    set_status(rows[1], sr.success and viol_s <= 1e-6, rows[1]["solution_max_diff"])
    return rows


# ============================================================================ inverse benchmark
INVERSE_T = 20
INVERSE_DURATION = 2.0
THETA_STAR = {"acc": 0.5, "vel": 0.3, "posture": 0.2}


def inverse_problem(T: int = INVERSE_T, duration: float = INVERSE_DURATION) -> Any:
    """The reach task with three cost parameters: joint accelerations, velocities, posture.

    Fixed factors make each term contribute a comparable part of the cost at θ*; the final
    hand position (eq), the obstacle spheres (ineq, active at a few steps) and the joint
    limits (ineq) are as in :func:`ikkt.experiments.reach.reach_problem`.
    """
    from ikkt.experiments.reach import HAND, OBSTACLE_RADIUS, ROBOT_SPHERES
    from ikkt.features import (
        FramePosition,
        JointAcceleration,
        JointLimits,
        JointPosition,
        JointVelocity,
        SphereDistance,
    )
    from ikkt.problem import MotionProblem
    from ikkt.robots import panda

    rob = panda()
    tau = duration / T
    pb = MotionProblem(rob, T=T, tau=tau, order=2, name="panda_reach_3param")
    pb.add_cost(JointAcceleration(rob), "all", param="acc", weight=0.5 * tau)
    pb.add_cost(JointVelocity(rob), "all", param="vel", weight=tau)
    pb.add_cost(JointPosition(rob, target=rob.home), "all", param="posture", weight=tau)
    pb.add_eq(FramePosition(rob, HAND, target="target"), "final", name="reach")
    pb.add_ineq(
        SphereDistance(rob, list(ROBOT_SPHERES), center="obstacle", radius_b=OBSTACLE_RADIUS),
        "all",
        name="obstacle",
    )
    pb.add_ineq(JointLimits(rob), "all")
    return pb


def inverse_environments(D: int, seed: int = 3) -> list[dict[str, Array]]:
    """``D`` scenes: targets around the default one, the obstacle near the straight path."""
    from ikkt.experiments.reach import DEFAULT_TARGET, HAND
    from ikkt.robots import panda

    rob = panda()
    p0, _ = rob.frame_pose(rob.home, HAND)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(D):
        tgt = np.array(DEFAULT_TARGET) + rng.uniform(-0.08, 0.08, 3)
        out.append({"target": tgt, "obstacle": 0.5 * (p0 + tgt) + rng.uniform(-0.03, 0.03, 3)})
    return out


def inverse_demos(pb: Any, D: int) -> list[Any]:
    """Exactly optimal demonstrations at θ* (tolerances 1e-9)."""
    from ikkt.demos import Demonstration
    from ikkt.solve import OptimizerOptions, optimize

    opts = OptimizerOptions.with_tolerances(violation=1e-9, stationarity=1e-9)
    demos = []
    for i, y in enumerate(inverse_environments(D)):
        sol = optimize(pb, THETA_STAR, y, options=opts)
        if not sol.converged:
            raise RuntimeError(f"inverse benchmark demonstration {i}: {sol.reason}")
        demos.append(Demonstration.from_solution(pb, sol, y, name=f"d{i}"))
    return demos


def _proj_simplex(v: Array) -> Array:
    u = np.sort(v)[::-1]
    css = np.cumsum(u)
    k = np.arange(1, v.size + 1)
    rho = int(np.nonzero(u - (css - 1.0) / k > 0)[0][-1])
    return np.maximum(v - (css[rho] - 1.0) / (rho + 1), 0.0)


@dataclass
class LearnPeerResult:
    """A peer learner's result.

    Attributes:
        theta: θ̂ by parameter name (``Σθ = 1`` over the learned parameters; held parameters,
            if any, at their held value).
        iterations: Adam steps (``kkt-gd``) or inner forward solves (``cma-es``).
        loss: the learner's final loss.
        stop: why it stopped.
        evaluations: objective evaluations (``cma-es``; each is one forward solve per
            demonstration).
        trace: ``(seconds since the start, θ̂, loss)`` at every Adam step (``kkt-gd``) or
            CMA-ES generation (``cma-es``: its best point so far).
    """

    theta: dict[str, float]
    iterations: int
    loss: float
    stop: str
    evaluations: int = 0
    trace: list[tuple[float, dict[str, float], float]] = field(default_factory=list)


def learn_kkt_gd(
    pb: Any,
    demos: Sequence[Any],
    lr: float = 0.1,
    max_iterations: int = 20000,
    tol: float = 1e-12,
    options: Any = None,
    free: Sequence[str] | None = None,
    max_seconds: float = math.inf,
    trace: bool = False,
) -> LearnPeerResult:
    """Projected Adam on ``Σ_d ‖2M_dθ + J_{c,d}ᵀλ_d‖² / Σ_d ‖2M_dθ₀‖²`` over ``(θ, λ)`` jointly.

    Uses ikkt's KKT data (``M_d``, the active set and ``J_c``: :func:`ikkt.learning.kkt_system`
    with ``options``, default :class:`~ikkt.LearnOptions`, included in the timing); θ is
    projected onto the simplex ``θ ≥ 0, Σθ = 1`` and the inequality multipliers onto ``λ ≥ 0``
    after every step; ``θ₀`` is uniform. Only the parameters ``free`` (default all) are learned,
    the others are held at 0 (a parameter with a zero feature gradient must be left out: it
    would take all the weight and make the loss 0). Stops when the loss is below ``tol``, after
    ``max_iterations`` or after ``max_seconds``; ``trace`` records θ and the loss at every step.
    ``lr = 0.1`` was the fastest of {0.1, 0.01, 0.001}.
    """
    from ikkt.learning import LearnOptions, kkt_system

    t_start = time.perf_counter()
    names = list(pb.parameters)
    free = list(names if free is None else free)
    cols = [names.index(k) for k in free]
    opts = options or LearnOptions()
    systems = [kkt_system(pb, d, opts, keep_matrices=True) for d in demos]
    Ms: list[Array] = []
    Js: list[sp.csr_matrix] = []
    for s in systems:
        assert s.M is not None and s.jc is not None  # keep_matrices=True
        Ms.append(np.ascontiguousarray(s.M[:, cols]))
        Js.append(s.jc.tocsr())
    ineq = [s.active.inequality for s in systems]
    p = len(free)
    params: list[Array] = [np.full(p, 1.0 / p)] + [np.zeros(J.shape[0]) for J in Js]
    m1 = [np.zeros_like(q) for q in params]
    m2 = [np.zeros_like(q) for q in params]
    b1, b2, eps = 0.9, 0.999, 1e-12
    scale = sum(float(np.sum((2.0 * M @ params[0]) ** 2)) for M in Ms)
    loss = math.inf
    it = 0
    stop = "max_iterations"
    steps: list[tuple[float, Array, float]] = []
    for it in range(1, max_iterations + 1):
        th = params[0]
        rs = [2.0 * M @ th + J.T @ lam for M, J, lam in zip(Ms, Js, params[1:], strict=True)]
        loss = sum(float(r @ r) for r in rs) / scale
        if trace:
            steps.append((time.perf_counter() - t_start, th.copy(), loss))
        if loss < tol:
            stop = f"loss < {tol:g}"
            break
        grads = [sum(4.0 * M.T @ r for M, r in zip(Ms, rs, strict=True)) / scale] + [
            2.0 * (J @ r) / scale for J, r in zip(Js, rs, strict=True)
        ]
        for i, g in enumerate(grads):
            m1[i] = b1 * m1[i] + (1 - b1) * g
            m2[i] = b2 * m2[i] + (1 - b2) * g * g
            params[i] = params[i] - lr * (m1[i] / (1 - b1**it)) / (
                np.sqrt(m2[i] / (1 - b2**it)) + eps
            )
        params[0] = _proj_simplex(params[0])
        for i, mask in enumerate(ineq):
            params[i + 1] = np.where(mask, np.maximum(params[i + 1], 0.0), params[i + 1])
        if time.perf_counter() - t_start > max_seconds:
            stop = f"max_seconds={max_seconds:.3g}"
            break

    def full(th: Array) -> dict[str, float]:
        out = {k: 0.0 for k in names}
        out.update(zip(free, map(float, th), strict=True))
        return out

    return LearnPeerResult(
        full(params[0]), it, loss, stop, trace=[(t, full(th), v) for t, th, v in steps]
    )


def learn_cma(
    pb: Any,
    demos: Sequence[Any],
    max_evals: int = 600,
    seed: int = 1,
    free: Sequence[str] | None = None,
    held: Mapping[str, float] | None = None,
    inner_options: Any = None,
) -> LearnPeerResult:
    """Bilevel CMA-ES: ``min_z Σ_d mean((x*(θ(z), y_d) − x_d)²)``, ``θ(z) = softmax(z)``.

    The softmax runs over the parameters ``free`` (default all); the parameters ``held`` stay
    at the given values (any parameter in neither is 0). The inner ``x*`` is
    :func:`ikkt.optimize` with ``inner_options`` (default: default options), warm-started from
    the demonstration. CMA-ES from ``z = 0`` (uniform θ), ``σ₀ = 0.5``, stopping at ``tolfun
    1e-14``, ``tolx 1e-8`` or ``max_evals`` objective evaluations (each = ``D`` forward solves).
    """
    cma = _import_cma()
    from ikkt.solve import optimize

    t_start = time.perf_counter()
    names = list(pb.parameters)
    free = list(names if free is None else free)
    held = dict(held or {})
    count = [0]
    trace: list[tuple[float, dict[str, float], float]] = []

    def theta_of(z: Array) -> dict[str, float]:
        e = np.exp(np.asarray(z) - np.max(z))
        th = {k: 0.0 for k in names}
        th.update(zip(free, map(float, e / e.sum()), strict=True))
        th.update(held)
        return th

    def loss(z: Array) -> float:
        count[0] += 1
        th = theta_of(z)
        tot = 0.0
        for d in demos:
            sol = optimize(pb, th, d.y, init=d.x, options=inner_options)
            tot += float(np.mean((sol.x - d.x) ** 2))
        return tot

    es = cma.CMAEvolutionStrategy(
        np.zeros(len(free)),
        0.5,
        {"maxfevals": max_evals, "tolfun": 1e-14, "tolx": 1e-8, "verbose": -9, "seed": seed},
    )

    def record(e: Any) -> None:
        trace.append(
            (time.perf_counter() - t_start, theta_of(e.result.xbest), float(e.result.fbest))
        )

    es.optimize(loss, callback=record)
    stop = ", ".join(f"{k}={v}" for k, v in es.stop().items())
    return LearnPeerResult(
        theta_of(es.result.xbest),
        count[0] * len(demos),
        float(es.result.fbest),
        stop,
        evaluations=count[0],
        trace=trace,
    )


def inverse_bench(
    D: int, runs: int, cma_runs: int, cma_evals: int, T: int = INVERSE_T
) -> list[dict[str, Any]]:
    """ikkt's learn vs KKT-residual Adam vs bilevel CMA-ES: three rows."""
    from ikkt.learning import learn, relative_error

    pb = inverse_problem(T)
    demos = inverse_demos(pb, D)
    names = list(pb.parameters)
    star = THETA_STAR
    (t_i, res), (t_g, gd) = _alternate(
        [lambda: learn(pb, demos), lambda: learn_kkt_gd(pb, demos)], runs
    )
    t_c: list[float] = []
    cm = None
    for _ in range(cma_runs):  # no warm-up: each run is many forward solves
        t0 = time.perf_counter()
        cm = learn_cma(pb, demos, max_evals=cma_evals)
        t_c.append(time.perf_counter() - t0)
    assert cm is not None
    med_i = float(statistics.median(t_i))
    th_i = np.array([res.theta[k] for k in names])

    def err(th: Mapping[str, float]) -> float:
        return max(relative_error(th, star, names).values())

    def diff(th: Mapping[str, float]) -> float:
        v = np.array([th[k] for k in names])
        return float(np.max(np.abs(v / v.sum() - th_i)))

    task = "panda_reach_3param"
    common = {"demos": D, "theta_star": dict(star)}
    return [
        _row("inverse", task, T, "ikkt", t_i, med_i, 0.0, err(res.theta),
             theta=res.theta, options="learn() defaults (simplex QP)", **common),
        _row("inverse", task, T, "kkt-gd", t_g, med_i, diff(gd.theta), err(gd.theta),
             theta=gd.theta, iterations=gd.iterations, loss=gd.loss, stop=gd.stop,
             options="projected Adam lr=0.1, stop at normalised KKT loss < 1e-12", **common),
        _row("inverse", task, T, "cma-es", t_c, med_i, diff(cm.theta), err(cm.theta),
             theta=cm.theta, iterations=cm.iterations, evaluations=cm.evaluations,
             inner_solves=cm.iterations, loss=cm.loss, stop=cm.stop,
             options=f"cma sigma0=0.5, maxfevals={cma_evals}, tolfun=1e-14, tolx=1e-8, "
             "inner ikkt.optimize warm-started from the demonstration", **common),
    ]  # fmt: skip


# ============================================================================ inverse: box sliding
#: horizon of the box-sliding inverse benchmark (the reduced scene of ``reproduce(quick=True)``)
BOX_T = 20
#: ``pos C`` measures what the ``touch`` equality fixes: unidentifiable by construction
BOX_HELD = ("pos C",)
#: demonstrations (the first default placements) of the full run; the quick run uses 2
BOX_D = 3
#: CMA-ES evaluation caps of the full and quick runs (CMA-ES finishes its last generation)
BOX_CMA_EVALS = 1500
BOX_CMA_EVALS_QUICK = 20
#: CMA-ES's inner forward tolerances (stationarity and violation) on the box-sliding task: at
#: the default 1e-6 its loss floors at about 1e-12 and θ̂ at about 1e-3 relative error
BOX_CMA_INNER_TOL = 1e-9


@dataclass
class BoxSlideInverse:
    """The box-sliding inverse benchmark's data (:func:`box_slide_inverse_setup`).

    Attributes:
        problem: :func:`ikkt.experiments.box_slide.box_slide_problem` at ``T``.
        demos: exact demonstrations at θ* (:func:`ikkt.experiments.box_slide.generate_demos`).
        free: the identifiable parameters (all but :data:`BOX_HELD`): learned and scored.
        held: the parameters CMA-ES holds fixed, at θ*'s ratio to ``Σ_free θ*`` (they do not
            change the optimal motions: their feature and its gradient are 0 at every
            feasible point).
        theta_star: θ* normalised to ``Σ = 1`` over ``free``.
        learn_options: ikkt's settings (:func:`ikkt.experiments.box_slide.learn_options`).
        placements: the placements' names.
    """

    problem: Any
    demos: list[Any]
    free: tuple[str, ...]
    held: dict[str, float]
    theta_star: dict[str, float]
    learn_options: Any
    placements: list[str]


def box_slide_inverse_setup(D: int, T: int = BOX_T) -> BoxSlideInverse:
    """The box-sliding task at ``T`` with the first ``D`` default placements, exact demos at θ*.

    The demonstrations are the scene's own forward solves (the best of two starts,
    :func:`ikkt.experiments.box_slide.solve_scene`, tolerances 1e-10).
    """
    from ikkt.experiments import box_slide as bs
    from ikkt.learning import normalised

    pb = bs.box_slide_problem(T=T)
    placements = bs.default_placements()[:D]
    demos, _ = bs.generate_demos(pb, placements, bs.THETA_TRUE)
    free = tuple(k for k in pb.parameters if k not in BOX_HELD)
    total = sum(bs.THETA_TRUE[k] for k in free)
    return BoxSlideInverse(
        problem=pb,
        demos=demos,
        free=free,
        held={k: bs.THETA_TRUE[k] / total for k in BOX_HELD},
        theta_star=normalised(bs.THETA_TRUE, free),
        learn_options=bs.learn_options(noisy=False),
        placements=[p.name for p in placements],
    )


def _seconds_to(
    trace: Sequence[tuple[float, Mapping[str, float], float]],
    error: Callable[[Mapping[str, float]], float],
    level: float,
) -> float | None:
    """The first time in ``trace`` with ``error(θ) ≤ level`` (``None``: never)."""
    for t, th, _ in trace:
        if error(th) <= level:
            return float(t)
    return None


def _time_inverse_peers(
    st: BoxSlideInverse, runs: int, cma_runs: int, cma_evals: int
) -> tuple[list[float], Any, list[float], Any, list[float], Any]:
    """Times and results of ikkt's learn, kkt-gd (alternating runs) and CMA-ES (its own runs)."""
    from ikkt.learning import learn
    from ikkt.solve import OptimizerOptions

    tol = BOX_CMA_INNER_TOL
    inner = OptimizerOptions.with_tolerances(violation=tol, stationarity=tol)
    pb, demos, free = st.problem, st.demos, st.free
    (t_i, res), (t_g, gd) = _alternate(
        [
            lambda: learn(pb, demos, st.learn_options),
            lambda: learn_kkt_gd(pb, demos, options=st.learn_options, free=free),
        ],
        runs,
    )
    t_c: list[float] = []
    cm = None
    for _ in range(cma_runs):  # no warm-up: each run is many forward solves
        t0 = time.perf_counter()
        cm = learn_cma(pb, demos, max_evals=cma_evals, free=free, held=st.held, inner_options=inner)
        t_c.append(time.perf_counter() - t0)
    assert cm is not None
    return t_i, res, t_g, gd, t_c, cm


def inverse_box_slide(
    D: int, runs: int, cma_runs: int, cma_evals: int, T: int = BOX_T
) -> list[dict[str, Any]]:
    """ikkt's learn vs KKT-residual Adam vs bilevel CMA-ES on the box-sliding task: three rows.

    All three are scored on the identifiable parameters only (``pos C`` excluded: see
    :data:`BOX_HELD`), θ normalised to ``Σ = 1`` over them.
    """
    from ikkt.experiments import box_slide as bs
    from ikkt.learning import max_relative_error, normalised

    st = box_slide_inverse_setup(D, T)
    tol = BOX_CMA_INNER_TOL
    pb, free = st.problem, st.free
    t_i, res, t_g, gd, t_c, cm = _time_inverse_peers(st, runs, cma_runs, cma_evals)
    med_i = float(statistics.median(t_i))
    th_i = normalised(res.theta, free)

    def err(th: Mapping[str, float]) -> float:
        return max_relative_error(th, bs.THETA_TRUE, free)

    err_i = err(res.theta)
    # kkt-gd without its loss stop, for 100× ikkt's median time (a second, time-matched measure)
    gd_long = learn_kkt_gd(
        pb, st.demos, tol=0.0, options=st.learn_options, free=free, max_seconds=100 * med_i,
        trace=True, max_iterations=10**7,
    )  # fmt: skip
    levels = (1e-1, 1e-2, 1e-3, 1e-4, 1e-6, 1e-8)

    def diff(th: Mapping[str, float]) -> float:
        v = normalised(th, free)
        return max(abs(v[k] - th_i[k]) for k in free)

    held_note = (
        "pos C is unidentifiable by construction (the touch equality fixes what it measures): "
        "excluded from the error, "
    )
    common = {
        "demos": D,
        "placements": st.placements,
        "C": bs.contact_time(pb),
        "tau": pb.tau,
        "theta_star": st.theta_star,
        "scored_parameters": list(free),
        "identifiable_ikkt": [k for k in pb.parameters if res.identifiable[k]],
    }
    task = "box_slide"
    return [
        _row("inverse", task, T, "ikkt", t_i, med_i, 0.0, err(res.theta),
             theta=th_i, options="learn(), LearnOptions(zero_features='report', "
             "active_tol=1e-6) (simplex QP over all 8 parameters)",
             notes=held_note + "flagged unidentifiable by learn() (θ = 0)", **common),
        _row("inverse", task, T, "kkt-gd", t_g, med_i, diff(gd.theta), err(gd.theta),
             theta=normalised(gd.theta, free), iterations=gd.iterations, loss=gd.loss,
             stop=gd.stop, options="projected Adam lr=0.1, stop at normalised KKT loss < 1e-12, "
             "active_tol=1e-6, over the 7 identifiable parameters",
             error_at_100x_ikkt_time=err(min(gd_long.trace, key=lambda e: e[2])[1]),
             best_error_in_100x_ikkt_time=min(err(e[1]) for e in gd_long.trace),
             last_error_at_100x_ikkt_time=err(gd_long.theta),
             seconds_to_ikkt_error=_seconds_to(gd_long.trace, err, err_i),
             seconds_to_error={f"{v:g}": _seconds_to(gd_long.trace, err, v) for v in levels},
             long_run_iterations=gd_long.iterations,
             notes=held_note + "held at θ = 0 (its KKT column is 0)", **common),
        _row("inverse", task, T, "cma-es", t_c, med_i, diff(cm.theta), err(cm.theta),
             theta=normalised(cm.theta, free), held=st.held, iterations=cm.iterations,
             evaluations=cm.evaluations, inner_solves=cm.iterations, loss=cm.loss,
             seconds_to_ikkt_error=_seconds_to(cm.trace, err, err_i),
             seconds_to_error={f"{v:g}": _seconds_to(cm.trace, err, v) for v in levels},
             stop=cm.stop, options=f"cma sigma0=0.5, maxfevals={cma_evals}, tolfun=1e-14, "
             "tolx=1e-8, softmax over the 7 identifiable parameters; inner ikkt.optimize "
             f"(tolerances {tol:g}) warm-started from the demonstration",
             notes=held_note + f"held at {st.held['pos C']:.6g} (θ*'s ratio; no effect on the "
             "optimal motions); runs = "
             f"{cma_runs} (each run is {cm.iterations} forward solves)", **common),
    ]  # fmt: skip


# ============================================================================ driver
def run(
    quick: bool = False,
    json_path: str | os.PathLike[str] | None = None,
    *,
    runs: int | None = None,
    cma_evals: int | None = None,
) -> list[dict]:
    """Run all peer comparisons; ``quick`` is a reduced version (< 1 minute).

    Full: KOMO at T ∈ {25, 100, 400} (5 runs; and at KOMO's default tolerance), SLSQP at
    T ∈ {10, 25, 100} (5, 3, 3 runs), inverse with 4 demonstrations (5 runs; CMA-ES 3 runs of
    up to 600 evaluations), box-sliding inverse with :data:`BOX_D` demonstrations (5 runs;
    CMA-ES 1 run of up to :data:`BOX_CMA_EVALS` evaluations). Quick: KOMO at T = 25 (3 runs),
    SLSQP at T = 10 (3 runs), inverse with 2 demonstrations (3 runs; CMA-ES 1 run capped at 30
    evaluations), box-sliding inverse with 2 demonstrations (3 runs; CMA-ES 1 run capped at
    :data:`BOX_CMA_EVALS_QUICK` evaluations). Both then add :func:`ikkt.bench.peer_rows.peer_rows`
    (KOMO in rai's tutorial configuration, crocoddyl-csqp, casadi-ipopt; a peer that cannot
    run here gives a ``"skipped"`` row).

    ``runs`` replaces every count of timed runs above (ikkt's, the peers' and
    :func:`~ikkt.bench.peer_rows.peer_rows`'), ``cma_evals`` every CMA-ES evaluation cap: a
    smoke run whose rows have every field but whose times are single runs
    (tests/test_bench_peers.py: ``quick=True, runs=1, cma_evals=10``).

    Raises:
        PeerDependencyError: robotic/lxml/cma missing (with install instructions).
    """
    _import_robotic()
    _import_cma()
    from .peer_rows import peer_rows

    rows: list[dict[str, Any]] = []
    for job in progress.track(_jobs(quick, runs, cma_evals), "peer benchmarks", unit="case"):
        rows += job()
    rows += peer_rows(quick=quick, runs=runs)  # KOMO tutorial, crocoddyl-csqp, casadi-ipopt
    blas = os.environ.get("OPENBLAS_NUM_THREADS")
    for r in rows:
        r["openblas_num_threads_env"] = blas
        if r["benchmark"].startswith("forward") and r["solution_max_diff"] is not None:
            r["same_solution"] = bool(r["solution_max_diff"] <= SAME_SOLUTION_TOL)
    if json_path is not None:
        from ikkt.files import write_json_atomic

        write_json_atomic(Path(json_path), rows)
    return rows


def _jobs(
    quick: bool, runs: int | None = None, cma_evals: int | None = None
) -> list[Callable[[], list[dict[str, Any]]]]:
    """The comparisons of :func:`run`, one callable per case (``runs``, ``cma_evals``: as
    there, ``None`` keeps the counts below)."""

    def n(default: int) -> int:
        return default if runs is None else runs

    def cap(default: int) -> int:
        return default if cma_evals is None else cma_evals

    if quick:
        return [
            lambda: forward_komo(25, runs=n(3)),
            lambda: forward_scipy(10, runs=n(3)),
            lambda: inverse_bench(D=2, runs=n(3), cma_runs=1, cma_evals=cap(30)),
            lambda: inverse_box_slide(
                D=2, runs=n(3), cma_runs=1, cma_evals=cap(BOX_CMA_EVALS_QUICK)
            ),
        ]
    jobs: list[Callable[[], list[dict[str, Any]]]] = []
    jobs += [functools.partial(forward_komo, T, runs=n(5)) for T in (25, 100, 400)]
    jobs += [
        functools.partial(
            forward_komo, T, runs=n(5), tol=KOMO_DEFAULT_TOL, benchmark="forward-komo-default-tol"
        )
        for T in (25, 100, 400)
    ]
    jobs += [
        functools.partial(forward_scipy, T, runs=n(k)) for T, k in ((10, 5), (25, 3), (100, 3))
    ]
    jobs.append(lambda: inverse_bench(D=4, runs=n(5), cma_runs=3, cma_evals=cap(600)))
    jobs.append(
        lambda: inverse_box_slide(D=BOX_D, runs=n(5), cma_runs=1, cma_evals=cap(BOX_CMA_EVALS))
    )
    return jobs


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """A plain-text table of the rows."""
    head = (
        f"{'benchmark':<25} {'task':<18} {'T':>4} {'tool':<12} {'median_s':>10} {'runs':>4} "
        f"{'ratio':>8} {'max_diff':>9} {'param_err':>9} {'viol':>9} {'kkt_rel':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        cfg = r.get("komo_config") or r.get("csqp_config")
        tool = r["tool"] + (f"[{cfg}]" if cfg else "")
        lines.append(
            f"{r['benchmark']:<25} {r['task']:<18} {r['T']:>4} {tool:<12} "
            f"{_fmt(r['median_s'], '>10.4f')} "
            f"{r['runs']:>4} {_fmt(r['ratio_to_ikkt'], '>8.2f')} "
            f"{_fmt(r['solution_max_diff'], '9.2e')} "
            f"{_fmt(r['param_rel_error'], '9.2e')} {_fmt(r.get('max_violation'), '9.2e')} "
            f"{_fmt(r.get('kkt_rel', r.get('kkt_rel_ls')), '9.2e')} {r.get('status', '')}"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``ikkt bench peers``: OpenBLAS is limited to one thread unless OPENBLAS_NUM_THREADS is set.

    numpy is loaded before this runs, so the setting takes effect in a child process.
    """
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        args_list = list(sys.argv[1:] if argv is None else argv)
        from ikkt.cli import output

        flags = output.current().argv()  # -v/-q of this command
        cmd = [sys.executable, "-m", "ikkt.cli", *flags, "bench", "peers", *args_list]
        return subprocess.call(cmd, env=env)
    ap = ArgumentParser(prog="ikkt bench peers", description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the rows as JSON")
    ap.add_argument("--quick", action="store_true", help="reduced version (< 1 minute)")
    args = ap.parse_args(argv)
    rows = run(quick=args.quick, json_path=args.json)
    print(format_table(rows))
    if args.json:
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
