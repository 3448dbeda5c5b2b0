"""Demonstrations: files (.npz, .csv), checks against a problem, validation, resampling."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import ikkt
from ikkt.demos import Demonstration, load_demonstrations
from ikkt.errors import DemonstrationError
from ikkt.features import FramePosition, HalfSpace, JointAcceleration, JointLimits
from ikkt.problem import MotionProblem

HAND = "panda_hand_tcp"


@pytest.fixture(scope="module")
def setup():
    rob = ikkt.robots.panda()
    pb = MotionProblem(rob, T=10, tau=0.1, order=2)
    pb.add_cost(JointAcceleration(rob), "all", param="acc")
    pb.add_eq(FramePosition(rob, HAND, target="target"), "final", name="reach")
    pb.add_ineq(HalfSpace(rob, HAND, normal=[0, 0, 1], offset="floor"), "all", name="floor")
    pb.add_ineq(JointLimits(rob), "all")
    p0, _ = rob.frame_pose(rob.home, HAND)
    y = {"target": p0 + np.array([0.1, 0.1, -0.1]), "floor": np.array([p0[2] - 0.3])}
    sol = ikkt.optimize(pb, None, y)
    assert sol.converged
    return pb, y, Demonstration.from_solution(pb, sol, y, name="reach0")


def test_npz_round_trip(setup, tmp_path) -> None:
    pb, y, demo = setup
    demo.metadata["operator"] = "test"
    path = demo.save(tmp_path / "d")  # .npz appended
    assert path.name == "d.npz" and [p.name for p in tmp_path.iterdir()] == ["d.npz"]
    back = Demonstration.load(path, problem=pb)
    np.testing.assert_array_equal(back.x, demo.x)
    assert back.prefix is not None and demo.prefix is not None
    np.testing.assert_array_equal(back.prefix, demo.prefix)
    assert set(back.y) == set(y) and all(np.array_equal(back.y[k], y[k]) for k in y)
    assert back.name == "reach0" and back.tau == pb.tau
    assert back.joint_names == pb.robot.joint_names
    assert back.metadata["operator"] == "test"
    with np.load(path) as data:  # the documented layout
        header = json.loads(str(data["header"]))
        assert header["format"] == "ikkt-demonstration" and header["version"] == 1
        assert sorted(data.files) == ["env_floor", "env_target", "header", "prefix", "x"]
    assert len(load_demonstrations([path, path])) == 2


def test_npz_written_by_hand_is_read(setup, tmp_path) -> None:
    """A user's own tool only needs numpy arrays and a JSON string."""
    pb, y, demo = setup
    header = {"format": "ikkt-demonstration", "version": 1, "name": "mine", "env": ["target"]}
    path = tmp_path / "mine.npz"
    np.savez(
        path,
        x=demo.x,
        header=np.array(json.dumps(header)),
        env_target=y["target"],
    )
    back = Demonstration.load(path)
    assert back.name == "mine" and back.prefix is None and back.tau is None
    with pytest.raises(DemonstrationError, match="floor"):
        back.check(pb)  # the floor offset is missing from y


