"""A teaching session in one file: motions separated by rest, cut into one demonstration each.

Imported whole, a session of three demonstrations and their returns to the start was one
"motion" from the first onset to the last end (the import trims rest at the ends only): time
scaled onto the horizon, θ meaningless. :func:`ikkt.demos.recordings.find_motions` finds the
motions between rests of at least ``min_rest_s``, :func:`split_motions` cuts the recording in
the middle of each rest, and ``ikkt import --split [--motions 1,3,5]`` imports the pieces;
``ikkt inspect`` and a plain ``ikkt import`` say when a file holds several motions.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import ikkt
from ikkt.demos.recordings import (
    Recording,
    RecordingError,
    find_motions,
    read_recording,
    split_motions,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_padded_recordings as bench  # noqa: E402
from test_padded_recordings import simulate_workflow  # noqa: E402

RATE = 200.0


def _bump(t: np.ndarray, a: float, b: float, amp: float) -> np.ndarray:
    s = np.clip((t - a) / (b - a), 0.0, 1.0)
    return amp * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _session(glitch: bool = False) -> tuple[Recording, list[tuple[float, float]]]:
    """Four minimum-jerk moves of 2–2.5 s with 2 s of rest between them, 1e-4 rad of noise."""
    t = np.arange(0.0, 20.0, 1 / RATE)
    moves = [(2, 4, 0.5), (6, 8, -0.5), (10, 12.5, 0.3), (14, 16, -0.3)]
    q0 = sum(_bump(t, a, b, amp) for a, b, amp in moves)
    q1 = 0.2 + _bump(t, 2, 4, 0.1) - _bump(t, 6, 8, 0.1)
    q = np.stack([q0, q1], axis=1) + 1e-4 * np.random.default_rng(0).standard_normal((t.size, 2))
    if glitch:
        q[1700, 0] += 0.05  # one reading far off in the rest at 8.5 s
    return Recording(t, q, ("a", "b"), source="s.csv"), [(a, b) for a, b, _ in moves]


@pytest.mark.parametrize("glitch", [False, True])
def test_the_motions_between_rests_are_found(glitch: bool) -> None:
    rec, moves = _session(glitch)
    found = find_motions(rec)
    assert len(found) == 4, found
    for m, (a, b) in zip(found, moves, strict=True):
        # within the band of the rest: a minimum-jerk move of 0.3 rad leaves 1 mrad 0.17 s late
        assert a < rec.t[m.first] < a + 0.3 and b - 0.3 < rec.t[m.last] < b, (m, a, b)
    pieces = split_motions(rec)
    assert [p.source for p in pieces] == [f"s.csv#{k}" for k in (1, 2, 3, 4)]
    # contiguous, the whole recording, each cut in the middle of a rest
    assert pieces[0].t_start == 0.0 and sum(p.K for p in pieces) == rec.K
    for p, m in zip(pieces, found, strict=True):
        np.testing.assert_array_equal(p.q, rec.q[m.start : m.stop])
        assert p.t_start == pytest.approx(rec.t[m.start])
        facts = p.metadata["motion"]
        assert facts["of"] == 4 and facts["source"] == "s.csv"
        assert facts["from_s"] == rec.t[m.first] and facts["to_s"] == rec.t[m.last]
    for left, right in zip(found, found[1:], strict=False):
        assert left.last < left.stop <= right.first
        assert abs(left.stop - (left.last + right.first) / 2) <= 1


def test_a_pause_shorter_than_the_rests_sought_stays_in_its_motion() -> None:
    rec, _ = _session()
    assert len(find_motions(rec, min_rest_s=2.5)) == 1  # the rests last 2 s
    assert len(find_motions(rec, min_rest_s=1.5)) == 4
    still = Recording(rec.t, np.zeros_like(rec.q), rec.joint_names, source="still.csv")
    assert find_motions(still) == []
    with pytest.raises(RecordingError, match="still.csv: no motion"):
        split_motions(still)
    with pytest.raises(RecordingError, match="min_rest_s must be > 0 s"):
        find_motions(rec, min_rest_s=0.0)
    with pytest.raises(RecordingError, match="rest_tol must be ≥ 0"):
        find_motions(rec, rest_tol=float("nan"))


def _session_file(files: list[Path], dest: Path) -> Path:
    """The recordings one after the other, each followed by its return (the motion
    backwards), as one CSV on one clock."""
    header = files[0].read_text().splitlines()[0]
    rows, t0 = [], 0.0
    for f in files:
        rec = read_recording(f)
        for q in (rec.q, rec.q[::-1]):
            rows += [
                ",".join([f"{t0 + t:.6f}", *(f"{v:.12g}" for v in qi)])
                for t, qi in zip(rec.t, q, strict=True)
            ]
            t0 += float(rec.t[-1]) + float(rec.t[1])
    dest.write_text("\n".join([header, *rows]) + "\n")
    return dest


def test_cli_imports_a_session_as_one_demonstration_per_motion(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from ikkt.cli import main

    files, _ = simulate_workflow(tmp_path, "--rate", "100", "--noise", "1e-4", "--rest", "0.5")
    session = _session_file(files, tmp_path / "session.csv")
    capsys.readouterr()
    assert main(["inspect", str(session)]) == 0
    assert "holds 6 motions separated by rest of at least 0.5 s" in capsys.readouterr().out
    scenes = (tmp_path / "scenes.toml").read_text()
    names = [f.stem for f in files]
    for k, name in zip((1, 3, 5), names, strict=True):
        scenes = scenes.replace(f"[scenes.{name}]", f"[scenes.session_{k}]")
    (tmp_path / "session_scenes.toml").write_text(scenes)
    argv = ["import", str(session), "--task", str(tmp_path / "task.toml")]
    argv += ["--env", str(tmp_path / "session_scenes.toml")]
    # whole: the scene lookup fails, after the warning that names the motions
    assert main([*argv, "-o", str(tmp_path / "whole")]) == 2
    assert "holds 6 motions" in capsys.readouterr().err
    out = tmp_path / "demos"
    assert main([*argv, "--split", "--motions", "1,3,5", "-o", str(out), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["demonstrations"]
    assert [r["motion"]["index"] for r in rows] == [1, 3, 5]
    assert sorted(p.name for p in out.glob("*.npz")) == [f"session_{k}.npz" for k in (1, 3, 5)]
    demos = [ikkt.Demonstration.load(out / f"session_{k}.npz") for k in (1, 3, 5)]
    assert [d.name for d in demos] == ["session_1", "session_3", "session_5"]
    learn = ["learn", str(tmp_path / "task.toml"), *map(str, sorted(out.glob("*.npz")))]
    assert main([*learn, "-o", str(tmp_path / "m.json"), "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)["robust"]
    assert rob["explained"], rob["verdict"]
    total = sum(bench.THETA.values())
    for k, v in bench.THETA.items():
        assert abs(rob["theta"][k] - v / total) < 0.1 * v / total, (k, rob["theta"])
    # errors name the cause
    assert main([*argv, "--split", "--motions", "2,9", "-o", str(tmp_path / "x")]) == 2
    assert "holds 6 motion(s)" in (err := capsys.readouterr().err) and "1 to 6" in err
    assert main([*argv, "--motions", "1", "-o", str(tmp_path / "x")]) == 2
    assert "give --split too" in capsys.readouterr().err
    assert main([*argv, "--split", "-o", str(tmp_path / "one.npz")]) == 2
    assert "give a folder" in capsys.readouterr().err
    plain = [*argv[:-1], str(tmp_path / "scenes.toml"), "--split", "-o", str(tmp_path / "x")]
    assert main(plain) == 2  # scenes named like the recordings, not like the motions
    assert "no scene named 'session_1'" in (err := capsys.readouterr().err)
    assert "name the scene like the motion ('session_1'" in err
    # or the scene file's scenes in their order, one per motion kept
    ordered = tmp_path / "ordered"
    assert main([*plain[:-1], str(ordered), "--motions", "1,3,5", "--scene-order"]) == 0
    said = capsys.readouterr()
    assert "only scene" not in said.out + said.err  # given by their order, not the only one
    for k in (1, 3, 5):
        got = ikkt.Demonstration.load(ordered / f"session_{k}.npz")
        want = ikkt.Demonstration.load(out / f"session_{k}.npz")  # by name: the same scene
        for key in want.y:
            np.testing.assert_array_equal(got.y[key], want.y[key])
    assert main([*plain, "--scene-order"]) == 2  # 6 motions, 3 scenes
    assert "has 6 motion(s) to import but the scene file 3 scene(s)" in capsys.readouterr().err
    assert main([*argv[:-2], "--scene-order", "-o", str(tmp_path / "x")]) == 2
    assert "give --split too" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() or not list((tmp_path / "x").glob("*.npz"))


def test_cli_simulates_a_session_that_import_takes_apart(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ikkt simulate --session``: one file, each scene's motion and its return; the motions
    start where simulation.json says, and ``--split --motions 1,3,5 --scene-order`` recovers
    each scene's motion (θ within 10 %); a rest too short to split at is refused."""
    from ikkt.cli import main

    opts = ["--rate", "100", "--noise", "1e-4", "--rest", "0.5", "--session", "teach"]
    files, facts = simulate_workflow(tmp_path, *opts)
    assert [f.name for f in files] == ["teach.csv"]
    assert [r["kind"] for r in facts["recordings"]] == ["motion", "return"] * 3
    rec = read_recording(files[0])
    found = find_motions(rec)
    assert len(found) == 6
    for m, r in zip(found, facts["recordings"], strict=True):  # found within 0.3 s of onset
        assert r["onset_s"] <= rec.t[m.first] < r["onset_s"] + 0.3, (m, r)
    argv = ["import", str(files[0]), "--task", str(tmp_path / "task.toml")]
    argv += ["--env", str(tmp_path / "scenes.toml"), "--split", "--motions", "1,3,5"]
    assert main([*argv, "--scene-order", "-o", str(tmp_path / "d")]) == 0
    capsys.readouterr()
    learn = ["learn", str(tmp_path / "task.toml"), *map(str, sorted((tmp_path / "d").glob("*")))]
    assert main([*learn, "-o", str(tmp_path / "m.json"), "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)["robust"]
    total = sum(bench.THETA.values())
    for k, v in bench.THETA.items():
        assert abs(rob["theta"][k] - v / total) < 0.1 * v / total, (k, rob["theta"])
    bad = ["simulate", str(tmp_path / "task.toml"), "--env", str(tmp_path / "scenes.toml")]
    assert main([*bad, "--session", "s", "--rest", "0.1", "-o", str(tmp_path / "x")]) == 2
    assert "--session needs --rest ≥ 0.25 s" in capsys.readouterr().err
