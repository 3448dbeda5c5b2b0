"""Recordings: joint trajectories from files, and their conversion to demonstrations.

Read a recording, then put it on a problem's time grid::

    from ikkt.demos.recordings import read_recording, to_demonstration

    rec = read_recording("demo1.csv", robot=problem.robot)      # or a .bag / .mcap / bag folder
    demo = to_demonstration(rec, problem, y={"target": [0.4, 0.3, 0.2]})

Formats: CSV/TSV with a header row (:func:`read_csv`); ROS 1 bags, ROS 2 bags (sqlite3 or MCAP
storage) and plain MCAP files with ``sensor_msgs/JointState`` (:func:`read_bag`, needs the
optional ``rosbags`` package: ``pip install 'ikkt[bags]'``). The rules (time columns and units,
delimiters, degrees, resampling, rest trimming, the start ``x₀``, duration) are in
docs/recordings.md and the docstrings of :func:`read_csv` and :func:`to_demonstration`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..filters import ReadingFilter
from ._bag import BAG_SUFFIXES, read_bag
from ._base import Recording, RecordingError, degrees_error
from ._clock import time_model, timing_note
from ._convert import interpolation_matrix, to_demonstration
from ._csv import fitting_time_unit, read_csv, time_column_unit
from ._rest import noise_sigma
from ._split import MIN_REST_S, Motion, find_motions, split_motions

__all__ = [
    "MIN_REST_S",
    "Motion",
    "ReadingFilter",
    "Recording",
    "RecordingError",
    "degrees_error",
    "find_motions",
    "fitting_time_unit",
    "interpolation_matrix",
    "noise_sigma",
    "read_bag",
    "read_csv",
    "read_recording",
    "split_motions",
    "time_column_unit",
    "time_model",
    "timing_note",
    "to_demonstration",
]

CSV_SUFFIXES = (".csv", ".tsv", ".txt", ".dat")
_CSV_ONLY = {"time_column", "time_unit", "delimiter", "rate"}
_BAG_ONLY = {"topic", "time_source"}


def read_recording(path: str | Path, **kwargs: Any) -> Recording:
    """Read a recording, choosing the reader by the path.

    ``.csv``/``.tsv``/``.txt``/``.dat`` → :func:`read_csv`; ``.bag``, ``.mcap``, ``.db3`` or a
    folder (a ROS 2 bag) → :func:`read_bag`. ``kwargs`` go to that reader (``joints`` and
    ``robot`` work for both).

    Raises:
        RecordingError: an unknown kind of file, an option the chosen reader does not have,
            or what the reader raises.
    """
    p = Path(path)
    src = str(p)
    is_bag = p.is_dir() or p.suffix.lower() in BAG_SUFFIXES
    if not is_bag and p.suffix.lower() not in CSV_SUFFIXES:
        npz = p.suffix == ".npz"
        raise RecordingError(
            f"{src}: unknown recording format {p.suffix!r}"
            + (" (an ikkt demonstration, not a recording)" if npz else "")
            + f"; recordings are CSV/TSV files ({', '.join(CSV_SUFFIXES)}), ROS bags (.bag, ROS 2 "
            "bag folders) or .mcap files",
            path=src,
            hint="read it with Demonstration.load" if npz else None,
            cli_hint="give it to ikkt learn, ikkt plan --init or ikkt inspect" if npz else None,
        )
    wrong = sorted(set(kwargs) & (_CSV_ONLY if is_bag else _BAG_ONLY))
    if wrong:
        kind = "bags" if is_bag else "CSV files"
        raise RecordingError(f"{src}: option(s) {wrong} do not apply to {kind}", path=src)
    if is_bag:
        return read_bag(p, **kwargs)
    return read_csv(p, **kwargs)
