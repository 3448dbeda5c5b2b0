"""What ``ikkt check`` reports about a task: its content and identifiability warnings.

The warnings are structural, found before any data: they name cost parameters whose θ no
demonstration can determine, whatever is recorded.

* a cost term whose feature and time steps an equality constraint also covers (the same
  feature type and arguments): at those steps the equality fixes the feature, so its cost has
  no gradient the constraint cannot absorb;
* two cost terms with different parameters on the same feature at the same steps: only the sum
  of their θ acts;
* environment values declared but read by no term;
* ``scaling = "none"``: θ then depends on the features' units.
"""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING, Any

import numpy as np

from ..scaling import typical_scale

if TYPE_CHECKING:
    from ._task import Task


def task_warnings(task: Task) -> list[str]:
    """Structural identifiability warnings (see the module docstring)."""
    from ._task import same_feature_key

    pb = task.problem()
    out: list[str] = []
    eq_steps: dict[str, set[int]] = defaultdict(set)
    eq_names: dict[str, list[str]] = defaultdict(list)
    for t in pb.terms:
        if t.kind == "eq":
            key = same_feature_key(t.feature)
            eq_steps[key] |= set(t.times.tolist())
            eq_names[key].append(t.name)
    seen: dict[tuple[str, tuple[int, ...]], str] = {}
    for t in pb.terms:
        if t.kind != "cost":
            continue
        key = same_feature_key(t.feature)
        steps = set(t.times.tolist())
        fixed = steps & eq_steps.get(key, set())
        if fixed:
            share = "all" if fixed == steps else f"{len(fixed)} of the {len(steps)}"
            out.append(
                f"cost {t.name!r} (θ {t.param!r}) is fixed by equality "
                f"{', '.join(repr(n) for n in eq_names[key])} at {share} of its steps: "
                "no demonstration can tell its weight there"
            )
        sig = (key, tuple(sorted(steps)))
        other = seen.get(sig)
        if other is not None and other != t.param:
            out.append(
                f"costs with θ {other!r} and {t.param!r} weigh the same feature at the same "
                "steps: only their sum is identifiable; use one parameter"
            )
        seen.setdefault(sig, str(t.param))
    used = set(pb.env_spec())
    out += [
        f"environment value {k!r} is declared but no term reads it"
        for k in task.env
        if k not in used
    ]
    if task.scaling == "none":
        out.append('scaling = "none": weights (and learned θ) depend on the features\' units')
    return out


def _steps_text(times: np.ndarray) -> str:
    t = times.tolist()
    if len(t) == 1:
        return f"t={t[0]}"
    if t == list(range(t[0], t[-1] + 1)):
        return f"t={t[0]}..{t[-1]}"
    return f"{len(t)} steps in {t[0]}..{t[-1]}"


def describe_task(task: Task) -> dict[str, Any]:
    """A JSON-friendly summary: robot, horizon, terms, parameters, environment, warnings."""
    pb = task.problem()
    h = task.horizon
    duration = h.T * h.tau
    terms = []
    for t in pb.terms:
        d: dict[str, Any] = {
            "name": t.name,
            "kind": t.kind,
            "feature": type(t.feature).__name__,
            "dim": t.feature.dim,
            "times": _steps_text(t.times),
            "steps": int(t.times.size),
        }
        if t.kind == "cost":
            rule = typical_scale(t.feature, duration, pb.x0)
            d.update(param=t.param, weight=t.weight, scale=t.scale, unit=rule.unit)
        terms.append(d)
    users: dict[str, list[str]] = defaultdict(list)
    for t in pb.terms:
        for k in t.feature.env_spec():
            users[k].append(t.name)
    env = {
        k: {
            "shape": list(v.shape),
            "unit": v.unit,
            "default": None if v.default is None else v.default.tolist(),
            "doc": v.doc,
            "used_by": users.get(k, []),
        }
        for k, v in task.env.items()
    }
    return {
        "name": task.name,
        "file": None if task.path is None else str(task.path),
        "robot": {
            "name": task.robot.name,
            "n": task.robot.n,
            "joints": list(task.robot.joint_names),
        },
        "horizon": {"T": h.T, "tau": h.tau, "duration": duration, "order": h.order},
        "scaling": task.scaling,
        "x0": pb.x0.tolist(),
        "parameters": list(pb.parameters),
        "env": env,
        "terms": terms,
        "learn": {k: list(v) if isinstance(v, tuple) else v for k, v in task.learn_dict().items()},
        "warnings": task_warnings(task),
    }
