"""The drawer scene (paper §5.2) and the simulated teacher, reduced: T = 25.

The quick run goes through the command line with stderr on a pseudo terminal, so that the one
run also shows the progress bars a terminal gets (cli/output.py; the piped output is checked on
the quick box-slide run, test_box_slide_quick_run.py).
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import sys
import termios
from pathlib import Path

import numpy as np
import pytest

from ikkt import cli
from ikkt.errors import InvalidInputError
from ikkt.experiments import drawer as dw
from ikkt.experiments import heldout_tables, primitives
from ikkt.experiments import teacher as tc
from ikkt.features.contact import axis_frame
from ikkt.robots import pr2_right_arm

T = 25


@pytest.fixture(scope="module")
def problem():
    return dw.drawer_problem(T=T)


@pytest.fixture(scope="module")
def demos(problem):
    train = [d for d in dw.default_drawers() if d.name in dw.TRAIN]
    return dw.teacher_demos(problem, train)


def test_minimum_jerk_profile() -> None:
    u = np.linspace(0, 1, 101)
    s = tc.minimum_jerk(u)
    assert s[0] == 0 and s[-1] == 1 and np.isclose(s[50], 0.5)
    assert np.all(np.diff(s) >= 0)
    ds = np.gradient(s, u)
    assert abs(ds[0]) < 1e-3 and abs(ds[-1]) < 1e-3  # starts and ends at rest


def test_task_path_passes_waypoints_at_rest() -> None:
    R1 = axis_frame([0, 1, 0])
    wps = [tc.Waypoint(4.5, (0.5, 0.0, 0.8), tuple(map(tuple, R1))), tc.Waypoint(10, (0.6, 0, 0.8))]
    pos, rot = tc.task_path(np.array([0.4, 0.1, 0.7]), np.eye(3), wps, 12)
    assert pos.shape == (12, 3) and rot.shape == (12, 3, 3)
    np.testing.assert_allclose(pos[9], [0.6, 0, 0.8])
    np.testing.assert_allclose(pos[10:], np.tile([0.6, 0, 0.8], (2, 1)))
    np.testing.assert_allclose(rot[-1], R1, atol=1e-12)
    with pytest.raises(InvalidInputError, match="increase"):
        tc.task_path(
            np.zeros(3), np.eye(3), [tc.Waypoint(5, (0, 0, 0)), tc.Waypoint(3, (0, 0, 0))], 8
        )


def test_ik_reaches_a_pose() -> None:
    robot = pr2_right_arm()
    target = np.array([0.65, -0.3, 0.75])
    ik = tc.solve_ik(robot, dw.HAND, target, np.eye(3), x0=np.array(dw.READY))
    assert ik.converged
    p, R = robot.frame_pose(ik.x, dw.HAND)
    np.testing.assert_allclose(p, target, atol=1e-5)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-4)
    lo, hi = robot.lower, robot.upper
    assert np.all(ik.x >= lo) and np.all(ik.x <= hi)


def test_smooth_noise_statistics() -> None:
    rng = np.random.default_rng(0)
    n = tc.smooth_noise((4000, 3), 2e-3, 3.0, rng)
    assert np.allclose(n.std(axis=0), 2e-3, rtol=0.15)
    white = tc.smooth_noise((4000, 3), 2e-3, 0.0, rng)
    # smoothing removes most of the high-frequency content
    assert np.std(np.diff(n, axis=0)) < 0.3 * np.std(np.diff(white, axis=0))
    assert not tc.smooth_noise((5, 2), 0.0, 3.0, rng).any()


def test_problem_structure(problem) -> None:
    assert problem.parameters == dw.PARAMETERS
    assert dw.contact_time(problem) == (3 * T) // 5
    np.testing.assert_allclose(problem.x0, dw.READY)
    kinds = {t.name: t.kind for t in problem.terms}
    assert kinds["touch"] == "eq"
    assert {kinds[k] for k in ("shelf", "drawer_clear", "joint_limits")} == {"ineq"}
    with pytest.raises(InvalidInputError, match="contact time"):
        dw.drawer_problem(T=10, C=1)


def test_teacher_demonstrations_close_the_drawers(problem, demos) -> None:
    for d in demos:
        assert d.metadata["generator"].startswith("ikkt.experiments.teacher")
        assert d.metadata["max_tracking_error_m"] < 1e-5
        m = dw.evaluate_drawer(problem, d.x, d.y)
        assert m["closed"] and m["max_axis_deviation_m"] < 5e-3
        assert m["joint_limits_ok"]
        # the hand passes the drawer front at C (up to the noise)
        rep = d.validate(problem, tol=2e-3)
        assert rep.ok, rep.summary()


def test_evaluate_drawer_detects_a_failure(problem, demos) -> None:
    d = demos[0]
    still = np.tile(problem.x0, (problem.T, 1))  # never moves: not closed, far off the axis
    m = dw.evaluate_drawer(problem, still, d.y)
    assert not m["closed"] and m["final_error_m"] > 0.05
    assert not dw.success({**m, "converged": True})


def test_problem_has_the_approach_candidates(problem) -> None:
    A = dw.approach_time(problem)
    assert A == round(dw.APPROACH_FRACTION * T) and 1 <= A < dw.contact_time(problem)
    for name in ("approach axis", "approach front", "approach above", "approach side"):
        assert name in problem.parameters
    y = dw.drawer_env(dw.default_drawers()[0])
    frame = axis_frame(y["drawer_axis"])
    rel_above = (y["approach_above"] - y["drawer_front"]) @ frame
    assert rel_above[2] == pytest.approx(dw.ABOVE_HEIGHT)  # off the axis: a distractor


def test_teacher_lines_up_with_the_axis_before_A(problem, demos) -> None:
    for d in demos:
        m = dw.evaluate_drawer(problem, d.x, d.y)
        assert m["max_approach_deviation_m"] < 0.3 * dw.APPROACH_TOL


CONTROL = ("\x1b", "\r")


def _pty_run(argv: list[str]) -> tuple[int, str, str]:
    """``argv`` with stderr on a 100 × 30 pseudo terminal and stdout piped."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 100, 0, 0))
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=slave,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "TERM": "xterm"},
    )
    os.close(slave)
    err = b""
    while True:
        ready, _, _ = select.select([master], [], [], 0.2)
        if ready:
            try:
                chunk = os.read(master, 65536)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            err += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    assert proc.stdout is not None
    out = proc.stdout.read().decode()
    return proc.wait(timeout=60), out, err.decode(errors="replace")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, str, Path, Path]:
    """``ikkt reproduce drawer --quick --json J --plots F --robot-figures stick`` on a terminal
    (about 50 s): exit status, stdout, the terminal's output, ``J`` and ``F``."""
    tmp = tmp_path_factory.mktemp("drawer_quick")
    out, figs = tmp / "drawer.json", tmp / "figs"
    argv = ["reproduce", "drawer", "--quick", "--json", str(out), "--plots", str(figs),
            "--robot-figures", "stick"]  # fmt: skip
    rc, stdout, terminal = _pty_run([sys.executable, "-m", "ikkt.cli", *argv])
    return rc, stdout, terminal, out, figs


