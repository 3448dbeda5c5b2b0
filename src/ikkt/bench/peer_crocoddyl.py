"""crocoddyl + mim-solvers (``SolverCSQP``, C++) on ikkt's reach problem.

The strongest constrained trajectory optimiser of the pinocchio ecosystem, on the same
problem (:func:`ikkt.experiments.reach.reach_problem`), built the way crocoddyl's own examples build
an acceleration-controlled arm (``crocoddyl/examples/arm_manipulation_invdyn.py``):

* state ``(q, v)``: ``crocoddyl.StateMultibody(robot.model)`` (ikkt's reduced Panda model);
* control = joint acceleration: ``DifferentialActionModelFreeInvDynamics`` with
  ``ActuationModelFull`` (C++; its control is ``a``, torques follow from RNEA and are unused);
* time: ``IntegratedActionModelEuler(dam, τ)``, crocoddyl's semi-implicit Euler
  ``v_{k+1} = v_k + τ u_k``, ``q_{k+1} = q_k + τ v_{k+1}`` from ``(q_0, v_0) = (x_0, 0)``.
  With ikkt's backward differences ``v_t = (x_t − x_{t−1})/τ`` and
  ``a_t = (x_t − 2x_{t−1} + x_{t−2})/τ²`` (prefix ``x_{−1} = x_0``: at rest) this is exactly
  ``q_k = x_k``, ``v_k = v_k`` and ``u_k = a_{k+1}`` for ``k = 0..T−1``;
* cost: ``ResidualModelControl`` (``u``) with weight ``w_c`` in a ``CostModelSum`` on every
  running node; crocoddyl's quadratic activation is ``½‖r‖²`` and Euler multiplies running
  costs by ``τ``, so ``f_croc = (τ w_c / 2) · f_ikkt`` (``w_c = 1``: the factor ``τ/2``);
* terminal frame translation: ``ResidualModelFrameTranslation`` with ``lb = ub = 0``
  (mim-solvers' form of an equality) on the terminal node;
* obstacle: ``g_i = r_i + r_b − ‖p_i − c‖ ≤ 0`` for the four robot spheres on nodes
  ``1..T``. crocoddyl has no sphere-distance residual in C++, so this is a **Python**
  ``ResidualModelAbstract`` (one per node, 4 rows, pinocchio frame placement and Jacobian);
  its share of the wall time is measured (``python_residual_s``);
* joint limits: ``ResidualModelState`` bounded to ``[lower, upper]`` on ``q`` (``±inf`` on
  ``v``) on nodes ``1..T``.

``SolverCSQP`` as mim-solvers' examples set it: ``termination_tolerance = 1e-4``,
``max_iter = 100`` (``examples/ur5.py``; QP tolerances ``eps_abs = eps_rel = 1e-4`` and all else
default, no callbacks), and a tight configuration for equal accuracy with ikkt
(``termination_tolerance = 1e-8``, QP ``eps_abs = 1e-10``, ``eps_rel = 0`` as mim-solvers'
constrained-pendulum example, ``max_iter = 500``, and a ``max_solve_time`` budget of 120 s).

The wheels on PyPI (crocoddyl 3.2.1, mim-solvers 0.3.0) are built against pinocchio 4.0.0:
with ``pin`` 4.1.0 ``import`` works but the first frame Jacobian crashes the interpreter.
:func:`import_crocoddyl` therefore probes in a child process and raises
:class:`~ikkt.bench.peers.PeerDependencyError` with the fix instead of crashing.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .peers import PeerDependencyError

Array = NDArray[np.float64]

CROCODDYL_HINT = (
    "install crocoddyl==3.2.1 and mim-solvers==0.3.0 with pin==4.0.0 (the pinocchio their wheels "
    "are built against) in an environment of their own, e.g. `python -m venv ~/.venvs/ikkt-croc "
    "&& ~/.venvs/ikkt-croc/bin/pip install -e '.[bench,crocoddyl]'`"
)
#: SolverCSQP settings: mim-solvers' ur5 example, and a tight one for equal accuracy
CSQP_CONFIGS: dict[str, dict[str, float]] = {
    "example": {"termination_tolerance": 1e-4, "max_iter": 100},
    "tight": {
        "termination_tolerance": 1e-8,
        "eps_abs": 1e-10,
        "eps_rel": 0.0,
        "max_iter": 500,
        "max_solve_time": 120.0,  # budget [s]: 500 iterations took 18 min at T = 400
    },
}
_PROBE = """
import numpy as np, crocoddyl, pinocchio as pin
m = pin.buildSampleModelManipulator(); s = crocoddyl.StateMultibody(m)
r = crocoddyl.ResidualModelFrameTranslation(s, m.nframes - 1, np.zeros(3), s.nv)
c = crocoddyl.CostModelSum(s, s.nv); c.addCost("t", crocoddyl.CostModelResidual(s, r), 1.0)
d = crocoddyl.DifferentialActionModelFreeInvDynamics(s, crocoddyl.ActuationModelFull(s), c)
a = crocoddyl.IntegratedActionModelEuler(d, 0.1); ad = a.createData()
x = np.concatenate([pin.neutral(m), np.zeros(s.nv)]); a.calc(ad, x, np.zeros(s.nv))
a.calcDiff(ad, x, np.zeros(s.nv)); import mim_solvers
"""
_probe_result: list[str | None] = []


def import_crocoddyl() -> tuple[Any, Any]:
    """``(crocoddyl, mim_solvers)``, after checking in a child process that they do not crash.

    Raises:
        PeerDependencyError: missing, or crashing with the installed pinocchio.
    """
    try:
        import crocoddyl  # type: ignore[import-not-found]  # before mim_solvers: boost libs
        import mim_solvers  # type: ignore[import-not-found]
    except ImportError as exc:
        raise PeerDependencyError(
            f"the crocoddyl comparison needs ({exc}); " + CROCODDYL_HINT
        ) from exc
    if not _probe_result:
        import pinocchio as pin

        p = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, timeout=120)
        _probe_result.append(
            None
            if p.returncode == 0
            else f"crocoddyl {crocoddyl.__version__} exits with code {p.returncode} computing a "
            f"frame Jacobian with pinocchio {pin.__version__} (its wheel is built against "
            "another pinocchio ABI); "
        )
    if _probe_result[0] is not None:
        raise PeerDependencyError(_probe_result[0] + CROCODDYL_HINT)
    return crocoddyl, mim_solvers


# ============================================================================ the Python residual
_classes: dict[str, Any] = {}


def _sphere_residual_class() -> Any:
    """``SphereObstacleResidual(state, nu, frame_ids, radii, center, radius_b, margin, clock)``.

    ``r_i = (r_i + r_b + margin) − ‖p_i − c‖`` (ikkt's ``SphereDistance`` without offsets);
    ``∂r_i/∂q = −n_iᵀ J_i`` with ``n_i = (p_i − c)/‖p_i − c‖`` and ``J_i`` the frame's
    world-aligned linear Jacobian (computed by the action model's ``calcDiff``).
    ``clock[0]`` accumulates the seconds spent in ``calc``/``calcDiff``.
    """
    if "sphere" in _classes:
        return _classes["sphere"]
    crocoddyl, _ = import_crocoddyl()
    import pinocchio as pin

    class SphereObstacleResidual(crocoddyl.ResidualModelAbstract):  # type: ignore[misc,name-defined]
        def __init__(
            self, state: Any, nu: int, frame_ids: Sequence[int], radii: Array, center: Array,
            radius_b: float, margin: float, clock: list[float],
        ) -> None:  # fmt: skip
            crocoddyl.ResidualModelAbstract.__init__(
                self, state, len(frame_ids), nu, True, False, False
            )
            self.frame_ids = [int(f) for f in frame_ids]
            self.reach = np.asarray(radii, dtype=float) + radius_b + margin
            self.center = np.asarray(center, dtype=float)
            self.clock = clock

        def calc(self, data: Any, x: Array, u: Array | None = None) -> None:
            t0 = time.perf_counter()
            model, pd = self.state.pinocchio, data.shared.pinocchio
            for i, f in enumerate(self.frame_ids):
                p = pin.updateFramePlacement(model, pd, f).translation
                data.r[i] = self.reach[i] - np.linalg.norm(p - self.center)
            self.clock[0] += time.perf_counter() - t0

        def calcDiff(self, data: Any, x: Array, u: Array | None = None) -> None:  # noqa: N802
            t0 = time.perf_counter()
            model, pd = self.state.pinocchio, data.shared.pinocchio
            nv = self.state.nv
            for i, f in enumerate(self.frame_ids):
                d = pd.oMf[f].translation - self.center
                J = pin.getFrameJacobian(model, pd, f, pin.LOCAL_WORLD_ALIGNED)[:3]
                data.Rx[i, :nv] = -(d / max(np.linalg.norm(d), 1e-9)) @ J
            self.clock[0] += time.perf_counter() - t0

        def createData(self, collector: Any) -> Any:  # noqa: N802
            return crocoddyl.ResidualDataAbstract(self, collector)

    _classes["sphere"] = SphereObstacleResidual
    return SphereObstacleResidual


# ============================================================================ the problem
@dataclass
class CrocoddylReach:
    """The reach problem as a crocoddyl ``ShootingProblem`` (see :func:`crocoddyl_reach`).

    Attributes:
        problem: the ``crocoddyl.ShootingProblem`` (nodes ``0..T``).
        x0: ``(2n,)`` the initial state ``(x_0, 0)``.
        T, n, tau: horizon, joints, time step [s].
        weight: ``w_c`` of the control cost.
        cost_factor: ``f_croc = cost_factor · f_ikkt`` (``τ w_c / 2``, θ = 1).
        clock: ``[seconds]`` spent in the Python obstacle residual since the last reset.
    """

    problem: Any
    x0: Array
    T: int
    n: int
    tau: float
    weight: float
    cost_factor: float
    clock: list[float] = field(default_factory=lambda: [0.0])


def _check_supported(pb: Any) -> tuple[Any, Any, Any]:
    """The reach problem's (FramePosition, SphereDistance, JointLimits) terms, or raise."""
    from ikkt.features import FramePosition, JointAcceleration, JointLimits, SphereDistance

    if pb.order != 2 or not np.allclose(pb.prefix, pb.prefix[-1]):
        raise NotImplementedError("only order-2 problems starting at rest are translated")
    if pb.robot.model.nq != pb.n or np.any(pb.robot.continuous):
        raise NotImplementedError("only robots with q = x (no continuous joints)")
    found: dict[str, Any] = {}
    w = pb.weights(None)
    for t in pb.terms:
        f, all_t = t.feature, t.times.size == pb.T
        if t.kind == "cost" and isinstance(f, JointAcceleration) and all_t and f.dim == pb.n:
            if f.target.name is not None or np.any(f.target.const) or not np.allclose(w, 1.0):
                raise NotImplementedError("acceleration cost with a target or weight ≠ 1")
            found["cost"] = t
        elif t.kind == "eq" and isinstance(f, FramePosition) and f.offset is None:
            if t.times.tolist() != [pb.T] or f.target.name is None:
                raise NotImplementedError("FramePosition only at the final time, target from y")
            found["reach"] = t
        elif t.kind == "ineq" and isinstance(f, SphereDistance) and all_t:
            if (
                f.other is not None
                or f.center is None
                or any(s.offset is not None for s in f.spheres)
            ):
                raise NotImplementedError(
                    "SphereDistance: world sphere, robot spheres without offsets"
                )
            found["obstacle"] = t
        elif t.kind == "ineq" and isinstance(f, JointLimits) and all_t and f.margin == 0.0:
            found["limits"] = t
        else:
            raise NotImplementedError(f"term {t.name!r}: {t.kind} {type(f).__name__}")
    if set(found) != {"cost", "reach", "obstacle", "limits"}:
        raise NotImplementedError(f"the reach task's four terms are needed, found {sorted(found)}")
    return found["reach"], found["obstacle"], found["limits"]


def crocoddyl_reach(pb: Any, y: Mapping[str, Any], weight: float = 1.0) -> CrocoddylReach:
    """The reach problem ``pb`` with environment ``y`` in crocoddyl (module docstring).

    Raises:
        NotImplementedError: a term this translation does not cover.
        PeerDependencyError: crocoddyl/mim-solvers missing or unusable.
    """
    crocoddyl, _ = import_crocoddyl()
    reach, obstacle, _ = _check_supported(pb)
    rob, model, n = pb.robot, pb.robot.model, pb.n
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFull(state)
    nu = state.nv
    clock = [0.0]
    Sphere = _sphere_residual_class()
    fo = obstacle.feature
    fids = [model.getFrameId(s.frame) for s in fo.spheres]
    center = np.asarray(y[fo.center.name] if fo.center.name else fo.center.const, dtype=float)
    inf_v = np.full(nu, np.inf)
    lb_x, ub_x = np.concatenate([rob.lower, -inf_v]), np.concatenate([rob.upper, inf_v])

    def node(kind: str) -> Any:
        costs = crocoddyl.CostModelSum(state, nu)
        if kind != "terminal":
            u_res = crocoddyl.ResidualModelControl(state, nu)
            costs.addCost("acceleration", crocoddyl.CostModelResidual(state, u_res), weight)
        cons = crocoddyl.ConstraintModelManager(state, nu)
        if kind != "first":  # x_0 is fixed: ikkt's constraints start at t = 1
            sph = Sphere(
                state,
                nu,
                fids,
                np.array([s.radius for s in fo.spheres]),
                center,
                fo.radius_b,
                fo.margin,
                clock,
            )
            lo, hi = np.full(len(fids), -np.inf), np.zeros(len(fids))
            cons.addConstraint("obstacle", crocoddyl.ConstraintModelResidual(state, sph, lo, hi))
            x_res = crocoddyl.ResidualModelState(state, state.zero(), nu)
            cons.addConstraint(
                "limits", crocoddyl.ConstraintModelResidual(state, x_res, lb_x, ub_x)
            )
        if kind == "terminal":
            fid = model.getFrameId(reach.feature.frame)
            p_res = crocoddyl.ResidualModelFrameTranslation(
                state, fid, np.asarray(y[reach.feature.target.name], dtype=float), nu
            )
            z = np.zeros(3)
            cons.addConstraint("reach", crocoddyl.ConstraintModelResidual(state, p_res, z, z))
        dam = crocoddyl.DifferentialActionModelFreeInvDynamics(state, actuation, costs, cons)
        return crocoddyl.IntegratedActionModelEuler(dam, pb.tau if kind != "terminal" else 0.0)

    running = node("running")
    models = [node("first")] + [running] * (pb.T - 1)
    x0 = np.concatenate([pb.x0, np.zeros(nu)])
    problem = crocoddyl.ShootingProblem(x0, models, node("terminal"))
    factor = pb.tau * weight / 2.0
    return CrocoddylReach(problem, x0, pb.T, n, pb.tau, weight, factor, clock)


# ============================================================================ trajectories
def to_crocoddyl(pb: Any, x: Array) -> tuple[list[Array], list[Array]]:
    """ikkt's ``x_{1:T}`` ``(T, n)`` as crocoddyl's ``xs`` (``T+1`` states) and ``us`` (``T``).

    ``q_k = x_k``, ``v_k = (x_k − x_{k−1})/τ``, ``u_k = (v_{k+1} − v_k)/τ`` with the prefix
    ``x_{−1} = x_0`` (at rest).
    """
    X = np.vstack([pb.prefix[-1:], np.asarray(x, dtype=float)])  # x_0..x_T
    V = np.vstack([np.zeros((1, pb.n)), np.diff(X, axis=0) / pb.tau])
    U = np.diff(V, axis=0) / pb.tau
    return [np.concatenate([X[k], V[k]]) for k in range(pb.T + 1)], [U[k] for k in range(pb.T)]


def from_crocoddyl(xs: Sequence[Array], n: int) -> Array:
    """``(T, n)`` configurations ``q_1..q_T`` of crocoddyl's states."""
    return np.array([np.asarray(s)[:n] for s in list(xs)[1:]])


def alignment(pb: Any, y: Mapping[str, Any], cp: CrocoddylReach, x: Array) -> dict[str, float]:
    """Largest differences between ikkt's and crocoddyl's values on one trajectory ``x``.

    ``cost_*``: ``f_croc`` vs ``cost_factor · f_ikkt`` (total, and per node vs per time);
    ``gap``: crocoddyl's dynamics defects ``f(x_k, u_k) − x_{k+1}`` of the mapped trajectory
    (0 up to rounding proves the Euler mapping); ``obstacle``, ``reach``, ``limits``: the
    constraint values (crocoddyl's limit residual mapped to ikkt's rows ``x − upper``,
    ``lower − x``).
    """
    xs, us = to_crocoddyl(pb, x)
    total = cp.problem.calc(xs, us)
    ev = pb.evaluate(np.asarray(x, dtype=float), y)
    vals = {te.term.name: np.asarray(te.value) for te in ev.terms}
    kinds = {te.term.kind: te.term.name for te in ev.terms}
    acc = vals[kinds["cost"]]  # (T, n) ikkt's accelerations
    datas = list(cp.problem.runningDatas)
    node_cost = np.array([d.cost for d in datas])
    gap = max(float(np.max(np.abs(d.xnext - xs[k + 1]))) for k, d in enumerate(datas))
    reach_name = next(t.name for t in pb.terms if t.kind == "eq")
    obst_name = next(
        t.name for t in pb.terms if t.kind == "ineq" and vals[t.name].shape[1] < 2 * pb.n
    )
    lim_name = next(t.name for t in pb.terms if t.kind == "ineq" and t.name != obst_name)
    d_ob = d_lim = 0.0
    rob = pb.robot
    for k in range(1, pb.T + 1):
        d = datas[k] if k < pb.T else cp.problem.terminalData
        cons = d.differential.constraints.constraints
        d_ob = max(
            d_ob, float(np.max(np.abs(cons["obstacle"].residual.r - vals[obst_name][k - 1])))
        )
        q = np.asarray(cons["limits"].residual.r)[: pb.n]
        lim = np.concatenate([q - rob.upper, rob.lower - q])
        d_lim = max(d_lim, float(np.max(np.abs(lim - vals[lim_name][k - 1]))))
    f_ikkt = cp.cost_factor * ev.cost()
    node_ikkt = cp.cost_factor * np.sum(acc**2, axis=1)
    r_reach = cp.problem.terminalData.differential.constraints.constraints["reach"].residual.r
    return {
        "alignment_cost_total_rel": abs(total - f_ikkt) / abs(f_ikkt),
        "alignment_cost_node_diff": float(np.max(np.abs(node_cost - node_ikkt))),
        "alignment_gap": gap,
        "alignment_obstacle_diff": d_ob,
        "alignment_reach_diff": float(np.max(np.abs(r_reach - vals[reach_name][-1]))),
        "alignment_limits_diff": d_lim,
    }  # fmt: skip


# ============================================================================ solving
@dataclass
class CsqpResult:
    """One ``SolverCSQP`` solve: ``x`` ``(T, n)``, wall time, SQP iterations, its own KKT."""

    x: Array
    seconds: float
    iterations: int
    converged: bool
    kkt: float
    python_residual_s: float
    time_budget_reached: bool = False


def solve_csqp(
    cp: CrocoddylReach, init: tuple[list[Array], list[Array]], config: Mapping[str, float]
) -> CsqpResult:
    """``mim_solvers.SolverCSQP`` from ``init`` with ``config`` (see :data:`CSQP_CONFIGS`).

    The solver is created inside the timing (as ``ikkt.optimize`` builds its state per call);
    the ``ShootingProblem`` is built once, outside.
    """
    _, mim_solvers = import_crocoddyl()
    cp.clock[0] = 0.0
    opts = dict(config)
    max_iter = int(opts.pop("max_iter", 100))
    t0 = time.perf_counter()
    solver = mim_solvers.SolverCSQP(cp.problem)
    for k, v in opts.items():  # the bindings want the attribute's own type (int, bool, float)
        setattr(solver, k, type(getattr(solver, k))(v))
    ok = bool(solver.solve(list(init[0]), list(init[1]), max_iter))
    dt = time.perf_counter() - t0
    x = from_crocoddyl(solver.xs, cp.n)
    budget = bool(getattr(solver, "max_solve_time_reached", False))
    return CsqpResult(x, dt, int(solver.iter), ok, float(solver.KKT), cp.clock[0], budget)


def interpolated_init(pb: Any, y: Mapping[str, Any], iterations: int = 200) -> Array:
    """A tool-neutral initial trajectory ``(T, n)``: rest → an IK solution of the reach target.

    Damped least-squares IK (pinocchio, from ``x0``, clipped to the joint limits) for the final
    ``FramePosition`` target, then ``x_t = x0 + s(t/T)·(q* − x0)`` with the smoothstep
    ``s(r) = 3r² − 2r³``. It ignores the obstacle (it passes through it), so it is not a
    solution; it only gives SQP methods a first linearisation whose QP is feasible.
    """
    import pinocchio as pin

    reach = next(t for t in pb.terms if t.kind == "eq")
    rob, model = pb.robot, pb.robot.model
    data = model.createData()
    fid = model.getFrameId(reach.feature.frame)
    target = np.asarray(y[reach.feature.target.name], dtype=float)
    q = np.asarray(pb.x0, dtype=float).copy()
    for _ in range(iterations):
        pin.framesForwardKinematics(model, data, q)
        e = target - data.oMf[fid].translation
        if np.linalg.norm(e) < 1e-12:
            break
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), e), rob.lower, rob.upper)
    r = np.arange(1, pb.T + 1) / pb.T
    s = 3 * r**2 - 2 * r**3
    return np.asarray(pb.x0 + s[:, None] * (q - pb.x0))


