"""Experiments beyond the paper: time-varying weights, unknown contact steps, other speeds.

* **rbf**: a Panda reaches through a via region towards a goal; the precision of the via point
  varies over time, peaking at the middle ("near contact"): one cost term with 5 Gaussian basis
  functions, ``w_t = Σ_j θ_j b_j(t)`` (:mod:`ikkt.timebasis`). θ* is recovered from optimal
  demonstrations; :func:`plot_weight_profile` draws ``w(t)`` true vs learned.
* **box slide with per-demonstration contact**: box-sliding demonstrations (paper §5.1) whose
  contact step ``C`` differs per demonstration; :func:`ikkt.learning.keytimes.scan_key_times`
  finds each ``C`` (the key time moves the terms in :data:`BOX_KEY`), then learns θ.
* **drawer at two speeds**: drawer-closing demonstrations (paper §5.2) of the same task at two
  durations; θ from each demonstration's own problem
  (:func:`ikkt.learning.alignment.learn_timed`) against θ from equal-speed demonstrations, and
  the approximate alternative (time warping onto one problem,
  :func:`ikkt.learning.alignment.align_demos`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ikkt.demos import Demonstration, add_noise
from ikkt.errors import IkktError
from ikkt.features import FrameLinearVelocity, FramePosition, JointAcceleration
from ikkt.learning.keytimes import KeyedProblem, KeyTime
from ikkt.problem import MotionProblem
from ikkt.robot import Robot
from ikkt.robots import panda
from ikkt.solve import OptimizerOptions, optimize
from ikkt.timebasis import rbf_basis

from . import box_slide, drawer
from ._common import contact_time

if TYPE_CHECKING:
    from matplotlib.axes import Axes

Array = NDArray[np.float64]
TCP = box_slide.TCP
#: tight forward tolerances: the demonstrations' KKT residual is the learner's noise floor
TIGHT = OptimizerOptions.with_tolerances(violation=1e-10, stationarity=1e-10)
#: the rbf case's via-point precision: 5 RBFs over 1..T, peaking in the middle
RBF_COUNT = 5
RBF_PROFILE = (0.02, 0.08, 0.35, 0.08, 0.02)
RBF_OTHERS = {"transition": 0.2, "goal": 0.15, "rest": 0.1}
#: the terms box sliding places relative to its contact step C
BOX_KEY = KeyTime(
    "C",
    at=("pos C", "rot C", "vel C", "touch"),
    after=("contact", "on_face"),
    before=("box_clear",),
)


# ============================================================================ rbf weights
def rbf_problem(
    T: int = 30, robot: Robot | None = None, width: float | None = None
) -> MotionProblem:
    """The rbf case: joint accelerations, a via point weighted by 5 RBFs over 1..T, a goal.

    Args:
        T: time steps (τ = 0.1 s).
        robot: a Panda (default :func:`ikkt.robots.panda`).
        width: RBF standard deviation [steps] (default ``T / 8``).

    Returns:
        Parameters ``transition``, ``via[0..4]``, ``goal``, ``rest``; environment ``via``,
        ``goal`` (3,) [m].
    """
    robot = robot or panda()
    pb = MotionProblem(robot, T=T, tau=0.1, order=2, name="rbf_via")
    pb.add_cost(JointAcceleration(robot), "all", param="transition")
    basis = rbf_basis(RBF_COUNT, T / 8.0 if width is None else width)
    pb.add_cost(
        FramePosition(robot, TCP, target="via"), "all", param="via", weight=1e3, basis=basis
    )
    pb.add_cost(FramePosition(robot, TCP, target="goal"), T, param="goal", weight=1e4)
    pb.add_cost(FrameLinearVelocity(robot, TCP), T, param="rest", weight=1e2)
    return pb


def rbf_theta() -> dict[str, float]:
    """θ* of the rbf case (Σθ = 1)."""
    th = dict(RBF_OTHERS)
    th.update({f"via[{j}]": v for j, v in enumerate(RBF_PROFILE)})
    s = sum(th.values())
    return {k: v / s for k, v in th.items()}


def rbf_scenes(problem: MotionProblem, count: int, seed: int = 0) -> list[dict[str, Array]]:
    """``count`` environments: a via point and a goal around the hand's home position [m]."""
    rng = np.random.default_rng(seed)
    home = problem.robot.frame_kinematics(problem.x0[None], [TCP]).position[0, 0]
    out = []
    for _ in range(count):
        via = home + np.array([0.15, 0.0, -0.15]) + rng.uniform(-0.06, 0.06, 3)
        goal = home + np.array([0.05, 0.2, -0.1]) + rng.uniform(-0.06, 0.06, 3)
        out.append({"via": via, "goal": goal})
    return out


