"""What a compiled kinematics would do to the forward benchmark's floor (issue 14's probe).

The floor of ``ikkt bench forward`` is, per iteration, the library's fastest kinematics (the
fused chain in numpy: positions and 6-row Jacobians of every frame the problem reads at all
``k + T`` configurations) plus one banded Cholesky factorisation and solve. This probe times the
same kinematics written as one compiled loop (numba; not a dependency of ikkt) beside the numpy
fused chain, on the reaching problem's solution, checks that both give the same numbers, and
says what the floor would be with it::

    python -m venv /tmp/nb && /tmp/nb/bin/pip install -e . numba
    OPENBLAS_NUM_THREADS=1 /tmp/nb/bin/python benchmarks/probe_compiled_kinematics.py --T 100

It prints one JSON object: ``numpy_ms``, ``compiled_ms`` (medians), ``max_difference`` and
``floor_ms`` with each kinematics (the factorisation and solve timed as the benchmark times
them).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ikkt.bench.forward import floor_operations
from ikkt.experiments.reach import reach_problem


def _compiled() -> Callable[..., None]:
    try:
        import numba  # type: ignore[import-not-found]
    except ImportError:
        sys.exit("this probe needs numba (pip install numba); ikkt itself does not use it")

    @numba.njit(cache=True)  # type: ignore[misc]
    def fk_jac(xe, A0, A1, A2, place_p, slide, axis, parent, support, par, fp, rev, pos, lin, ang):  # type: ignore[no-untyped-def]  # noqa: E501
        K, J = xe.shape
        R = np.empty((J + 1, 3, 3))
        P = np.empty((J + 1, 3))
        for k in range(K):
            R[0] = 0.0
            R[0, 0, 0] = R[0, 1, 1] = R[0, 2, 2] = 1.0
            P[0] = 0.0
            for j in range(J):  # oMj = oMparent · (A0 + sin x A1 + (1 − cos x) A2, p + x slide)
                x, p = xe[k, j], parent[j]
                s, c1 = np.sin(x), 1.0 - np.cos(x)
                for a in range(3):
                    for b in range(3):
                        acc = 0.0
                        for m in range(3):
                            acc += R[p, a, m] * (A0[j, m, b] + s * A1[j, m, b] + c1 * A2[j, m, b])
                        R[j + 1, a, b] = acc
                    acc = P[p, a]
                    for m in range(3):
                        acc += R[p, a, m] * (place_p[j, m] + x * slide[j, m])
                    P[j + 1, a] = acc
            for f in range(par.shape[0]):
                jf = par[f]
                for a in range(3):
                    acc = P[jf, a]
                    for m in range(3):
                        acc += R[jf, a, m] * fp[f, m]
                    pos[k, f, a] = acc
                for j in range(J):
                    w0 = R[j + 1, 0, 0] * axis[j, 0] + R[j + 1, 0, 1] * axis[j, 1]
                    w0 += R[j + 1, 0, 2] * axis[j, 2]
                    w1 = R[j + 1, 1, 0] * axis[j, 0] + R[j + 1, 1, 1] * axis[j, 1]
                    w1 += R[j + 1, 1, 2] * axis[j, 2]
                    w2 = R[j + 1, 2, 0] * axis[j, 0] + R[j + 1, 2, 1] * axis[j, 1]
                    w2 += R[j + 1, 2, 2] * axis[j, 2]
                    m_ = support[jf, j]
                    if rev[j] > 0.5:
                        d0, d1 = pos[k, f, 0] - P[j + 1, 0], pos[k, f, 1] - P[j + 1, 1]
                        d2 = pos[k, f, 2] - P[j + 1, 2]
                        lin[k, f, 0, j] = m_ * (w1 * d2 - w2 * d1)
                        lin[k, f, 1, j] = m_ * (w2 * d0 - w0 * d2)
                        lin[k, f, 2, j] = m_ * (w0 * d1 - w1 * d0)
                        ang[k, f, 0, j], ang[k, f, 1, j] = m_ * w0, m_ * w1
                        ang[k, f, 2, j] = m_ * w2
                    else:
                        lin[k, f, 0, j], lin[k, f, 1, j] = m_ * w0, m_ * w1
                        lin[k, f, 2, j] = m_ * w2
                        ang[k, f, 0, j] = ang[k, f, 1, j] = ang[k, f, 2, j] = 0.0

    return fk_jac  # type: ignore[no-any-return]


def _median_ms(fn: Callable[[], Any], rounds: int = 7, repeats: int = 200) -> float:
    fn()
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        times.append((time.perf_counter() - t0) / repeats * 1e3)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--T", type=int, default=100)
    args = parser.parse_args(argv)
    fk_jac = _compiled()
    import ikkt

    pb, y = reach_problem(args.T)
    x = ikkt.optimize(pb, y=y).x
    lay, robot = pb.layout(), pb.robot
    xe = pb.extended(x)
    rows = np.arange(xe.shape[0])
    kin = robot.trajectory_kinematics(xe, lay.frame_ids, lay.frames)
    c = kin._c
    ids = list(lay.frame_ids)
    K, J, F = xe.shape[0], c.n_joints, len(ids)
    pos, lin, ang = np.empty((K, F, 3)), np.empty((K, F, 3, J)), np.empty((K, F, 3, J))
    par = np.array([c.frame_parent[f] for f in ids], dtype=np.int64)
    fp = np.array([c.frame_p[f] for f in ids])
    consts = (c.A0, c.A1, c.A2, c.place_p, c.slide, c.axis, np.array(c.parent, dtype=np.int64))
    call = (xe, *consts, c.support, par, fp, c.revolute, pos, lin, ang)
    fk_jac(*call)
    ref_lin = np.stack([kin.linear_jacobians(f, rows) for f in range(F)], 1)
    ref_ang = np.stack([kin.angular_jacobians(f, rows) for f in range(F)], 1)
    diff = max(
        float(np.abs(pos - kin.position).max()),
        float(np.abs(lin - ref_lin).max()),
        float(np.abs(ang - ref_ang).max()),
    )
    ops = floor_operations(pb, y, x)
    out = {
        "T": args.T,
        "numpy_ms": _median_ms(ops["kinematics_s"]),
        "compiled_ms": _median_ms(lambda: fk_jac(*call)),
        "max_difference": diff,
        "cholesky_ms": _median_ms(ops["cholesky_s"]),
        "solve_ms": _median_ms(ops["solve_s"]),
    }
    rest = out["cholesky_ms"] + out["solve_ms"]
    out["floor_ms"] = {"numpy": out["numpy_ms"] + rest, "compiled": out["compiled_ms"] + rest}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
