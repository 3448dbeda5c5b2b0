"""The command line shared by the experiments (``ikkt reproduce box-slide|drawer|mismatch``).

Before any work: ``--plots`` imports matplotlib (a missing or broken one is an ``error:`` line,
exit status 2, with the install command) and resolves ``--robot-figures``; a missing
``movement-primitives`` is a warning (the ProMP/DMP rows are skipped). After the run the table
is printed and the JSON written, then the figures are drawn from the result alone
(:func:`ikkt.experiments.figures.plot_result`, what ``ikkt plot`` does) and the JSON is written
again with their paths, so a failing figure never loses the result.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ikkt import parallel
from ikkt.cli import extras
from ikkt.cli.args import (
    ArgumentParser,
    add_workers_argument,
    nonnegative_float,
    nonnegative_int,
    output_dir,
    output_path,
)
from ikkt.files import write_json_atomic

from .keyframes import MODES


def run_experiment(
    argv: Sequence[str] | None,
    *,
    prog: str,
    description: str,
    reproduce: Callable[..., dict[str, Any]],
    format_table: Callable[[Mapping[str, Any]], str],
    accepted: Callable[[Mapping[str, Any]], bool],
    noise_default: float,
    noise_help: str,
    quick_help: str,
) -> int:
    """Parse ``--json/--plots/--noise/--seed/--quick/--workers``, run, print, write; 0 if
    accepted."""
    ap = ArgumentParser(prog=prog, description=description)
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the result as JSON")
    ap.add_argument("--plots", type=output_dir, metavar="DIR", help="write PNG figures into DIR")
    ap.add_argument(
        "--robot-figures",
        choices=MODES,
        default="auto",
        help="key frames from the robot's meshes (needs the viewer extra and Chromium), as "
        "stick drawings, or auto: meshes when possible (default)",
    )
    ap.add_argument(
        "--noise",
        type=nonnegative_float,
        default=noise_default,
        metavar="SIGMA",
        help=noise_help + " (finite, ≥ 0)",
    )
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="random seed of the noise")
    ap.add_argument("--quick", action="store_true", help=quick_help)
    add_workers_argument(
        ap,
        "plan independent scenes (demonstrations, held-out re-plans, random θ draws)",
        "the results do not depend on it",
    )
    args = ap.parse_args(list(argv or []))
    mode = args.robot_figures
    if args.plots:  # the optional packages first, before any work
        from .keyframes import resolve_mode

        extras.require_import(extras.PLOT, f"{prog} --plots")
        mode = resolve_mode(mode)
    from .heldout_tables import warn_missing_baselines

    warn_missing_baselines()
    from ikkt.learning import violations_warned_once

    with parallel.workers(args.workers), violations_warned_once():  # one warning per violation
        result = reproduce(quick=args.quick, noise_sigma=args.noise, seed=args.seed)
    print(format_table(result), flush=True)
    if args.json:
        print(f"wrote {write_json_atomic(args.json, result)}", flush=True)
    if args.plots:
        from .figures import plot_result

        result["plots"] = plot_result(result, args.plots, robot_figures=mode)
        print(f"wrote {len(result['plots'])} figures into {args.plots}")
        if args.json:
            write_json_atomic(args.json, result)
    return 0 if accepted(result) else 1
