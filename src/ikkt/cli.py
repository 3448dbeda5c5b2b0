"""The ``ikkt`` command line.

``ikkt reach``                         Panda reaching example with an obstacle.
``ikkt reproduce box-slide|drawer``    the paper's experiments.
``ikkt bench forward|learn|peers``     benchmarks with JSON output.
``ikkt robots``                        the bundled robot models, their joints and frames.

Library errors are printed as one line (``error: ...``) with exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from .errors import IkktError


def _reach(args: argparse.Namespace) -> int:
    import numpy as np

    from ._io import write_json_atomic
    from .optimize import optimize
    from .tasks.reach import HAND, reach_problem

    pb, y = reach_problem(T=args.T, duration=args.duration)
    sol = optimize(pb, y=y)
    p, _ = pb.robot.frame_pose(sol.x[-1], HAND)
    err = float(np.linalg.norm(p - y["target"]))
    act = int(sol.active["obstacle"].sum())
    print(f"Panda reaching around an obstacle: T={pb.T}, tau={pb.tau:.4g} s, {pb.N} variables")
    print(sol.summary())
    print(f"  final hand position error {err:.2e} m; obstacle rows active: {act}")
    if args.json:
        write_json_atomic(
            args.json,
            {
                "T": pb.T,
                "converged": sol.converged,
                "reason": sol.reason,
                "iterations": sol.iterations,
                "seconds": sol.seconds,
                "cost": sol.cost,
                "max_violation": sol.max_violation,
                "kkt_residual_rel": sol.kkt_residual_rel,
                "target_error_m": err,
                "active_obstacle_rows": act,
                "x": sol.x,
            },
        )
    return 0 if sol.converged else 1


def _robots(args: argparse.Namespace) -> int:
    from . import robots

    for make in (robots.panda, robots.pr2_right_arm):
        r = make()
        print(f"{make.__name__}: {r.n} joints")
        for j, lo, hi in zip(r.joint_names, r.lower, r.upper, strict=True):
            print(f"  {j:<28} [{lo: .3f}, {hi: .3f}]")
        if args.frames:
            print("  frames: " + ", ".join(r.frame_names))
    return 0


def _delegate(module: str, attr: str = "main") -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        mod = importlib.import_module(module)
        fn = getattr(mod, attr)
        return int(fn(args.rest) or 0)

    run.delegated = True  # type: ignore[attr-defined]

    return run


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="ikkt",
        description="Inverse KKT motion optimization: trajectory optimization and learning "
        "cost weights from demonstrations.",
    )
    ap.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("reach", help="Panda reaching example with an obstacle")
    p.add_argument("--T", type=int, default=100, help="number of time steps (default 100)")
    p.add_argument("--duration", type=float, default=2.0, help="motion duration [s]")
    p.add_argument("--json", metavar="PATH", help="write the result as JSON")
    p.set_defaults(func=_reach)

    p = sub.add_parser("robots", help="list bundled robot models")
    p.add_argument("--frames", action="store_true", help="also list every frame name")
    p.set_defaults(func=_robots)

    rep = sub.add_parser("reproduce", help="reproduce the paper's experiments")
    rsub = rep.add_subparsers(dest="experiment", required=True)
    for name, module in (("box-slide", "ikkt.tasks.box_slide"), ("drawer", "ikkt.tasks.drawer")):
        q = rsub.add_parser(
            name, help=f"the {name} experiment (--help for options)", add_help=False
        )
        q.set_defaults(func=_delegate(module))

    bench = sub.add_parser("bench", help="benchmarks (JSON output)")
    bsub = bench.add_subparsers(dest="bench", required=True)
    for name, module in (
        ("forward", "ikkt.bench.forward"),
        ("learn", "ikkt.bench.learn"),
        ("peers", "ikkt.bench.peers"),
        ("robust", "ikkt.bench.robust"),
    ):
        q = bsub.add_parser(name, help=f"the {name} benchmark (--help for options)", add_help=False)
        q.set_defaults(func=_delegate(module))
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if getattr(args.func, "delegated", False):
        args.rest = rest
    elif rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2), format="%(levelname)s %(message)s"
    )
    try:
        return int(args.func(args))
    except IkktError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
