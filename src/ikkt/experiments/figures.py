"""The figures of every experiment, made from its JSON result alone (``ikkt plot FILE``).

Each experiment's result carries ``figure_data`` (the trajectories the figures show, written
by its ``reproduce()``): the training demonstrations with the motions re-planned with θ̂, the
held-out demonstrations with every method's motions, key-frame motions. :func:`plot_result`
draws from that and from the result's tables, so ``ikkt reproduce ... --plots DIR`` and
``ikkt plot result.json --out DIR`` give the same pictures; the scene shapes are rebuilt from
the scene parameters in the result (cheap), nothing is solved again.

=============  =================================================================================
experiment     figures
=============  =================================================================================
box-slide      ``box_slide_weights`` (θ* against θ̂), ``box_slide_paths`` (training and
               held-out placements from above), ``box_slide_heldout`` (every method on the
               held-out placements), ``box_slide_robot`` (key frames)
drawer         ``drawer_weights``, ``drawer_paths`` (top and side views, training and held-out
               drawers), ``drawer_heldout``, ``drawer_robot_<drawer>`` (key frames, 4)
mismatch       ``mismatch_heldout`` (at the main α), ``mismatch_degradation`` (per α)
reach          ``reach_paths`` (the hand's path from above and from the side), ``reach_robot``
               (key frames); the JSON of ``ikkt reach --json PATH``
evaluate       ``evaluate_tool``, ``evaluate_joints`` (every method's plan of each held-out
               scene against its demonstration), ``evaluate_errors`` (the table's distances
               per method); the file of ``ikkt evaluate ... --plans PATH``
               (:mod:`ikkt.experiments.evaluation_figures`)
=============  =================================================================================
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ikkt import progress
from ikkt.errors import InvalidInputError

from . import evaluation_figures, plots
from .keyframes import plot_keyframes, resolve_mode
from .plots import LegendEntry, PathItem, PathPanel

Result = Mapping[str, Any]
#: what a figure job is: ``(name, make)`` with ``make() -> path``
Job = tuple[str, Callable[[], Path]]


def plot_result(
    result: Result,
    folder: str | Path,
    *,
    robot_figures: str = "auto",
    only: Sequence[str] | None = None,
) -> dict[str, str]:
    """Write the figures of an experiment ``result`` (a ``reproduce()`` result or its JSON).

    Args:
        result: the result, with ``experiment`` and ``figure_data`` (or an ``ikkt evaluate``
            plans file: ``"format": "ikkt-evaluation"``).
        folder: where the PNG files go (created).
        robot_figures: key frames from the robot's meshes (``mesh``), as stick drawings
            (``stick``), or meshes when the viewer and Chromium are there (``auto``).
        only: draw only these figures (names as in the module docstring without the
            experiment prefix: ``weights``, ``paths``, ``heldout``, ``robot``...; a name that
            ends in ``*`` is a prefix: ``robot*`` for the drawer's four).

    Returns:
        ``{figure: path}``.

    Raises:
        InvalidInputError: not an experiment result or an ``ikkt evaluate`` plans file, or one
            without figure data (the message says how to make one).
    """
    out = Path(folder)
    if isinstance(result, Mapping) and result.get("format") == evaluation_figures.FORMAT:
        kind, jobs = "evaluate", evaluation_figures.evaluation_jobs(result, out)
    else:
        kind, jobs = _experiment_jobs(result, out, robot_figures)
    if only is not None:
        jobs = _select(jobs, only, kind)
    files: dict[str, str] = {}
    for name, make in progress.track(jobs, "figures", unit="figure"):
        files[name] = str(make())
    return files


def _experiment_jobs(result: Result, out: Path, robot_figures: str) -> tuple[str, list[Job]]:
    """The experiment's name and its figure jobs; a clear error for any other JSON."""
    kind = result.get("experiment") if isinstance(result, Mapping) else None
    makers = {"box-slide": _box_slide, "drawer": _drawer, "mismatch": _mismatch, "reach": _reach}
    if kind is None and isinstance(result, Mapping) and {"heldout", "aggregate"} <= set(result):
        raise InvalidInputError(
            "this is the report of `ikkt evaluate --json`, which holds no plans; run `ikkt "
            "evaluate TASK DEMO... --plans PATH` and plot PATH (its scenes' plans and errors)"
        )
    if kind not in makers:
        raise InvalidInputError(
            f"not an experiment result (its 'experiment' is {kind!r}); give the JSON written by "
            "`ikkt reproduce box-slide|drawer|mismatch --json PATH`, `ikkt reach --json PATH` "
            "or `ikkt evaluate ... --plans PATH`"
        )
    if "figure_data" not in result:
        raise InvalidInputError(
            f"this {kind} result has no 'figure_data' (written by an older ikkt); run "
            f"`{_command(kind)} --json PATH` again and plot that file"
        )
    return str(kind), makers[kind](result, out, resolve_mode(robot_figures))


def _command(kind: str) -> str:
    return "ikkt reach" if kind == "reach" else f"ikkt reproduce {kind}"


def _select(jobs: list[Job], only: Sequence[str], kind: str) -> list[Job]:
    names = [n for n, _ in jobs]

    def wanted(name: str) -> bool:
        return any(name == w or (w.endswith("*") and name.startswith(w[:-1])) for w in only)

    unknown = [w for w in only if not any(n == w or (w.endswith("*") and n.startswith(w[:-1]))
                                          for n in names)]  # fmt: skip
    if unknown:
        raise InvalidInputError(
            f"no {kind} figure named {', '.join(map(repr, unknown))}; its figures: "
            f"{', '.join(names)}"
        )
    return [j for j in jobs if wanted(j[0])]


def _robot(result: Result) -> Any:
    from ikkt import robots

    make = {"panda": robots.panda, "pr2_right_arm": robots.pr2_right_arm}.get(result["robot"])
    if make is None:
        raise InvalidInputError(f"unknown robot {result['robot']!r} in the result")
    return make()


def _arr(v: Any) -> np.ndarray:
    return np.asarray(v, dtype=float)


def _prefix(fd: Mapping[str, Any]) -> np.ndarray | None:
    return None if fd.get("x0") is None else _arr(fd["x0"])[None]


# ============================================================================ weights
def _weights(
    result: Result, path: Path, title: str, truth: Sequence[float | None] | None,
    learned: Mapping[str, Sequence[float | None]], identifiable: Sequence[bool],
    log_y: bool = False,
) -> Path:  # fmt: skip
    """The weights figure with the robust learner's θ ± std when the result has them."""
    names = list(result["features"])
    series = dict(learned)
    std: dict[str, Sequence[float | None]] = {}
    # the robust learner trained on noisy demonstrations where the result has them
    noisy = result.get("noisy") or {}
    src = noisy if (noisy.get("heldout_fits") or {}).get("robust") else result
    label = "robust learner"
    if src is noisy:
        label = f"σ = {noisy['noise_sigma']:g} rad, robust learner"
    robust = (src.get("heldout_fits") or {}).get("robust") or {}
    if robust and not robust.get("stand_in") and "robust" in (src.get("heldout_thetas") or {}):
        th = src["heldout_thetas"]["robust"]
        keep = [k for k, ok in zip(names, identifiable, strict=True) if ok]
        total = sum(float(th.get(k, 0.0)) for k in keep) or 1.0
        series[label] = [float(th[k]) / total if k in keep else None for k in names]
        sd = robust.get("theta_std") or {}
        if sd:
            std[label] = [None if sd.get(k) is None else float(sd[k]) / total for k in names]
    ylabel = "weight θ (Σθ = 1 over the identifiable features)"
    return plots.plot_weights(
        names, truth, series, path, title=title, std=std or None, ylabel=ylabel, log_y=log_y
    )


# ============================================================================ box slide
def _box_slide(result: Result, out: Path, mode: str) -> list[Job]:
    from . import box_slide as bs

    fd = result["figure_data"]
    robot = _robot(result)
    series = {"noise-free": result["theta_learned"]}
    noisy = result.get("noisy")
    if noisy:
        sig = noisy["noise_sigma"]
        series[f"σ = {sig:g} rad, inverse KKT"] = noisy["theta_kkt"]
        series[f"σ = {sig:g} rad, refined"] = noisy["theta_learned"]

    def place(p: Mapping[str, Any]) -> Any:
        return bs.Placement(tuple(p["box"]), tuple(p["target"]), p["name"])

    scenes = {p["name"]: place(p) for p in (*result["placements"], *result["heldout_placements"])}
    learned = fd["heldout_motions"].get("learned", {})
    sigma = float(fd.get("demo_noise_sigma") or 0.0)
    demo_label = "demonstration" + (f" (with σ = {sigma:g} rad noise)" if sigma else "")
    panels = [
        PathPanel("training placements",
                  [PathItem(it["name"], it["demo"], it["motion"], bs.box_scene(scenes[it["name"]]))
                   for it in fd["train"]]),
        PathPanel("held-out placements",
                  [PathItem(it["name"], it["demo"], learned.get(it["name"]),
                            bs.box_scene(scenes[it["name"]])) for it in fd["heldout"]]),
    ]  # fmt: skip
    box_legend = [
        LegendEntry("box at rest", "0.5", "patch", {"alpha": 0.5}),
        LegendEntry("target square", "tab:green", style={"lw": 1.4}),
    ]
    T = result["T"]

    def robot_figure() -> Path:
        kf = fd["keyframes"][0]
        pl = scenes[kf["name"]]
        steps = list(kf["steps"])
        x = _arr(kf["x"])
        problem = bs.box_slide_problem(T=T)
        box = bs.box_trajectory(problem, x, {k: _arr(v) for k, v in kf["y"].items()})
        return plot_keyframes(
            robot, x, out / "box_slide_robot.png", tau=fd["tau"], steps=steps, y=kf["y"],
            prefix=_prefix(fd), chain=bs.PANDA_CHAIN, scene=bs.box_scene(pl, box, steps),
            title=f"Box sliding ({kf['name']}), the θ* demonstration at key frames",
            mode=mode, view=(45.0, 30.0),
            legend_extra=[LegendEntry("box (pushed from the contact on)", "0.45", "patch"),
                          box_legend[1], LegendEntry("table top", (0.8, 0.76, 0.7), "patch")],
        )[0]  # fmt: skip

    tau = fd["tau"]
    return [
        ("weights", lambda: _weights(
            result, out / "box_slide_weights.png",
            "Box sliding: true weights θ* and learned θ̂ (8 feature weights)",
            result["theta_true"], series, result["identifiable"])),
        ("paths", lambda: plots.plot_path_panels(
            robot, fd["frame"], panels, out / "box_slide_paths.png",
            title="Box sliding: fingertip paths seen from above",
            demo_label=demo_label, motion_label="re-planned with θ̂ (noise-free training)",
            legend_extra=box_legend)),
        ("heldout", lambda: plots.plot_heldout_paths(
            robot, fd["frame"], {it["name"]: it["demo"] for it in fd["heldout"]},
            fd["heldout_motions"], out / "box_slide_heldout.png", tau,
            title="Box sliding, held-out placements (noise-free training): every method "
            "against the θ* motion", demo_label="held-out demonstration (θ* motion)")),
        ("robot", robot_figure),
    ]  # fmt: skip


# ============================================================================ drawer
def _drawer(result: Result, out: Path, mode: str) -> list[Job]:
    from . import drawer as dw

    fd = result["figure_data"]
    robot = _robot(result)
    names = list(result["features"])
    agg = result["heldout_aggregate"]
    n_h = agg["learned"]["scenes"]
    series = {
        f"learned, ridge (held-out success {agg['learned']['success_count']}/{n_h})":
            [result["theta_learned"][k] for k in names],
        f"plain simplex QP (held-out success {agg['plain']['success_count']}/{n_h})":
            [result["theta_simplex"].get(k, 0.0) for k in names],
    }  # fmt: skip
    drawers = dw.default_drawers()
    shelf = dw.shelf_scene(drawers, with_robot=False)
    items = [PathItem(f"{it['name']} ({which})", it["demo"], it["motion"], shelf)
             for which, key in (("training", "train"), ("held-out", "heldout"))
             for it in fd[key]]  # fmt: skip
    panels = [  # the approach and the push (the shelf's body behind x = 0.8 m left out)
        PathPanel("top view", items, (0, 1), ((0.45, 0.85), (-0.65, -0.0))),
        PathPanel("side view", items, (0, 2), ((0.45, 0.85), (0.58, 0.98))),
    ]
    legend = [
        LegendEntry("drawer front", "saddlebrown", "patch", {"alpha": 0.6}),
        LegendEntry("open drawer", "peru", "patch", {"alpha": 0.35}),
        LegendEntry("drawer axis", "k", style={"ls": ":"}),
    ]
    jobs: list[Job] = [
        ("weights", lambda: _weights(
            result, out / "drawer_weights.png",
            "Drawer closing: θ̂ learned from 2 teacher demonstrations (log scale)",
            None, series, [True] * len(names), log_y=True)),
        ("paths", lambda: plots.plot_path_panels(
            robot, fd["frame"], panels, out / "drawer_paths.png",
            title="Drawer closing: tool paths, training and held-out drawers",
            demo_label="teacher demonstration", motion_label="re-planned with the learned θ̂",
            legend_extra=[LegendEntry("shelf", "burlywood", "patch", {"alpha": 0.3}), *legend])),
        ("heldout", lambda: plots.plot_heldout_paths(
            robot, fd["frame"], {it["name"]: it["demo"] for it in fd["heldout"]},
            fd["heldout_motions"], out / "drawer_heldout.png", fd["tau"],
            title="Drawer closing, held-out drawers: every method against the teacher",
            demo_label="teacher's demonstration")),
    ]  # fmt: skip
    for kf in fd["keyframes"]:
        jobs.append((f"robot_{kf['name'].replace(' ', '_')}",
                     _drawer_keyframes(robot, kf, fd, out, mode, drawers, legend)))  # fmt: skip
    return jobs


def _drawer_keyframes(
    robot: Any, kf: Mapping[str, Any], fd: Mapping[str, Any], out: Path, mode: str,
    drawers: Sequence[Any], legend: Sequence[LegendEntry],
) -> Callable[[], Path]:  # fmt: skip
    from . import drawer as dw

    def make() -> Path:
        x = _arr(kf["x"])
        dr = next(d for d in drawers if d.name == kf["name"])
        a = np.asarray(dr.axis, dtype=float)
        C = min(kf["steps"][2], x.shape[0])
        tip = robot.frame_kinematics(x, [fd["frame"]]).position[:, 0]
        pushed = max(float((tip[C - 1 :] - dr.front).max(axis=0) @ a), 0.0)
        fronts = {d.name: d.front for d in drawers}
        fronts[dr.name] = dr.front + min(pushed, dr.opening) * a
        key = kf["name"].replace(" ", "_")
        return plot_keyframes(
            robot, x, out / f"drawer_robot_{key}.png", tau=fd["tau"], steps=list(kf["steps"]),
            y=kf["y"], prefix=_prefix(fd), chain=dw.PR2_CHAIN,
            scene=dw.shelf_scene(drawers, fronts),
            title=f"Drawer '{kf['name']}' closed with the learned θ̂, at key frames",
            mode=mode, view=(-60.0, 25.0), legend_extra=legend,
        )[0]  # fmt: skip

    return make


# ============================================================================ mismatch
def _mismatch(result: Result, out: Path, mode: str) -> list[Job]:
    fd = result["figure_data"]
    robot = _robot(result)
    alphas = [float(a) for a in result["alphas"]]
    keys = [str(a) for a in result["alphas"]]
    deg = result["degradation"]

    stand_in = bool((result.get("heldout_aggregate") or {}).get("robust", {}).get("stand_in"))

    def per(table: Mapping[str, Mapping[str, Any]], scale: float) -> dict[str, list[Any]]:
        return {m: [None if v.get(k) is None else scale * float(v[k]) for k in keys]
                for m, v in table.items() if not (m == "robust" and stand_in)}  # fmt: skip

    panels = [
        ("mean held-out distance, tool position [mm]", per(deg["rms_task_mean"], 1e3)),
        ("mean held-out distance, joints [rad]", per(deg["rms_joint_mean"], 1.0)),
    ]
    return [
        ("heldout", lambda: plots.plot_heldout_paths(
            robot, fd["frame"], {it["name"]: it["demo"] for it in fd["heldout"]},
            fd["heldout_motions"], out / "mismatch_heldout.png", fd["tau"],
            title=f"Mismatched demonstrations (hidden posture term α = {result['main_alpha']:g}, "
            f"noise σ = {result['noise_sigma']:g} rad): held-out placements",
            demo_label="demonstrator's motion (noise-free)")),
        ("degradation", lambda: plots.plot_sweep(
            alphas, panels, out / "mismatch_degradation.png",
            xlabel="strength α of the hidden posture term", log_y=True, floor=(1e-3, 1e-6),
            title="Mismatched demonstrations: held-out distance per method as the hidden term "
            "grows (random θ: median draw; gaps: the learner failed)")),
    ]  # fmt: skip


# ============================================================================ reach
def _reach(result: Result, out: Path, mode: str) -> list[Job]:
    from .box_slide import PANDA_CHAIN

    fd = result["figure_data"]
    robot = _robot(result)
    x, y, radius = _arr(fd["x"]), fd["y"], float(fd["obstacle_radius"])
    shapes = [
        {"kind": "sphere", "center": y["obstacle"], "radius": radius, "color": "0.5",
         "alpha": 0.5},
        {"kind": "sphere", "center": y["target"], "radius": 0.015, "color": "tab:green"},
    ]  # fmt: skip
    legend = [
        LegendEntry(f"obstacle ({100 * radius:g} cm sphere)", "0.5", "patch", {"alpha": 0.5}),
        LegendEntry("target", "tab:green", "patch"),
    ]
    item = [PathItem("tool centre point", motion=x, scene=shapes)]
    T = int(result["T"])
    return [
        ("paths", lambda: plots.plot_path_panels(
            robot, fd["frame"],
            [PathPanel("from above", item, (0, 1)), PathPanel("from the side", item, (0, 2))],
            out / "reach_paths.png", motion_label="planned path", legend_extra=legend,
            title=f"Panda reaching around an obstacle (T = {T}): the tool's path in two "
            "projections")),
        ("robot", lambda: plot_keyframes(
            robot, x, out / "reach_robot.png", tau=fd["tau"], steps=[0, T // 3, 2 * T // 3, T],
            y={}, mesh_shapes=shapes, prefix=_arr(fd["prefix"]), chain=PANDA_CHAIN,
            scene=shapes, view=(-60.0, 20.0), mode=mode, legend_extra=legend,
            title="Panda reaching around an obstacle, at key frames")[0]),
    ]  # fmt: skip
