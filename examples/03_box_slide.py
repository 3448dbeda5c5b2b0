"""03 — The paper's box-sliding experiment (§5.1), step by step.

A Panda pushes a box on a table to a target: the hand touches the box's back face at the
contact step C (an equality), then pushes it to the target by T. Demonstrations are optimal
motions for a ground-truth θ* in several box/target placements; inverse KKT re-estimates θ*.
``ikkt reproduce box-slide`` runs the full version with noise and held-out placements.

The learned θ̂ then plans a placement that no demonstration showed, and is compared with the
θ* motion there. Writes into the output folder: ``box_weights.png`` (θ* against θ̂),
``box_paths.png`` (the demonstrations and the new placement from above) and
``box_keyframes.png`` (the new placement's motion at key frames: the Panda's meshes when the
viewer extra and Chromium are installed, else a stick drawing).

Run: ``python examples/03_box_slide.py [OUTPUT_DIR] [--quick]`` (default folder
``./ikkt-example-03``; ``--quick``: T = 20, 4 placements, stick key frames)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import ikkt
from ikkt.experiments import box_slide as bs

ap = argparse.ArgumentParser(description="the paper's box-sliding experiment, step by step")
ap.add_argument("out", nargs="?", default="ikkt-example-03", help="output folder")
ap.add_argument("--quick", action="store_true", help="T = 20, 4 placements")
args = ap.parse_args()
out, quick = Path(args.out), args.quick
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

# a placement no demonstration showed: θ̂'s plan against the θ* motion there
new = bs.heldout_placements()[0]
y = bs.scene_env(new)
planned = bs.solve_scene(problem, result.theta, y)
truth = bs.solve_scene(problem, bs.THETA_TRUE, y)
rms = float(np.sqrt(np.mean((planned.x - truth.x) ** 2)))
print(f"new placement {new.name!r}: converged {planned.converged}, {rms:.1e} rad RMS from θ*")

# ---- pictures
from ikkt.experiments import keyframes, plots  # noqa: E402

names = list(problem.parameters)
ident = result.identifiable
ident_names = [k for k in names if ident[k]]  # θ compared over the identifiable ones
hat = ikkt.learning.normalised(result.theta, ident_names)
star = ikkt.learning.normalised(bs.THETA_TRUE, ident_names)
print("wrote", plots.plot_weights(
    names, [star.get(k) for k in names], {"learned": [hat.get(k) for k in names]},
    out / "box_weights.png", ylabel="weight θ (Σθ = 1 over the identifiable features)",
    title=f"Box sliding: θ* and θ̂ from {len(demos)} demonstrations",
))  # fmt: skip
pairs = zip(demos, placements, strict=True)
items = [plots.PathItem(d.name, demo=d.x, scene=bs.box_scene(p)) for d, p in pairs]
items.append(plots.PathItem(f"{new.name} (not demonstrated)", demo=truth.x, motion=planned.x,
                            scene=bs.box_scene(new)))  # fmt: skip
print("wrote", plots.plot_path_panels(
    problem.robot, bs.TCP, [plots.PathPanel("from above", items)], out / "box_paths.png",
    title="Box sliding: fingertip paths", demo_label="θ* motion (the demonstrations)",
    motion_label="planned with θ̂ (the new placement)",
    legend_extra=[plots.LegendEntry("box at rest", "0.5", "patch", {"alpha": 0.5}),
                  plots.LegendEntry("target square", "tab:green")],
))  # fmt: skip
C, T = bs.contact_time(problem), problem.T
steps = [0, C // 2, C, (C + T) // 2, T]
png, how = keyframes.plot_keyframes(
    problem.robot, planned.x, out / "box_keyframes.png", tau=problem.tau, steps=steps, y=y,
    prefix=problem.prefix, chain=bs.PANDA_CHAIN,
    scene=bs.box_scene(new, bs.box_trajectory(problem, planned.x, y), [max(t, 1) for t in steps]),
    mode="stick" if quick else "auto", title=f"Box sliding, new placement {new.name!r}, with θ̂",
    legend_extra=[plots.LegendEntry("box (pushed from the contact on)", "0.45", "patch"),
                  plots.LegendEntry("target square", "tab:green")],
)  # fmt: skip
print(f"wrote {png} ({how})")
