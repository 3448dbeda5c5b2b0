"""The command line shared by the experiments (``ikkt reproduce box-slide|drawer``)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from ikkt.cli.args import ArgumentParser, nonnegative_float, nonnegative_int, output_path
from ikkt.files import write_json_atomic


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
    """Parse ``--json/--plots/--noise/--seed/--quick``, run, print, write; 0 if accepted."""
    ap = ArgumentParser(prog=prog, description=description)
    ap.add_argument("--json", type=output_path, metavar="PATH", help="write the result as JSON")
    ap.add_argument("--plots", type=output_path, metavar="DIR", help="write PNG figures into DIR")
    ap.add_argument(
        "--noise",
        type=nonnegative_float,
        default=noise_default,
        metavar="SIGMA",
        help=noise_help + " (finite, ≥ 0)",
    )
    ap.add_argument("--seed", type=nonnegative_int, default=0, help="random seed of the noise")
    ap.add_argument("--quick", action="store_true", help=quick_help)
    args = ap.parse_args(list(argv or []))
    result = reproduce(
        quick=args.quick, plots_dir=args.plots, noise_sigma=args.noise, seed=args.seed
    )
    print(format_table(result))
    if args.json:
        write_json_atomic(args.json, result)
    return 0 if accepted(result) else 1