def optimal_demos(
    problem: MotionProblem,
    theta: Mapping[str, float],
    scenes: Sequence[Mapping[str, Array]],
    sigma: float = 0.0,
    seed: int = 1,
) -> list[Demonstration]:
    """Optimal motions for θ in each scene (plus Gaussian joint noise σ [rad]).

    Raises:
        IkktError: the optimizer did not converge in a scene.
    """
    demos = []
    for i, y in enumerate(scenes):
        sol = optimize(problem, theta, y, options=TIGHT)
        if not sol.converged:
            raise IkktError(
                f"{problem.name} scene {i}: the optimizer did not converge ({sol.reason})"
            )
        demos.append(Demonstration.from_solution(problem, sol, y, name=f"scene {i}"))
    return add_noise(demos, sigma, np.random.default_rng(seed))


def weight_profile(
    problem: MotionProblem, term: str, theta: Mapping[str, float]
) -> tuple[Array, Array]:
    """``(times, w_t)`` of a cost term for θ: ``w_t = Σ_j θ_j · s · b_j(t)`` (or ``θ · s``)."""
    t = problem.term(term)
    w = np.zeros(t.times.size)
    for name, per_step in t.param_columns():
        w += float(theta[name]) * per_step
    return t.times.astype(float), w


def plot_weight_profile(
    problem: MotionProblem,
    term: str,
    theta_true: Mapping[str, float] | None,
    theta_learned: Mapping[str, Mapping[str, float]],
    path: str | Path,
    std: Mapping[str, Mapping[str, float]] | None = None,
    title: str | None = None,
) -> Path:
    """Plot ``w(t)`` of ``term``: true and learned (each normalised Σθ = 1), ±1 std band.

    Args:
        problem: the problem.
        term: a cost term (with a time basis, or constant).
        theta_true: θ* by name (or ``None``).
        theta_learned: label → learned θ by name.
        path: PNG file to write.
        std: label → standard deviation of θ by name (e.g. a robust learner's ``.std``):
            drawn as ``w(t) ± Σ_j std_j·s·b_j(t)`` (a conservative band); with ``theta_true``
            a lower panel shows those labels' ``w(t) − w*(t)`` with the band (bands of a few
            tenths of a percent are invisible at the scale of ``w``).
        title: figure title.
    """
    from .plots import COLORS, new_figure, save_figure

    deviation = bool(std) and theta_true is not None
    fig = new_figure(6.0, 5.0 if deviation else 3.2)
    ax = fig.add_subplot(2 if deviation else 1, 1, 1)
    if theta_true is not None:
        t, w = weight_profile(problem, term, theta_true)
        ax.plot(t, w, "k--", lw=2, label="true")
    for i, (label, th) in enumerate(theta_learned.items()):
        t, w = weight_profile(problem, term, th)
        ax.plot(t, w, color=COLORS[i % len(COLORS)], label=label)
        if std is not None and label in std:
            _, band = weight_profile(problem, term, std[label])
            ax.fill_between(t, w - band, w + band, color=COLORS[i % len(COLORS)], alpha=0.25)
    ax.set_xlabel("time step t")
    ax.set_ylabel(f"w_t of {term!r}")
    ax.set_title(title or f"time-varying weight of {term!r}")
    ax.legend()
    if deviation and theta_true is not None and std is not None:
        _plot_deviation(fig.add_subplot(2, 1, 2), problem, term, theta_true, theta_learned, std)
    return save_figure(fig, path)


