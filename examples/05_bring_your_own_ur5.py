"""05 — Bring your own robot: a UR5 from its URDF, a task file, noisy recordings, a new scene.

The same workflow as docs/tutorial.md (which uses only the ``ikkt`` command), in Python: a
robot ikkt does not bundle (the UR5 of example-robot-data, read from its URDF), a wiping task
written as a TOML task file (reach the start of a stroke on the table, stay on the table along
the stroke's line with the tool pointing down, end at its end), demonstrations made by a
"demonstrator" θ with encoder-like noise (σ = 1e-4 rad), inverse KKT refined by trajectory
matching, and the learned θ̂ planning a stroke nobody demonstrated.

Writes into the output folder: ``wipe.toml`` (the task), ``ur5_weights.png`` (the
demonstrator's θ, inverse KKT and refined θ̂), ``ur5_paths.png`` (the strokes from above:
demonstrations, θ̂'s re-plans and the new stroke), ``ur5_keyframes.png`` (the new stroke at key
frames: the UR5's meshes when the viewer extra and Chromium are installed, else a stick
drawing) and, with the viewer extra, ``ur5_new_stroke.html`` (3D, opens offline).

Run: ``python examples/05_bring_your_own_ur5.py [OUTPUT_DIR] [--quick]`` (default folder
``./ikkt-example-05``; ``--quick``: 10 Hz, 2 demonstrations, 3 refinement iterations, stick key
frames, no viewer export)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import ikkt
from ikkt.task import load_task

ap = argparse.ArgumentParser(description="a UR5 from its URDF: task file, learning, new scene")
ap.add_argument("out", nargs="?", default="ikkt-example-05", help="output folder")
ap.add_argument("--quick", action="store_true", help="10 Hz, 2 demonstrations")
args = ap.parse_args()
out = Path(args.out)
out.mkdir(parents=True, exist_ok=True)

# 1. the robot: any URDF (here the UR5 that example-robot-data ships) and a task file for it
urdf = ikkt.robots.robots_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
TASK = f"""
name = "wipe"
scaling = "auto"   # every cost normalised by a typical magnitude: unit weights are sensible

[robot]
urdf = "{urdf}"
name = "ur5"
home = [0.0, -1.7, 1.7, -1.57, -1.57, 0.0]

[horizon]
duration = 3.0
rate = {10 if args.quick else 20}
order = 2

[env.start]
default = [0.45, 0.15, 0.05]
[env.end]
default = [0.45, -0.25, 0.05]
[env.direction]
default = [0.0, -1.0, 0.0]
[env.table_z]
default = 0.05

