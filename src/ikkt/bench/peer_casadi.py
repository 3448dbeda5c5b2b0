"""CasADi + IPOPT on ikkt's reach problem: the generic-NLP peer (exact Hessians).

Direct transcription in ikkt's own unknowns ``x_1..x_T`` (``T·n`` variables; the prefix
``x_{−1} = x_0`` fixed, at rest), built in CasADi's ``SX`` graph:

* objective ``Σ_t ‖(x_t − 2x_{t−1} + x_{t−2})/τ²‖²``: exactly ikkt's cost (factor 1);
* ``p_tcp(x_T) − target = 0`` (3 rows) and ``g_i(x_t) = r_i + r_b − ‖p_i(x_t) − c‖ ≤ 0``
  for the four robot spheres at ``t = 1..T`` (``lbg = −inf``, ``ubg = 0``);
* joint limits as variable bounds.

Forward kinematics: the Panda's seven ``RZ`` joints written symbolically from ikkt's pinocchio
model (``jointPlacements`` and frame placements; checked against pinocchio). IPOPT through
``casadi.nlpsol(..., "ipopt")`` with IPOPT's defaults (``tol = 1e-8``, exact Hessian of the
Lagrangian by CasADi's AD, MUMPS) and output off. The ``nlpsol`` object is built once outside
the timing (as KOMO's problem and crocoddyl's shooting problem); a solve is one call.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .peers import PeerDependencyError

Array = NDArray[np.float64]

#: IPOPT options besides its defaults
IPOPT_OPTIONS: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}


def import_casadi() -> Any:
    """The ``casadi`` module.

    Raises:
        PeerDependencyError: not installed.
    """
    try:
        import casadi  # type: ignore[import-not-found]
    except ImportError as exc:
        raise PeerDependencyError(
            f"the CasADi/IPOPT comparison needs the `casadi` package ({exc}); "
            "install the benchmark extras with `pip install -e '.[bench]'`"
        ) from exc
    return casadi


def _se3(ca: Any, M: Any) -> tuple[Any, Any]:
    return ca.DM(np.asarray(M.rotation)), ca.DM(np.asarray(M.translation))


def frame_positions(ca: Any, model: Any, q: Any, frames: list[str]) -> list[Any]:
    """World positions of ``frames`` as CasADi expressions of ``q`` (revolute-z joints only).

    Raises:
        NotImplementedError: a joint that is not ``JointModelRZ`` or ``nq ≠ njoints − 1``.
    """
    R = [ca.DM.eye(3)] * model.njoints
    p = [ca.DM.zeros(3)] * model.njoints
    for j in range(1, model.njoints):
        if model.joints[j].shortname() != "JointModelRZ":
            raise NotImplementedError(f"joint {model.names[j]} is not a revolute-z joint")
        Rp, tp = _se3(ca, model.jointPlacements[j])
        c, s = ca.cos(q[model.joints[j].idx_q]), ca.sin(q[model.joints[j].idx_q])
        Rz = ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
        par = model.parents[j]
        p[j] = p[par] + R[par] @ tp
        R[j] = R[par] @ Rp @ Rz
    out = []
    for f in frames:
        fr = model.frames[model.getFrameId(f)]
        _, tf = _se3(ca, fr.placement)
        out.append(p[fr.parentJoint] + R[fr.parentJoint] @ tf)
    return out


@dataclass
class CasadiReach:
    """The reach NLP: ``solver`` (``nlpsol``), bounds, and the problem's sizes."""

    solver: Any
    lbx: Array
    ubx: Array
    lbg: Array
    ubg: Array
    T: int
    n: int