def _plot_deviation(
    ax: Axes,
    problem: MotionProblem,
    term: str,
    theta_true: Mapping[str, float],
    theta_learned: Mapping[str, Mapping[str, float]],
    std: Mapping[str, Mapping[str, float]],
) -> None:
    """``w(t) − w*(t)`` ± the std band of the labels in ``std`` (lower panel)."""
    from .plots import COLORS

    t, w_true = weight_profile(problem, term, theta_true)
    for i, (label, th) in enumerate(theta_learned.items()):
        if label not in std:
            continue
        _, w = weight_profile(problem, term, th)
        _, band = weight_profile(problem, term, std[label])
        c = COLORS[i % len(COLORS)]
        ax.plot(t, w - w_true, color=c, label=label)
        ax.fill_between(t, w - w_true - band, w - w_true + band, color=c, alpha=0.25)
    ax.axhline(0.0, color="k", ls="--", lw=1)
    ax.set_xlabel("time step t")
    ax.set_ylabel("learned − true w_t")
    ax.legend()


# ============================================================================ box slide
def keyed_box_slide(T: int = 50, robot: Robot | None = None) -> KeyedProblem:
    """Box sliding with its contact step as a key time (terms :data:`BOX_KEY` move with it)."""
    pb = box_slide.box_slide_problem(T, robot=robot)
    return KeyedProblem(pb, BOX_KEY, contact_time(pb))


def box_slide_demos(
    contacts: Sequence[int],
    T: int = 50,
    robot: Robot | None = None,
    sigma: float = 0.0,
    seed: int = 0,
) -> list[Demonstration]:
    """Optimal box-slide demonstrations for θ*, demonstration ``i`` touching at ``contacts[i]``
    (placements cycled from :func:`ikkt.experiments.box_slide.default_placements`)."""
    robot = robot or panda()
    places = box_slide.default_placements()
    demos = []
    for i, C in enumerate(contacts):
        pb = box_slide.box_slide_problem(T, C=int(C), robot=robot)
        d, _ = box_slide.generate_demos(pb, [places[i % len(places)]])
        demos.append(d[0].copy(name=f"{d[0].name} C={C}", metadata={**d[0].metadata, "C": int(C)}))
    return add_noise(demos, sigma, np.random.default_rng(seed))


# ============================================================================ drawer speeds
#: θ* of the drawer-speed case (before normalisation): every parameter positive
DRAWER_THETA = {
    "Transition": 0.1,
    "pos C": 0.1,
    "pos T": 0.1,
    "rot C": 0.05,
    "rot T": 0.05,
    "vel C": 0.05,
    "vel T": 0.05,
    "contact 1": 0.05,
    "contact 2": 0.05,
    "approach axis": 0.1,
    "approach front": 0.1,
    "approach above": 0.03,
    "approach side": 0.03,
    "vel A": 0.05,
    "rot A": 0.05,
}


def drawer_theta(problem: MotionProblem) -> dict[str, float]:
    """θ* of the drawer-speed case on ``problem``'s parameters (Σθ = 1)."""
    th = {k: DRAWER_THETA[k] for k in problem.parameters}
    s = sum(th.values())
    return {k: v / s for k, v in th.items()}


def timed_drawer_problem(T: int, tau: float = 0.1, robot: Robot | None = None) -> MotionProblem:
    """The drawer problem with ``T`` steps of ``τ`` s (contact at ``3T/5``, approach ``0.3T``)."""
    return drawer.drawer_problem(T=T, duration=T * tau, robot=robot)


def drawer_demos(
    T: int, drawers: Sequence[drawer.Drawer], robot: Robot, tau: float = 0.1
) -> list[Demonstration]:
    """Optimal drawer-closing motions for θ* at ``T`` steps of ``τ`` (one per drawer).

    Raises:
        IkktError: the optimizer did not converge for a drawer.
    """
    pb = timed_drawer_problem(T, tau, robot)
    theta = drawer_theta(pb)
    out = []
    for dr in drawers:
        y = drawer.drawer_env(dr)
        sol = drawer.solve_drawer(pb, theta, y, TIGHT)
        if not sol.converged:
            raise IkktError(f"drawer {dr.name!r} at T={T}: no convergence ({sol.reason})")
        out.append(Demonstration.from_solution(pb, sol, y, name=f"{dr.name} T={T}"))
    return out
