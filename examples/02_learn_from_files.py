"""02 — Learn cost weights from demonstration files (inverse KKT).

Demonstrations are motions with the environment they were made in. Here the optimizer itself
makes them from a known θ* (so we can check the answer); real ones come from recordings. They
are saved as ``.npz`` files, loaded back, and ``ikkt.learn`` recovers θ*/Σθ* from them. The
learned model is saved as JSON and used to plan a scene that was never demonstrated.

Run: ``python examples/02_learn_from_files.py [OUTPUT_DIR]`` (default: ``./ikkt-example-02``)
"""

from __future__ import annotations

import sys
from pathlib import Path

import ikkt
from ikkt.features import FramePosition, JointAcceleration, JointLimits, JointVelocity

out = Path(sys.argv[1] if len(sys.argv) > 1 else "ikkt-example-02")
robot = ikkt.robots.panda()
pb = ikkt.MotionProblem(robot, T=60, tau=0.03, order=2, name="reach")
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
