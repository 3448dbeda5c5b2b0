"""Property-based tests (hypothesis): the file formats and the solver's honesty.

* Demonstration (``.npz``) and model (``.json``) files: random content round-trips exactly;
  a file cut at any byte, or with a random header field replaced by a random JSON value, or
  with random bytes overwritten, either loads or raises a named :class:`ikkt.IkktError` —
  never another exception.
* The solver on random small Panda scenes: a converged solution is feasible and stationary
  when checked independently through a fresh :class:`ikkt.Evaluation` (multipliers computed
  here by least squares); a non-converged one names terms that really are violated, or says
  "feasible" only when it is.

Example counts are kept small (``max_examples``) so the module runs in well under a minute.
"""

from __future__ import annotations

import functools
import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import ikkt  # noqa: E402
from ikkt import DemonstrationError, IkktError, InvalidInputError  # noqa: E402
from ikkt.features import FramePosition, JointAcceleration, JointLimits, SphereDistance  # noqa: E402
from ikkt.learning import LearnedModel  # noqa: E402

FILES = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SOLVER = settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
names = st.text(st.characters(codec="utf-8", exclude_characters="\0"), min_size=1, max_size=12)
json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | finite | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)


# ================================================================================ demonstrations
@st.composite
def demonstrations(draw: Any) -> ikkt.Demonstration:
    T = draw(st.integers(1, 5))
    n = draw(st.integers(1, 4))
    x = draw(st.lists(finite, min_size=T * n, max_size=T * n))
    env_names = draw(
        st.lists(st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True), max_size=3, unique=True)
    )
    y = {k: np.array(draw(st.lists(finite, min_size=1, max_size=4))) for k in env_names}
    k = draw(st.integers(0, 2))
    prefix = (
        None
        if k == 0
        else np.array(draw(st.lists(finite, min_size=k * n, max_size=k * n))).reshape(k, n)
    )
    joints = draw(st.none() | st.lists(names, min_size=n, max_size=n, unique=True))
    tau = draw(st.none() | st.floats(min_value=1e-4, max_value=10.0))
    meta = draw(
        st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=5), max_size=3)
    )
    return ikkt.Demonstration(
        np.array(x).reshape(T, n),
        y,
        prefix=prefix,
        name=draw(names),
        tau=tau,
        joint_names=joints,
        metadata=meta,
    )


def same_demo(a: ikkt.Demonstration, b: ikkt.Demonstration) -> None:
    np.testing.assert_array_equal(a.x, b.x)
    assert (a.prefix is None) == (b.prefix is None)
    if a.prefix is not None:
        np.testing.assert_array_equal(a.prefix, b.prefix)
    assert a.y.keys() == b.y.keys()
    for k in a.y:
        np.testing.assert_array_equal(a.y[k], b.y[k])
    assert (a.name, a.tau, a.joint_names, a.metadata) == (b.name, b.tau, b.joint_names, b.metadata)


def load_or_named_error(path: Path, loader: Any, error: type[IkktError]) -> object | None:
    """Load ``path``; a failure must be ``error`` (an IkktError) naming the file."""
    try:
        return loader(path)
    except IkktError as exc:
        assert isinstance(exc, error), f"{type(exc).__name__}: {exc}"
        assert str(exc), "empty message"
        return None


@FILES
@given(demonstrations())
def test_demo_files_round_trip(demo: ikkt.Demonstration) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = demo.save(Path(tmp) / "d.npz")
        same_demo(demo, ikkt.Demonstration.load(path))


@functools.lru_cache(maxsize=1)
def demo_bytes() -> bytes:
    demo = ikkt.Demonstration(
        np.arange(12.0).reshape(4, 3),
        {"goal": np.ones(3)},
        name="cut",
        tau=0.1,
        joint_names=["a", "b", "c"],
        metadata={"who": "test"},
    )
    with tempfile.TemporaryDirectory() as tmp:
        return demo.save(Path(tmp) / "d.npz").read_bytes()


def test_demo_file_cut_at_every_byte_is_a_named_error(tmp_path: Path) -> None:
    data = demo_bytes()
    path = tmp_path / "cut.npz"
    for k in range(len(data)):
        path.write_bytes(data[:k])
        with pytest.raises(DemonstrationError, match="cut.npz"):
            ikkt.Demonstration.load(path)