# ============================================================================ benchmark rows
INITS = ("rest", "interpolated")


def _options_text(name: str, config: Mapping[str, float]) -> str:
    opts = ", ".join(f"{k}={v:g}" for k, v in config.items())
    return (
        f"SolverCSQP ({name}): {opts}, other options default, no callbacks; "
        "FreeInvDynamics + ActuationModelFull + IntegratedActionModelEuler(τ); control cost "
        "weight 1 (f_croc = τ/2 · f_ikkt); obstacle as a Python residual"
    )


def forward_crocoddyl(
    T: int,
    runs: int,
    inits: Sequence[str] = INITS,
    configs: Mapping[str, Mapping[str, float]] | None = None,
) -> list[dict[str, Any]]:
    """ikkt vs crocoddyl + ``SolverCSQP`` on the reach task at horizon ``T``.

    For each initial trajectory (``"rest"``: ikkt's default, x0 repeated; ``"interpolated"``:
    :func:`interpolated_init`, given to both tools) ikkt and each CSQP configuration are timed
    alternately (ikkt warmed up once; crocoddyl has nothing to compile). Benchmark
    ``"forward-crocoddyl"``; a CSQP row has ``status`` ``"ok"`` (converged to ikkt's local
    minimum, ratio given), ``"other_minimum"`` or ``"failed"`` (no ratio;
    :func:`ikkt.bench.peer_rows.set_status`).
    """
    from ikkt.experiments.reach import reach_problem
    from ikkt.solve import optimize

    from .peer_kkt import kkt_ls
    from .peer_rows import SAME_MINIMUM_TOL, set_status
    from .peers import SAME_SOLUTION_TOL, _alternate, _row, kkt_measures

    configs = dict(CSQP_CONFIGS if configs is None else configs)
    pb, y = reach_problem(T=T)
    cp = crocoddyl_reach(pb, y)
    rng = np.random.default_rng(0)
    x_test = pb.initial_trajectory() + 0.1 * rng.standard_normal((pb.T, pb.n))
    align = alignment(pb, y, cp, x_test)
    bench, task = "forward-crocoddyl", "panda_reach"
    rows: list[dict[str, Any]] = []
    optimize(pb, None, y)  # warm-up ikkt
    for init_name in inits:
        x_init = pb.initial_trajectory() if init_name == "rest" else interpolated_init(pb, y)
        c_init = to_crocoddyl(pb, x_init)
        fns: list[Callable[[], Any]] = [partial(optimize, pb, None, y, init=x_init)]
        fns += [partial(solve_csqp, cp, c_init, c) for c in configs.values()]
        res = _alternate(fns, runs, warmup=False)
        t_i, sol = res[0]
        med_i = float(np.median(t_i))
        common: dict[str, Any] = {
            "init": init_name,
            "tau": pb.tau,
            "N": pb.N,
            "cost_factor": cp.cost_factor,
        }
        rows.append(_row(bench, task, T, "ikkt", t_i, med_i, 0.0, status="ok",
                         converged=sol.converged, iterations=sol.iterations,
                         options="OptimizerOptions() defaults (tol_stationarity 1e-7, "
                         "tol_violation 1e-6)", **kkt_ls(pb, y, sol.x),
                         kkt_rel_own=kkt_measures(pb, y, sol.x, sol.multipliers)["kkt_rel"],
                         **common))  # fmt: skip
        for (name, cfg), (t_c, cr) in zip(configs.items(), res[1:], strict=True):
            diff = float(np.max(np.abs(cr.x - sol.x)))
            row = _row(bench, task, T, "crocoddyl-csqp", t_c, med_i, diff,
                       csqp_config=name, converged=cr.converged, iterations=cr.iterations,
                       kkt_csqp=cr.kkt, python_residual_s=cr.python_residual_s,
                       time_budget_reached=cr.time_budget_reached,
                       python_residual_share=cr.python_residual_s / cr.seconds,
                       same_solution=diff <= SAME_SOLUTION_TOL,
                       same_minimum=diff <= SAME_MINIMUM_TOL,
                       options=_options_text(name, cfg), **kkt_ls(pb, y, cr.x),
                       **align, **common)  # fmt: skip
            set_status(row, cr.converged, diff)
            rows.append(row)
    return rows
