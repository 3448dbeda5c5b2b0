"""01 — Plan a Panda reaching motion around an obstacle (the forward problem).

A problem is built once: a horizon of T configurations after a resting prefix, cost terms with
named parameters θ, and equality/inequality constraints. Environment values (here the target
and the obstacle) are named and given per solve, so one problem serves many scenes.

Writes into the output folder: ``reach_paths.png`` (the hand's path from above and from the
side, with the obstacle and the target), ``reach_keyframes.png`` (the robot at key frames: its
meshes when the viewer extra and Chromium are installed, else a stick drawing) and, with the
viewer extra, ``reach.html`` (the motion in 3D, opens offline in a browser).

Run: ``python examples/01_reach_around_obstacle.py [OUTPUT_DIR] [--quick]`` (default folder
``./ikkt-example-01``; ``--quick``: T = 40, stick key frames, no viewer export)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import ikkt
from ikkt.features import FramePosition, JointAcceleration, JointLimits, SphereDistance

ap = argparse.ArgumentParser(description="Panda reaching around an obstacle")
ap.add_argument("out", nargs="?", default="ikkt-example-01", help="output folder")
ap.add_argument("--quick", action="store_true", help="T = 40, no viewer export")
args = ap.parse_args()
out = Path(args.out)

robot = ikkt.robots.panda()  # 7 joints, from example-robot-data
T = 40 if args.quick else 100
pb = ikkt.MotionProblem(robot, T=T, tau=2.0 / T, order=2)  # 2 s after a resting prefix

# transition cost Σ_t ‖ẍ_t‖², weighted by the parameter "transition"
pb.add_cost(JointAcceleration(robot), "all", param="transition")
# reach the environment value "target" with the tool centre point at the final time
pb.add_eq(FramePosition(robot, "panda_hand_tcp", target="target"), "final", name="reach")
# keep a 6 cm sphere around the hand out of an 8 cm sphere around "obstacle", at every step
pb.add_ineq(
    SphereDistance(robot, ("panda_hand", 0.06), center="obstacle", radius_b=0.08),
    "all",
    name="obstacle",
)
pb.add_ineq(JointLimits(robot), "all")

scene = {"target": [0.45, 0.35, 0.25], "obstacle": [0.42, 0.17, 0.38]}
sol = ikkt.optimize(pb, theta={"transition": 1.0}, y=scene)

print(sol.summary())  # converged?, cost, violation, KKT residual, iterations
print("final hand position:", robot.frame_pose(sol.x[-1], "panda_hand_tcp")[0])
print("obstacle rows active:", int(sol.active["obstacle"].sum()))
print("largest obstacle multiplier:", float(sol.multipliers["obstacle"].max()))
assert sol.converged, sol.reason

# ---- pictures: the path in 2D (matplotlib), the robot at key frames, the 3D viewer
from ikkt.experiments import keyframes, plots  # noqa: E402  (applications of the library)

shapes = [
    {"kind": "sphere", "center": scene["obstacle"], "radius": 0.08, "color": "0.5", "alpha": 0.5},
    {"kind": "sphere", "center": scene["target"], "radius": 0.015, "color": "tab:green"},
]
legend = [
    plots.LegendEntry("obstacle (8 cm sphere)", "0.5", "patch", {"alpha": 0.5}),
    plots.LegendEntry("target", "tab:green", "patch"),
]
item = [plots.PathItem("tool centre point", motion=sol.x, scene=shapes)]
print("wrote", plots.plot_path_panels(
    robot, "panda_hand_tcp",
    [plots.PathPanel("from above", item, (0, 1)), plots.PathPanel("from the side", item, (0, 2))],
    out / "reach_paths.png", motion_label="planned path", legend_extra=legend,
    title="Panda reaching around an obstacle: the tool's path in two projections "
    "(in 3D it passes beside the sphere)",
))  # fmt: skip

chain = ("panda_link0", "panda_link1", "panda_link3", "panda_link4", "panda_link5",
         "panda_link7", "panda_hand", "panda_hand_tcp")  # fmt: skip
png, how = keyframes.plot_keyframes(
    robot, sol.x, out / "reach_keyframes.png", tau=pb.tau, steps=[0, T // 3, 2 * T // 3, T],
    y={}, mesh_shapes=shapes, prefix=pb.prefix, chain=chain, scene=shapes, view=(-60.0, 20.0),
    mode="stick" if args.quick else "auto", legend_extra=legend,
    title="Panda reaching around an obstacle, at key frames",
)  # fmt: skip
print(f"wrote {png} ({how})")

from ikkt import viewer  # noqa: E402

if viewer.available() and not args.quick:
    view = viewer.Scene(robot, view=(-60.0, 20.0), title="Panda reaching around an obstacle")
    view.add_motion(sol.x, prefix=pb.prefix, tau=pb.tau, label="reach")
    view.add_shapes(viewer.scene_for(scene, "reach")[0])  # the obstacle and the target
    print("wrote", view.export_html(out / "reach.html"), "(open it in a browser)")
