"""04 — Learn from a teacher: the PR2 closes drawers it was not shown (paper §5.2).

A simulated human teacher (a task-space minimum-jerk path, tracked by IK, with smooth noise)
closes two of four drawers: it lines up with a drawer's axis in front of it, touches the front
and pushes it shut. Its motions are not optima of any θ, so inverse KKT with a small ridge
(``drawer.learn_options()``) picks the weights that explain them best; the learned θ̂ then plans
the two drawers the teacher never closed, side by side with uniform θ (which does not line up
with the axis first, the teacher's style).

Writes into the output folder: ``drawer_weights.png`` (θ̂, log scale), ``drawer_heldout.png``
(the tool's position over time on the new drawers: teacher, θ̂, uniform θ) and
``drawer_keyframes.png`` (θ̂ closing a new drawer: the PR2's meshes when the viewer extra and
Chromium are installed, else a stick drawing).

Run: ``python examples/04_drawer.py [OUTPUT_DIR] [--quick]`` (default folder
``./ikkt-example-04``; ``--quick``: T = 25, stick key frames)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import ikkt
from ikkt.experiments import drawer as dw

ap = argparse.ArgumentParser(description="the PR2 learns to close drawers from a teacher")
ap.add_argument("out", nargs="?", default="ikkt-example-04", help="output folder")
ap.add_argument("--quick", action="store_true", help="T = 25")
args = ap.parse_args()
out = Path(args.out)

problem = dw.drawer_problem(T=25 if args.quick else 50)  # PR2 right arm, 15 candidate features
drawers = dw.default_drawers()  # 2 × 2 drawers in a shelf, open by 10-16 cm
demos = dw.teacher_demos(problem, drawers)  # the teacher closes every drawer ...
train = [d for d in demos if d.name in dw.TRAIN]  # ... but we learn from two of them
new = [d for d in demos if d.name not in dw.TRAIN]

result = ikkt.learn(problem, train, dw.learn_options())
print(result.summary())

uniform = {k: 1.0 / len(problem.parameters) for k in problem.parameters}
motions: dict[str, dict[str, object]] = {"learned": {}, "uniform": {}}
for d in new:  # the drawers the teacher's demonstrations did not show
    for method, theta in (("learned", result.theta), ("uniform", uniform)):
        sol = dw.solve_drawer(problem, theta, d.y)
        m = dw.evaluate_drawer(problem, sol.x, d.y, sol)
        motions[method][d.name] = sol.x
        print(f"{d.name:<12} {method:<8} closed: {m['final_error_m'] <= dw.CLOSED_TOL}, "
              f"approach {1e3 * m['max_approach_deviation_m']:.1f} mm off the axis, "
              f"success: {dw.success(m)}, converged: {sol.converged}")  # fmt: skip

# ---- pictures
from ikkt.experiments import keyframes, plots  # noqa: E402

names = list(problem.parameters)
print("wrote", plots.plot_weights(
    names, None, {"learned (ridge)": [result.theta[k] for k in names]},
    out / "drawer_weights.png", log_y=True,
    title="Drawer closing: θ̂ learned from 2 teacher demonstrations (log scale)",
))  # fmt: skip
print("wrote", plots.plot_heldout_paths(
    problem.robot, dw.HAND, {d.name: d.x for d in new}, motions, out / "drawer_heldout.png",
    problem.tau, title="Drawers the teacher did not show: the teacher, θ̂ and uniform θ",
    demo_label="teacher's demonstration",
))  # fmt: skip
d = new[0]
C, T = dw.contact_time(problem), problem.T
png, how = keyframes.plot_keyframes(
    problem.robot, motions["learned"][d.name], out / "drawer_keyframes.png", tau=problem.tau,
    steps=[0, dw.approach_time(problem), C, T], y=d.y, prefix=problem.prefix,
    chain=dw.PR2_CHAIN, scene=dw.shelf_scene(drawers), view=(-60.0, 25.0),
    mode="stick" if args.quick else "auto",
    title=f"The PR2 closes the '{d.name}' drawer with θ̂ (never demonstrated)",
    legend_extra=[plots.LegendEntry("drawer front", "saddlebrown", "patch")],
)  # fmt: skip
print(f"wrote {png} ({how})")
