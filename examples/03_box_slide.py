"""03 — The paper's box-sliding experiment (§5.1), step by step.

A Panda pushes a box on a table to a target: the hand touches the box's back face at the
contact step C (an equality), then pushes it to the target by T. Demonstrations are optimal
motions for a ground-truth θ* in several box/target placements; inverse KKT re-estimates θ*.
``ikkt reproduce box-slide`` runs the full version with noise and held-out placements.

Run: ``python examples/03_box_slide.py [--quick]`` (``--quick``: T = 20, 4 placements)
"""

from __future__ import annotations

import sys

import ikkt
from ikkt.experiments import box_slide as bs

quick = "--quick" in sys.argv
problem = bs.box_slide_problem(T=20 if quick else 50)
placements = bs.default_placements()[: 4 if quick else 8]
print(f"{len(placements)} placements, T = {problem.T}, contact at C = {bs.contact_time(problem)}")

demos, _ = bs.generate_demos(problem, placements)  # optimal motions for θ* (THETA_TRUE)
result = ikkt.learn(problem, demos, bs.learn_options(noisy=False))
print(result.summary())

ident = [k for k in problem.parameters if result.identifiable[k]]
err = ikkt.learning.max_relative_error(result.theta, bs.THETA_TRUE, ident)
print(f"largest relative error over the identifiable parameters: {err:.1e}")
print("not identifiable:", result.unidentifiable)  # pos C: fixed by the contact equality
assert err < 1e-6
