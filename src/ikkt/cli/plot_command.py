"""``ikkt plot FILE [--out DIR] [--robot-figures auto|mesh|stick] [--only NAMES]``: figures.

``FILE`` is the JSON that ``ikkt reproduce box-slide|drawer|mismatch --json FILE``,
``ikkt reach --json FILE`` or ``ikkt evaluate ... --plans FILE`` wrote; the
figures are drawn from it alone (:func:`ikkt.experiments.figures.plot_result`), nothing is
solved again, so changing a figure's look takes seconds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ikkt.errors import InvalidInputError
from ikkt.files import read_text

from .args import output_dir


def register(sub: Any) -> None:
    """Add ``ikkt plot`` to the sub-parsers."""
    p = sub.add_parser(
        "plot",
        help="the figures of an experiment's JSON (ikkt reproduce ... --json, ikkt reach --json) "
        "or of ikkt evaluate --plans FILE",
        description="Draw the figures of an experiment result (the JSON of `ikkt reproduce "
        "box-slide|drawer|mismatch --json FILE` or `ikkt reach --json FILE`) or of a held-out "
        "evaluation (`ikkt evaluate ... --plans FILE`) without running anything again.",
    )
    p.add_argument("file", metavar="FILE", help="the experiment's JSON")
    p.add_argument(
        "--out",
        type=output_dir,
        metavar="DIR",
        help="folder for the PNG files (default: the folder of FILE)",
    )
    p.add_argument(
        "--robot-figures",
        choices=("auto", "mesh", "stick"),
        default="auto",
        help="key frames from the robot's meshes (viewer extra and Chromium), as stick "
        "drawings, or auto: meshes when possible (default)",
    )
    p.add_argument(
        "--only",
        metavar="NAMES",
        help="comma-separated figures to draw (e.g. weights,heldout; robot* for every key-frame "
        "figure; tool,joints,errors of an evaluation); default all",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Read ``args.file`` and write its figures; prints one line per figure."""
    from ikkt.experiments.figures import plot_result

    path = Path(args.file)
    _not_a_motion(path)
    try:
        result = json.loads(read_text(path))
    except FileNotFoundError:
        raise InvalidInputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError(f"{path}: not a readable JSON file ({exc})") from None
    out = Path(args.out) if args.out else path.parent
    try:
        only = [w.strip() for w in args.only.split(",") if w.strip()] if args.only else None
        files = plot_result(result, out, robot_figures=args.robot_figures, only=only)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{path}: {exc}") from None
    for name, f in files.items():
        print(f"{name}: {f}")
    return 0


#: files ``ikkt plot`` does not draw, and the command that shows them
_MOTION_FILES = {
    ".npz": "a demonstration or plan (.npz)",
    ".csv": "a table (.csv)",
}


def _not_a_motion(path: Path) -> None:
    """Refuse a demonstration, plan or CSV motion file by its suffix, naming what ``ikkt plot``
    takes and what shows the file instead (``ikkt show``, ``ikkt inspect``)."""
    what = _MOTION_FILES.get(path.suffix.lower())
    if what is not None:
        raise InvalidInputError(
            f"{path}: ikkt plot draws the figures of an experiment's JSON (ikkt reproduce "
            f"... --json FILE, ikkt reach --json FILE), not {what}",
            hint=f"to look at {path.name}: ikkt show {path} (3D viewer) or ikkt inspect {path}",
        )