@FILES
@given(st.data())
def test_demo_header_mutations_load_or_fail_by_name(data: Any) -> None:
    with np.load(_demo_file(demo_bytes()), allow_pickle=False) as f:
        arrays = {k: np.array(f[k]) for k in f.files}
    header = json.loads(str(arrays["header"]))
    key = data.draw(st.sampled_from([*header, "extra"]))
    if data.draw(st.booleans()):
        header[key] = data.draw(json_values)
    else:
        header.pop(key, None)
    arrays["header"] = np.array(json.dumps(header))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "mutated.npz"
        np.savez(path, **arrays)
        load_or_named_error(path, ikkt.Demonstration.load, DemonstrationError)


@FILES
@given(st.data())
def test_demo_byte_corruption_loads_or_fails_by_name(data: Any) -> None:
    raw = bytearray(demo_bytes())
    for _ in range(data.draw(st.integers(1, 8))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flipped.npz"
        path.write_bytes(bytes(raw))
        load_or_named_error(path, ikkt.Demonstration.load, DemonstrationError)


def _demo_file(data: bytes) -> Any:
    import io

    return io.BytesIO(data)


# ================================================================================ models
@st.composite
def models(draw: Any) -> LearnedModel:
    params = draw(st.lists(names, min_size=1, max_size=5, unique=True))
    theta = {p: draw(st.floats(min_value=0.0, max_value=1.0)) for p in params}
    ident = {p: draw(st.booleans()) for p in params}
    robot = {
        "name": draw(names),
        "joints": draw(st.lists(names, max_size=3)),
        "model_sha256": "0" * 16,
    }
    meta = draw(
        st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=5), max_size=3)
    )
    return LearnedModel(tuple(params), theta, ident, {"name": "p", **meta}, meta, robot)


@FILES
@given(models())
def test_model_files_round_trip(model: LearnedModel) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        back = LearnedModel.load(model.save(Path(tmp) / "m.json"))
    assert back.to_json() == model.to_json()
    assert (back.parameters, back.theta, back.robot) == (model.parameters, model.theta, model.robot)


@functools.lru_cache(maxsize=1)
def model_text() -> str:
    model = LearnedModel(
        ("a", "b"),
        {"a": 0.25, "b": 0.75},
        {"a": True, "b": False},
        {"name": "p"},
        {"x": 1},
        {"name": "r", "joints": ["j"], "model_sha256": "0" * 16},
    )
    with tempfile.TemporaryDirectory() as tmp:
        return model.save(Path(tmp) / "m.json").read_text(encoding="utf-8")


def test_model_file_cut_at_every_byte_is_a_named_error(tmp_path: Path) -> None:
    data = model_text().encode("utf-8")
    path = tmp_path / "cut.json"
    full = LearnedModel.load(_write(path, data))
    for k in range(len(data)):
        path.write_bytes(data[:k])
        if not data[k:].strip():  # only trailing whitespace was cut: still the same model
            assert LearnedModel.load(path) == full
            continue
        with pytest.raises(InvalidInputError, match="cut.json"):
            LearnedModel.load(path)


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@FILES
@given(st.data())
def test_model_mutations_load_or_fail_by_name(data: Any) -> None:
    obj = json.loads(model_text())
    key = data.draw(st.sampled_from([*obj, "extra"]))
    if data.draw(st.booleans()):
        obj[key] = data.draw(json_values)
    else:
        obj.pop(key, None)
    if isinstance(obj.get("theta"), dict) and obj["theta"] and data.draw(st.booleans()):
        inner = data.draw(st.sampled_from(sorted(obj["theta"])))
        obj["theta"][inner] = data.draw(json_values)
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp) / "mutated.json", json.dumps(obj).encode())
        load_or_named_error(path, LearnedModel.load, InvalidInputError)


