"""01 — Plan a Panda reaching motion around an obstacle (the forward problem).

A problem is built once: a horizon of T configurations after a resting prefix, cost terms with
named parameters θ, and equality/inequality constraints. Environment values (here the target
and the obstacle) are named and given per solve, so one problem serves many scenes.

Run: ``python examples/01_reach_around_obstacle.py``
"""

from __future__ import annotations

import ikkt
from ikkt.features import FramePosition, JointAcceleration, JointLimits, SphereDistance

robot = ikkt.robots.panda()  # 7 joints, from example-robot-data
pb = ikkt.MotionProblem(robot, T=100, tau=0.02, order=2)  # x_1..x_T after a resting prefix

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
