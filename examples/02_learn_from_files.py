"""02 — Learn cost weights from demonstration files (inverse KKT).

Demonstrations are motions with the environment they were made in. Here the optimizer itself
makes them from a known θ* (so we can check the answer); real ones come from recordings. They
are saved as ``.npz`` files, loaded back, and ``ikkt.learn`` recovers θ*/Σθ* from them. The
learned model is saved as JSON and used to plan a scene that was never demonstrated.

Writes into the output folder the demonstrations (``demo0.npz`` ...), the model
(``reach-model.json``), ``weights.png`` (true against learned θ) and ``paths.png`` (the
demonstrated tool paths and the model's plan of the new scene, from above and from the side).

Run: ``python examples/02_learn_from_files.py [OUTPUT_DIR] [--quick]`` (default folder
``./ikkt-example-02``; ``--quick``: T = 30)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import ikkt
from ikkt.features import FramePosition, JointAcceleration, JointLimits, JointVelocity

ap = argparse.ArgumentParser(description="learn cost weights from demonstration files")
ap.add_argument("out", nargs="?", default="ikkt-example-02", help="output folder")
ap.add_argument("--quick", action="store_true", help="T = 30")
args = ap.parse_args()
out = Path(args.out)
robot = ikkt.robots.panda()
T = 30 if args.quick else 60
pb = ikkt.MotionProblem(robot, T=T, tau=1.8 / T, order=2, name="reach")
pb.add_cost(JointAcceleration(robot), "all", param="transition")
pb.add_cost(JointVelocity(robot), "all", param="velocity")  # a second cost to weigh
pb.add_eq(FramePosition(robot, "panda_hand_tcp", target="target"), "final", name="reach")
pb.add_ineq(JointLimits(robot), "all")

# 1. demonstrations (stand-ins for recordings), written to files
theta_star = {"transition": 1.0, "velocity": 30.0}
targets = [[0.45, 0.35, 0.25], [0.5, 0.2, 0.3], [0.4, 0.3, 0.35]]
paths = []
for i, target in enumerate(targets):
    y = {"target": target}
    sol = ikkt.optimize(pb, theta_star, y=y)
    demo = ikkt.Demonstration.from_solution(pb, sol, y, name=f"demo{i}")
    paths.append(demo.save(out / f"demo{i}.npz"))

# 2. learn θ from the files: a QP on θ ≥ 0, Σθ = 1
result = ikkt.learn(pb, ikkt.load_demonstrations(paths, pb))
print(result.summary())  # θ by name, KKT residual per demonstration, identifiability
print("θ* / Σθ*:", {k: v / sum(theta_star.values()) for k, v in theta_star.items()})
model_path = result.model("reach").save(out / "reach-model.json")

# 3. the model alone plans a new scene
model = ikkt.LearnedModel.load(model_path)
new = ikkt.optimize(pb, model.theta_for(pb), y={"target": [0.35, -0.2, 0.4]})
print("new scene:", new.summary().splitlines()[0])
assert abs(result.theta["velocity"] - 30 / 31) < 1e-4
assert new.converged

# 4. pictures
from ikkt.experiments import plots  # noqa: E402  (an application of the library)

names = list(pb.parameters)
total = sum(theta_star.values())
print("wrote", plots.plot_weights(
    names, [theta_star[k] / total for k in names], {"learned": [result.theta[k] for k in names]},
    out / "weights.png", title="Learned θ̂ against θ*/Σθ* (3 demonstrations)",
))  # fmt: skip
targets_shown = [*targets, [0.35, -0.2, 0.4]]
dots = [
    {"kind": "sphere", "center": t, "radius": 0.012, "color": "tab:green"} for t in targets_shown
]
items = [
    plots.PathItem(f"demo{i}", demo=ikkt.Demonstration.load(p).x, scene=dots)
    for i, p in enumerate(paths)
]
items.append(plots.PathItem("new scene (model's plan)", motion=new.x))
print("wrote", plots.plot_path_panels(
    robot, "panda_hand_tcp",
    [plots.PathPanel("from above", items, (0, 1)), plots.PathPanel("from the side", items, (0, 2))],
    out / "paths.png", title="Demonstrated tool paths and the learned model's plan of a new target",
    demo_label="demonstration (from a file)", motion_label="planned with the learned θ̂",
    legend_extra=[plots.LegendEntry("targets", "tab:green", "patch")],
))  # fmt: skip
