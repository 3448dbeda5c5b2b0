"""Recordings with rest before and after the motion: the known limit is measured and said.

The import puts a trimmed recording's start and end on recorded samples, milliseconds from
the motion's own; that alone leaves χ²/dof in the hundreds at 1e-4 rad of noise
(docs/recordings.md, step 3). ``benchmarks/bench_padded_recordings.py`` measures it; this
test runs its 100 Hz case: the padded recordings are not explained and the verdict names the
trimmed recordings and the cause, the same motions over exactly the horizon are explained
without that note.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import ikkt
from ikkt.demos.recordings import to_demonstration

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_padded_recordings as bench  # noqa: E402


def test_padded_recordings_are_not_explained_and_the_verdict_says_why() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        pb, motions = bench._motions(Path(tmp))
    verdicts = {}
    for pad in (True, False):
        rng = np.random.default_rng(0)
        demos = []
        for scene, X, y in motions:
            rec, _ = bench._recording(pb, X, 100.0, pad, rng)
            demos.append(to_demonstration(rec, pb, y, name=scene.name))
        res = ikkt.learn_robust(pb, demos)
        verdicts[pad] = (res.explained, res.misfit, res.verdict)
    explained, misfit, verdict = verdicts[True]
    assert not explained and misfit > 50, verdicts[True]
    assert "3 of the recordings (a, b, c) had rest trimmed at import" in verdict
    explained, misfit, verdict = verdicts[False]
    assert explained and misfit < 2 and "rest trimmed" not in verdict, verdicts[False]