[[terms]]
name = "transition"
feature = "JointAcceleration"
[[terms]]
name = "start"
feature = "FramePosition"
args = {{ frame = "tool0", target = "start" }}
times = {{ phase = 0.4 }}
[[terms]]
name = "contact"
feature = "PlaneDistance"
kind = "eq"
args = {{ frame = "tool0", normal = [0, 0, 1], offset = "table_z" }}
times = {{ phase = [0.4, 1.0] }}
[[terms]]
name = "path"
feature = "AxisCoordinates"
args = {{ frame = "tool0", origin = "start", axis = "direction", components = ["side"] }}
times = {{ phase = [0.4, 1.0] }}
[[terms]]
name = "upright"
feature = "FrameVectorAlignment"
args = {{ frame = "tool0", axis = [0, 0, 1], target = [0, 0, -1] }}
times = {{ phase = [0.4, 1.0] }}
[[terms]]
name = "end"
feature = "FramePosition"
args = {{ frame = "tool0", target = "end" }}
times = "final"
[[terms]]
feature = "JointLimits"
kind = "ineq"
"""
(out / "wipe.toml").write_text(TASK, encoding="utf-8")
task = load_task(out / "wipe.toml")
pb = task.problem()
print(f"task {task.name!r}: {task.robot.name}, {task.robot.n} joints, T = {pb.T}, "
      f"θ = {list(pb.parameters)}")  # fmt: skip


def stroke(start: list[float], end: list[float], z: float) -> dict[str, np.ndarray]:
    """The environment values of one stroke on a table at height ``z``."""
    s, e = np.array([*start, z]), np.array([*end, z])
    return {"start": s, "end": e, "direction": (e - s) / np.linalg.norm(e - s),
            "table_z": np.array([z])}  # fmt: skip


# 2. demonstrations: a demonstrator's θ, with encoder noise (stand-ins for recordings)
scenes = {
    "wipe_1": stroke([0.45, 0.15], [0.45, -0.25], 0.05),
    "wipe_2": stroke([0.50, 0.20], [0.40, -0.15], 0.05),
    "wipe_3": stroke([0.40, 0.10], [0.55, -0.20], 0.08),
    "wipe_4": stroke([0.35, 0.25], [0.50, 0.05], 0.03),
}
if args.quick:
    scenes = dict(list(scenes.items())[:2])
theta_demo = {"transition": 1.0, "start": 2.0, "path": 1.0, "upright": 0.5, "end": 2.0}
clean = [
    ikkt.Demonstration.from_solution(pb, ikkt.optimize(pb, theta_demo, y), y, name=name)
    for name, y in scenes.items()
]
demos = ikkt.add_noise(clean, 1e-4, np.random.default_rng(0))

# 3. learn: inverse KKT, then trajectory matching (the noise defeats inverse KKT alone)
kkt = ikkt.learn(pb, demos, task.learn_options(constraint_violations="report", active_tol=1e-3))
free = [k for k in pb.parameters if kkt.identifiable[k]]
start = {k: 0.5 * kkt.theta[k] + 0.5 / len(free) for k in pb.parameters}
refined = ikkt.refine_theta(
    pb, demos, start, free=free, options=ikkt.RefineOptions(max_iterations=3 if args.quick else 30)
)
total = sum(theta_demo.values())
for k in pb.parameters:
    print(f"  {k:<10} demonstrator {theta_demo[k] / total:.4f}  inverse KKT {kkt.theta[k]:.4f}  "
          f"refined {refined.theta[k]:.4f}")  # fmt: skip
print(f"refinement: RMS {refined.rms_start:.2e} -> {refined.rms:.2e} rad "
      f"({refined.iterations} iterations)")  # fmt: skip

# 4. a stroke nobody demonstrated, planned with the learned θ̂
y_new = stroke([0.55, 0.10], [0.40, -0.20], 0.06)
new = ikkt.optimize(pb, refined.theta, y_new)
tip = task.robot.frame_pose(new.x[-1], "tool0")[0]
print(f"new stroke: {new.summary().splitlines()[0]}; ends "
      f"{1e3 * np.linalg.norm(tip - y_new['end']):.2f} mm from its end")  # fmt: skip
assert new.converged, new.reason

# ---- pictures
from ikkt.experiments import keyframes, plots  # noqa: E402

names = list(pb.parameters)
print("wrote", plots.plot_weights(
    names, [theta_demo[k] / total for k in names],
    {"inverse KKT": [kkt.theta[k] for k in names], "refined": [refined.theta[k] for k in names]},
    out / "ur5_weights.png", title="UR5 wiping: the demonstrator's θ and the learned θ̂",
))  # fmt: skip


def stroke_shapes(y: dict[str, np.ndarray]) -> list[dict[str, object]]:
    return [{"kind": "line", "points": np.array([y["start"], y["end"]]), "color": "0.7",
             "width": 5.0}]  # fmt: skip


items = [plots.PathItem(d.name, demo=d.x, motion=ikkt.optimize(pb, refined.theta, d.y).x,
                        scene=stroke_shapes(scenes[d.name])) for d in demos]  # fmt: skip
items.append(plots.PathItem("new stroke (not demonstrated)", motion=new.x,
                            scene=stroke_shapes(y_new)))  # fmt: skip
print("wrote", plots.plot_path_panels(
    task.robot, "tool0", [plots.PathPanel("from above", items)], out / "ur5_paths.png",
    title="UR5 wiping: tool paths", demo_label="demonstration (σ = 1e-4 rad noise)",
    motion_label="planned with the learned θ̂",
    legend_extra=[plots.LegendEntry("stroke on the table", "0.7", style={"lw": 5})],
))  # fmt: skip
table = {"kind": "table", "z": float(y_new["table_z"][0]), "extent": ((0.1, 0.8), (-0.4, 0.4))}
C = int(pb.term("start").times[0])
png, how = keyframes.plot_keyframes(
    task.robot, new.x, out / "ur5_keyframes.png", tau=pb.tau, steps=[0, C // 2, C, pb.T],
    y={}, prefix=pb.prefix, scene=[table, *stroke_shapes(y_new)],
    mesh_shapes=[table, {"kind": "line", "points": [y_new["start"], y_new["end"]],
                         "color": "tab:green"}],
    chain=("base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
           "wrist_2_link", "wrist_3_link", "tool0"),
    mode="stick" if args.quick else "auto", view=(-50.0, 30.0),
    title="UR5 wiping a new stroke with the learned θ̂",
    legend_extra=[plots.LegendEntry("the new stroke", "tab:green")],
)  # fmt: skip
print(f"wrote {png} ({how})")

from ikkt import viewer  # noqa: E402

if viewer.available() and not args.quick:
    scene = viewer.Scene(task.robot, tool_frame="tool0", view=(-50.0, 30.0), title="UR5 wiping")
    scene.add_motion(new.x, prefix=pb.prefix, tau=pb.tau, label="new stroke (θ̂)")
    scene.add_shapes([table, {"kind": "line", "points": [y_new["start"], y_new["end"]]}])
    print("wrote", scene.export_html(out / "ur5_new_stroke.html"), "(open it in a browser)")