def test_bad_files(tmp_path) -> None:
    with pytest.raises(DemonstrationError, match="does not exist"):
        Demonstration.load(tmp_path / "none.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(DemonstrationError, match="junk.npz' is not an .npz file"):
        Demonstration.load(junk)
    np.savez(tmp_path / "nohead.npz", x=np.zeros((3, 7)))
    with pytest.raises(DemonstrationError, match="header"):
        Demonstration.load(tmp_path / "nohead.npz")
    newer = {"format": "ikkt-demonstration", "version": 99}
    np.savez(tmp_path / "newer.npz", x=np.zeros((3, 7)), header=np.array(json.dumps(newer)))
    with pytest.raises(DemonstrationError, match="newer"):
        Demonstration.load(tmp_path / "newer.npz")
    nan = {"format": "ikkt-demonstration", "version": 1}
    x = np.zeros((3, 7))
    x[1, 1] = np.nan
    np.savez(tmp_path / "nan.npz", x=x, header=np.array(json.dumps(nan)))
    with pytest.raises(DemonstrationError, match=r"NaN.*\(1, 1\)"):
        Demonstration.load(tmp_path / "nan.npz")


def test_csv_round_trip(setup, tmp_path) -> None:
    pb, y, demo = setup
    path = demo.to_csv(tmp_path / "x.csv")
    first = path.read_text().splitlines()[0]
    assert first == "time," + ",".join(pb.robot.joint_names)
    back = Demonstration.from_csv(path, y=y)
    np.testing.assert_array_equal(back.x, demo.x)
    assert back.tau == pytest.approx(pb.tau)
    back.check(pb)
    assert Demonstration.load(path).T == demo.T  # .csv through load()


def test_csv_errors(tmp_path) -> None:
    p = tmp_path / "a.csv"
    p.write_text("1,2\n3,4\n")
    with pytest.raises(DemonstrationError, match="first row"):
        Demonstration.from_csv(p)
    p.write_text("time,j1\n0,1\n0.1,2\n0.35,3\n")
    with pytest.raises(DemonstrationError, match="uniform"):
        Demonstration.from_csv(p)
    p.write_text("j1,j2\n1,x\n")
    with pytest.raises(DemonstrationError, match="non-numeric"):
        Demonstration.from_csv(p)


def test_check_against_the_problem(setup) -> None:
    pb, y, demo = setup
    with pytest.raises(DemonstrationError, match=r"T=9 .*T=10.*resample\(10\)"):
        demo.copy(x=demo.x[:-1], tau=None).check(pb)
    with pytest.raises(DemonstrationError, match="tau=0.05"):
        demo.copy(tau=0.05).check(pb)
    with pytest.raises(DemonstrationError, match="prefix has shape"):
        demo.copy(prefix=demo.x[:1]).check(pb)
    names = list(pb.robot.joint_names)
    perm = [6, 0, 1, 2, 3, 4, 5]
    shuffled = demo.copy(
        x=demo.x[:, perm],
        prefix=None if demo.prefix is None else demo.prefix[:, perm],
        joint_names=[names[i] for i in perm],
    )
    x, prefix, _ = shuffled.check(pb)
    np.testing.assert_array_equal(x, demo.x)
    wrong = demo.copy(joint_names=[*names[:-1], "elbow"])
    with pytest.raises(DemonstrationError, match="unknown \\['elbow'\\]"):
        wrong.check(pb)
    with pytest.raises(DemonstrationError, match="NaN"):
        Demonstration(np.full((3, 7), np.inf))
    with pytest.raises(DemonstrationError, match="2 dimensions"):
        Demonstration(np.zeros(7))
    with pytest.raises(DemonstrationError, match="joint names"):
        Demonstration(np.zeros((3, 7)), joint_names=["a"])


def test_nan_written_after_construction_is_named_by_learning_and_save(setup, tmp_path) -> None:
    """demo.x is writable: a NaN written into it later reaches neither learning (which named no
    demonstration, or failed inside scipy) nor a file that load would refuse."""
    pb, y, demo = setup
    bad = demo.copy(name="cleaned")
    bad.x = bad.x.copy()
    bad.x[4, 2] = np.nan
    said = r"demonstration 'cleaned': x\[4, 2\] is nan \(time step t=5, joint 'panda_joint3'\)"
    for learn in (
        lambda: ikkt.learn(pb, [demo, bad]),
        lambda: ikkt.learn_robust(pb, [demo, bad]),
        lambda: ikkt.learning.learn_multi([pb, pb], [demo, bad]),
        lambda: bad.check(pb),
    ):
        with pytest.raises(DemonstrationError, match=said):
            learn()
    for write, path in ((bad.save, tmp_path / "bad.npz"), (bad.to_csv, tmp_path / "bad.csv")):
        with pytest.raises(DemonstrationError, match="cannot (save|write CSV): x\\[4, 2\\]"):
            write(path)
    assert list(tmp_path.iterdir()) == []  # nothing written
    pre = demo.copy(name="p")
    assert pre.prefix is not None
    pre.prefix = pre.prefix.copy()
    pre.prefix[-1, 0] = np.inf
    with pytest.raises(DemonstrationError, match=r"prefix\[1, 0\] is inf \(time step t=0"):
        pre.check(pb)
    env = demo.copy(name="e")
    env.y["floor"] = np.array([np.nan])
    with pytest.raises(DemonstrationError, match=r"'e': y\['floor'\] holds NaN"):
        ikkt.learn(pb, [env])


def test_from_solution_refuses_another_problems_solution(setup) -> None:
    """A PR2 motion (7 joints, same T and k) was labelled with the Panda's joint names and
    passed check(pb); a solution of another horizon was wrapped too."""
    pb, y, demo = setup
    pr2 = ikkt.robots.pr2_right_arm()
    other = MotionProblem(pr2, T=pb.T, tau=pb.tau, order=2)
    other.add_cost(JointAcceleration(pr2), "all", param="acc")
    sol = ikkt.optimize(other, None, {})
    with pytest.raises(DemonstrationError, match=r"'cross'\): the solution moves robot 'pr2"):
        Demonstration.from_solution(pb, sol, y, name="cross")
    longer = MotionProblem(pb.robot, T=pb.T + 2, tau=pb.tau, order=2)
    longer.add_cost(JointAcceleration(pb.robot), "all", param="acc")
    sol = ikkt.optimize(longer, None, {})
    with pytest.raises(DemonstrationError, match=r"x has shape \(12, 7\) but .* \(10, 7\)"):
        Demonstration.from_solution(pb, sol, y)
    with pytest.raises(DemonstrationError, match="must be an ikkt.Solution .* got ndarray"):
        Demonstration.from_solution(pb, demo.x, y)
    same = MotionProblem(pb.robot, T=pb.T, tau=pb.tau, order=2)  # another problem, same robot
    same.add_cost(JointAcceleration(pb.robot), "all", param="acc")
    assert Demonstration.from_solution(pb, ikkt.optimize(same, None, {}), y).T == pb.T


def test_validate_reports_per_term(setup) -> None:
    pb, y, demo = setup
    rep = demo.validate(pb)
    assert rep.ok and {c.term for c in rep.constraints} == {"reach", "floor", "joint_limits"}
    assert next(c for c in rep.constraints if c.term == "reach").active_rows == 3
    bad = demo.x.copy()
    bad[-1, 0] += 0.2  # moves the hand away from the target at t = T
    bad[4, 3] = pb.robot.upper[3] + 0.05  # elbow joint beyond its upper limit at t = 5
    rep = demo.copy(x=bad).validate(pb, tol=1e-6)
    assert not rep.ok
    reach = next(c for c in rep.constraints if c.term == "reach")
    assert reach.time == pb.T and reach.max_violation > 1e-3
    assert rep.joint_limit_violations["panda_joint4"][1] == 5
    with pytest.raises(DemonstrationError, match=r"'reach'.*t=10"):
        demo.copy(x=bad).validate(pb, strict=True)
    assert "panda_joint4" in rep.summary()


def test_resample(setup) -> None:
    _, _, demo = setup
    assert demo.prefix is not None
    same = demo.resample(demo.T)
    np.testing.assert_allclose(same.x, demo.x, atol=1e-14)
    # a motion linear in time is reproduced exactly at any rate
    T0, n = 10, 7
    start = np.zeros(n)
    slope = np.linspace(0.1, 0.7, n)
    x = np.outer(np.arange(1, T0 + 1) / T0, slope)
    d = Demonstration(x, prefix=np.tile(start, (2, 1)), tau=0.1)
    up = d.resample(25)
    np.testing.assert_allclose(up.x, np.outer(np.arange(1, 26) / 25, slope), atol=1e-14)
    assert up.tau == pytest.approx(0.1 * 10 / 25)
    assert up.prefix is not None and np.all(up.prefix == 0)  # at rest stays at rest
    assert up.metadata["resampled_from_T"] == 10
    # without a prefix: the first and last samples are kept
    free = Demonstration(x, tau=0.1).resample(4)
    np.testing.assert_allclose(free.x[[0, -1]], x[[0, -1]])
    assert free.tau == pytest.approx(0.1 * 9 / 3)
    with_start = Demonstration(x).resample(5, start=start)
    np.testing.assert_allclose(with_start.x, np.outer(np.arange(1, 6) / 5, slope), atol=1e-14)
    with pytest.raises(DemonstrationError, match="T must be"):
        demo.resample(0)


def test_from_csv_accepts_jitter_ms_times_and_semicolons(tmp_path) -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((20, 2))
    t_ms = 20.0 * np.arange(1, 21) + rng.uniform(-0.5, 0.5, 20)  # ±0.5 ms jitter at 50 Hz
    p = tmp_path / "rec.csv"
    rows = "\n".join(f"{t:.3f};{a:.17g};{b:.17g}" for t, (a, b) in zip(t_ms, x, strict=True))
    p.write_text("time_ms;j1;j2\n" + rows + "\n")
    d = Demonstration.from_csv(p)
    assert d.joint_names == ("j1", "j2") and d.tau == pytest.approx(0.02, rel=1e-3)
    np.testing.assert_array_equal(d.x, x)
    irregular = t_ms.copy()
    irregular[10:] += 15.0  # a 15 ms gap: not clock noise
    p.write_text(
        "time_ms;j1;j2\n"
        + "\n".join(f"{t:.3f};{a:.17g};{b:.17g}" for t, (a, b) in zip(irregular, x, strict=True))
    )
    with pytest.raises(DemonstrationError, match="not evenly spaced.*to_demonstration"):
        Demonstration.from_csv(p)


def test_errors_about_a_loaded_demonstration_name_its_file(setup, tmp_path) -> None:
    """With ``demos/*.npz`` the header's name alone does not say which file is wrong."""
    pb, y, demo = setup

    def named(path, what: str) -> str:
        return "^" + re.escape(f"{path} (demonstration 'reach0'): {what}")

    x = demo.x.copy()
    x[2, 3] = np.nan
    header = {"format": "ikkt-demonstration", "version": 1, "name": "reach0"}
    np.savez(tmp_path / "nan.npz", x=x, header=np.array(json.dumps(header)))
    with pytest.raises(DemonstrationError, match=named(tmp_path / "nan.npz", "x contains NaN")):
        Demonstration.load(tmp_path / "nan.npz")
    short = demo.copy(x=demo.x[:-1], tau=None).save(tmp_path / "short.npz")
    with pytest.raises(DemonstrationError, match=named(short, "x has T=9")):
        Demonstration.load(short, pb)
    narrow = demo.copy(x=demo.x[:, :6], prefix=None, joint_names=None).save(tmp_path / "n.npz")
    with pytest.raises(DemonstrationError, match=named(narrow, "x has 6 columns")):
        load_demonstrations([demo.save(tmp_path / "ok.npz"), narrow], pb)
    csv = demo.copy(x=demo.x[:-1]).to_csv(tmp_path / "short.csv")
    with pytest.raises(DemonstrationError, match=re.escape(f"{csv} (demonstration 'short')")):
        Demonstration.from_csv(csv, y=y).check(pb)
    with pytest.raises(DemonstrationError, match=r"^demonstration 'reach0': x has T=9"):
        demo.copy(x=demo.x[:-1], tau=None).check(pb)  # in memory: no file to name
    assert Demonstration.load(short).copy().source == short
    off = demo.x.copy()
    off[-1, 0] += 0.2  # the hand misses the target: learning refuses the demonstration
    moved = demo.copy(x=off).save(tmp_path / "moved.npz")
    with pytest.raises(
        DemonstrationError, match=re.escape(f"{moved} (demonstration 'reach0') violates")
    ):
        ikkt.learn(pb, [Demonstration.load(moved)])


def test_files_that_are_not_npz_archives_say_so(setup, tmp_path, capsys) -> None:
    """Never numpy's advice to load a file with ``allow_pickle``; the CLI prints one line."""
    _, _, demo = setup
    whole = demo.save(tmp_path / "whole.npz").read_bytes()
    crc = bytearray(whole)
    crc[200:260] = b"x" * 60  # inside the first array's data: its checksum fails
    cases = {
        "text.npz": (b"hello, this is not an archive\n" * 3, "it is not a zip archive"),
        "empty.npz": (b"", "it is empty"),
        "half.npz": (whole[: len(whole) // 2], "damaged .npz (zip) archive, truncated or corrupt"),
        "crc.npz": (bytes(crc), "damaged .npz (zip) archive, truncated or corrupt (Bad CRC"),
    }
    for name, (content, fragment) in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(DemonstrationError) as info:
            Demonstration.load(tmp_path / name)
        message = str(info.value)
        assert name in message and fragment in message and "pickle" not in message, message
    np.save(tmp_path / "one.npy", np.zeros(3))
    (tmp_path / "one.npy").rename(tmp_path / "one.npz")
    with pytest.raises(DemonstrationError, match="is not an .npz file .*single .npy array"):
        Demonstration.load(tmp_path / "one.npz")
    np.savez(tmp_path / "obj.npz", x=np.array([{"a": 1}], dtype=object), header=np.array("{}"))
    with pytest.raises(DemonstrationError, match="obj.npz.*Python objects.*does not load"):
        Demonstration.load(tmp_path / "obj.npz")
    from ikkt.cli import main

    assert main(["inspect", str(tmp_path / "text.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert "text.npz' is not an .npz file" in err and "allow_pickle" not in err, err


@pytest.mark.parametrize("with_prefix", [True, False])
@pytest.mark.parametrize("T_rec,tau", [(8, 0.125), (8, 0.08), (10, 0.08), (6, 0.2)])
def test_the_grid_hint_is_code_that_fixes_it(setup, T_rec, tau, with_prefix) -> None:
    """A demonstration off the problem's grid (T = 10, τ = 0.1: 1 s) names the call that puts
    it there; following the hint passes the check. resample alone keeps the duration, so a
    0.64 s recording also needs copy(tau=) (it said resample(10), then refused τ = 0.064)."""
    pb, y, _ = setup
    x = pb.x0 + np.outer(np.arange(1, T_rec + 1) / T_rec, np.linspace(0.01, 0.07, pb.n))
    demo = Demonstration(x, prefix=pb.prefix if with_prefix else None, tau=tau, y=y)
    with pytest.raises(DemonstrationError) as info:
        demo.check(pb)
    hint = info.value.hint
    assert hint is not None and hint.startswith("use demo")
    code = hint.removeprefix("use ").split(":")[0].replace("problem.x0", "pb.x0")
    fixed = eval(code, {"demo": demo, "pb": pb})
    fixed.check(pb)
    assert ("copy(tau=0.1)" in code) == (abs(T_rec * tau - 1.0) > 1e-9)