@FILES
@given(st.data())
def test_model_byte_corruption_loads_or_fails_by_name(data: Any) -> None:
    raw = bytearray(model_text().encode())
    for _ in range(data.draw(st.integers(1, 6))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    with tempfile.TemporaryDirectory() as tmp:
        path = _write(Path(tmp) / "flipped.json", bytes(raw))
        load_or_named_error(path, LearnedModel.load, InvalidInputError)


# ================================================================================ the solver
HAND = "panda_hand_tcp"


@functools.lru_cache(maxsize=1)
def scene_problem() -> ikkt.MotionProblem:
    r = ikkt.robots.panda()
    pb = ikkt.MotionProblem(r, T=10, tau=0.15, order=2, name="random_scene")
    pb.add_cost(JointAcceleration(r), "all", param="transition")
    pb.add_eq(FramePosition(r, HAND, target="target"), "final", name="reach")
    pb.add_ineq(
        SphereDistance(r, [(HAND, 0.03), ("panda_hand", 0.06)], center="obstacle", radius_b=0.08),
        "all",
        name="obstacle",
    )
    pb.add_ineq(JointLimits(r), "all")
    return pb


def independent_check(
    pb: ikkt.MotionProblem, sol: ikkt.Solution, y: dict[str, Any]
) -> dict[str, Any]:
    """Feasibility and stationarity at ``sol.x`` from a fresh evaluation, with least-squares
    multipliers over the equality rows and the inequality rows within 1e-5 of active, those of
    the inequalities ≥ 0 (bounded least squares: where the active rows are dependent — the
    final step's position equality and a contact there — the minimum-norm multipliers can be
    negative although a nonnegative set gives the same residual)."""
    from scipy.optimize import lsq_linear

    ev = pb.evaluate(sol.x, y)
    rows = ev.active_rows(1e-5)
    lam = {t.name: np.zeros((t.times.size, t.feature.dim)) for t in pb.terms if t.kind != "cost"}
    if rows.size:
        grad = ev.cost_gradient(sol.theta)
        lower = np.where(rows.inequality, 0.0, -np.inf)
        fit = lsq_linear(rows.jacobian.T.toarray(), -grad, bounds=(lower, np.inf), tol=1e-14)
        for k in range(rows.size):
            lam[pb.terms[int(rows.term[k])].name][rows.step[k], rows.row[k]] = fit.x[k]
    st_ = ev.stationarity(sol.theta, lam)
    term = ikkt.Termination()
    return {
        "violations": ev.violations(),
        "feasible": ev.max_violation() <= term.tol_violation * (1 + 1e-9),
        "stationary": st_.relative <= term.acceptable_stationarity,
    }


@SOLVER
@example(  # dependent active rows at the last step (a CI run drew it)
    target=(0.3, 0.22046694293811497, 0.1),
    offset=(0.220703125, 0.220703125, 0.0),
    along=0.7381937992967623,
    scale=1e-4,
    far=False,
)
@given(
    target=st.tuples(st.floats(0.3, 0.65), st.floats(-0.45, 0.45), st.floats(0.1, 0.7)),
    offset=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
    along=st.floats(0.0, 1.0),
    scale=st.sampled_from([1e-4, 1e-2, 1.0, 1e2, 1e4]),
    far=st.booleans(),
)
def test_solver_status_is_honest_on_random_scenes(
    target: tuple[float, float, float],
    offset: tuple[float, float, float],
    along: float,
    scale: float,
    far: bool,
) -> None:
    pb = scene_problem()
    start = pb.robot.frame_pose(pb.x0, HAND)[0]
    goal = np.array(target) * (2.2 if far else 1.0)  # far: mostly out of reach
    obstacle = start + along * (goal - start) + 0.1 * np.array(offset)
    y = {"target": goal, "obstacle": obstacle}
    sol = ikkt.optimize(pb, {"transition": scale}, y)
    check = independent_check(pb, sol, y)
    if sol.converged:
        assert check["feasible"], (sol.reason, check["violations"])
        assert check["stationary"], sol.reason
        return
    named = [t for t in check["violations"] if f"{t} (violation" in sol.reason]
    if named:
        tol = ikkt.Termination().tol_violation
        assert all(check["violations"][t] > tol for t in named), (sol.reason, check)
        worst = max(check["violations"], key=check["violations"].get)
        assert worst in named, (sol.reason, check)
    else:
        assert "feasible" in sol.reason and check["feasible"], sol.reason
        assert not check["stationary"], sol.reason