def casadi_reach(pb: Any, y: Mapping[str, Any]) -> CasadiReach:
    """The reach problem ``pb`` in CasADi (see the module docstring).

    Raises:
        NotImplementedError: a term this translation does not cover.
        PeerDependencyError: casadi missing.
    """
    from .peer_crocoddyl import _check_supported

    ca = import_casadi()
    reach, obstacle, _ = _check_supported(pb)
    fo = obstacle.feature
    T, n, tau, model = pb.T, pb.n, pb.tau, pb.robot.model
    q = ca.SX.sym("q", n)
    frames = [reach.feature.frame, *(s.frame for s in fo.spheres)]
    fk = ca.Function("fk", [q], frame_positions(ca, model, q, frames))
    center = np.asarray(y[fo.center.name] if fo.center.name else fo.center.const, dtype=float)
    target = np.asarray(y[reach.feature.target.name], dtype=float)
    reach_r = np.array([s.radius for s in fo.spheres]) + fo.radius_b + fo.margin
    X = ca.SX.sym("x", n * T)
    xs = [ca.DM(pb.x0), ca.DM(pb.x0)] + [X[t * n : (t + 1) * n] for t in range(T)]
    f = 0
    g = []
    for t in range(T):
        a = (xs[t + 2] - 2 * xs[t + 1] + xs[t]) / tau**2
        f += ca.sumsqr(a)
        pos = fk(xs[t + 2])
        g += [reach_r[i] - ca.norm_2(pos[1 + i] - center) for i in range(len(reach_r))]
    g_all = ca.vertcat(fk(xs[-1])[0] - target, *g)
    solver = ca.nlpsol("reach", "ipopt", {"x": X, "f": f, "g": g_all}, IPOPT_OPTIONS)
    m = len(g)
    return CasadiReach(
        solver,
        np.tile(pb.robot.lower, T),
        np.tile(pb.robot.upper, T),
        np.concatenate([np.zeros(3), np.full(m, -np.inf)]),
        np.zeros(3 + m),
        T,
        n,
    )


@dataclass
class IpoptResult:
    """One IPOPT solve: ``x`` ``(T, n)``, wall time, iterations, success and IPOPT's status."""

    x: Array
    seconds: float
    iterations: int
    success: bool
    status: str


def solve_ipopt(cr: CasadiReach, init: Array) -> IpoptResult:
    """IPOPT from ``init`` ``(T, n)``."""
    t0 = time.perf_counter()
    r = cr.solver(
        x0=np.asarray(init, dtype=float).ravel(), lbx=cr.lbx, ubx=cr.ubx, lbg=cr.lbg, ubg=cr.ubg
    )
    dt = time.perf_counter() - t0
    st = cr.solver.stats()
    x = np.asarray(r["x"], dtype=float).reshape(cr.T, cr.n)
    return IpoptResult(x, dt, int(st["iter_count"]), bool(st["success"]), str(st["return_status"]))


def forward_casadi(T: int, runs: int) -> list[dict[str, Any]]:
    """ikkt vs CasADi + IPOPT on the reach task at horizon ``T`` (benchmark ``forward-ipopt``).

    Both start from ikkt's default initial trajectory and are timed alternately after one
    warm-up each. A failed IPOPT row has ``status = "failed"`` and no ratio.
    """
    from ikkt.experiments.reach import reach_problem
    from ikkt.solve import optimize

    from .peer_kkt import kkt_ls
    from .peer_rows import set_status
    from .peers import SAME_SOLUTION_TOL, _alternate, _row

    pb, y = reach_problem(T=T)
    t0 = time.perf_counter()
    cr = casadi_reach(pb, y)
    build = time.perf_counter() - t0
    x0 = pb.initial_trajectory()
    (t_i, sol), (t_c, ir) = _alternate(
        [lambda: optimize(pb, None, y), lambda: solve_ipopt(cr, x0)], runs
    )
    med_i = float(np.median(t_i))
    diff = float(np.max(np.abs(ir.x - sol.x)))
    bench, task = "forward-ipopt", "panda_reach"
    rows = [
        _row(bench, task, T, "ikkt", t_i, med_i, 0.0, status="ok", converged=sol.converged,
             iterations=sol.iterations, options="OptimizerOptions() defaults",
             **kkt_ls(pb, y, sol.x)),
        _row(bench, task, T, "casadi-ipopt", t_c, med_i, diff,
             converged=ir.success, iterations=ir.iterations, message=ir.status,
             same_solution=diff <= SAME_SOLUTION_TOL, build_s=build,
             options="casadi.nlpsol ipopt, IPOPT defaults (tol 1e-8, exact Hessian, MUMPS), "
             "SX direct transcription in x_1..x_T, joint limits as bounds", **kkt_ls(pb, y, ir.x)),
    ]  # fmt: skip
    set_status(rows[1], ir.success, diff)
    return rows