def test_reproduce_quick_cli(quick_run, tmp_path: Path) -> None:
    _, text, terminal, out, _ = quick_run
    assert out.is_file(), terminal[-2000:]  # the run's errors are on its terminal
    assert "held-out drawers" in text and "success: 4/4 drawers" in text
    r = json.loads(out.read_text())
    assert set(r["theta_learned"]) == set(dw.PARAMETERS)
    assert abs(sum(r["theta_learned"].values()) - 1) < 1e-9
    heldout_tables.check_rows(r["heldout"])
    held = [d.name for d in dw.default_drawers() if d.name not in dw.TRAIN]
    methods = ["learned", "plain", "refine", "robust", "uniform", "random"]
    if primitives.unavailable() is None:
        methods += ["promp", "dmp"]
    assert list(r["heldout_aggregate"]) == methods
    by = {(x["method"], x["scene"]): x for x in r["heldout"] if "draw" not in x}
    for scene in held:
        assert by["learned", scene]["success"]  # lines up with the axis like the teacher
        uni = by["uniform", scene]
        assert not uni["success"] and uni["max_approach_deviation_m"] > dw.APPROACH_TOL
        assert by["learned", scene]["rms_task"] < 0.5 * uni["rms_task"]
    assert r["acceptance"]["uniform_failures"] == len(held)
    assert all(t["success"] for t in r["teacher"])  # the teacher meets its own criterion
    assert r["success_count"] == 4
    for path in r["plots"].values():
        assert Path(path).read_bytes()[:4] == b"\x89PNG"
    assert "heldout" in r["plots"]
    # `ikkt plot` draws the same figures from the JSON alone
    again = tmp_path / "again"
    assert cli.main(["plot", str(out), "--out", str(again), "--robot-figures", "stick"]) == 0
    assert sorted(p.name for p in again.glob("*.png")) == sorted(
        Path(p).name for p in r["plots"].values()
    )


def test_a_terminal_shows_a_progress_bar_per_stage(quick_run) -> None:
    rc, out, err, _, _ = quick_run
    assert rc == 0, err[-2000:]
    assert not any(c in out for c in CONTROL)  # stdout is a pipe: plain
    # a counted loop at the top (a stage), and one inside a stage without a count (labelled
    # with the stage's name); bars show after BAR_DELAY (0.5 s): the teacher demonstrations
    # take less since Robot.frame_pose is pinocchio's (10 µs, was 0.4 ms), the figures ~4 s
    for bar in ("figures: 100%", "held-out table › re-planning: 100%"):
        assert bar in err, err[-3000:]
    assert "\r" in err and "|" in err
