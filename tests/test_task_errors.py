"""Bad task and scene files: every error names the file, the key path, the line and the fix."""

from __future__ import annotations

from pathlib import Path

import pytest

from ikkt.errors import TaskError
from ikkt.task import load_scenes, load_task

GOOD = """\
name = "reach"
scaling = "auto"

[robot]
bundled = "panda"

[horizon]
T = 20
tau = 0.05

[env.target]
shape = [3]
default = [0.45, 0.2, 0.35]
unit = "m"

[env.obstacle]
shape = [3]

[[terms]]
name = "transition"
feature = "JointAcceleration"

[[terms]]
name = "reach"
feature = "FramePosition"
args = { frame = "panda_hand_tcp", target = "target" }
times = "final"

[[terms]]
name = "avoid"
feature = "SphereDistance"
kind = "ineq"
args = { spheres = [["panda_hand", 0.06]], center = "obstacle", radius_b = 0.08 }

[[terms]]
name = "limits"
feature = "JointLimits"
kind = "ineq"
"""

LAST = 'feature = "JointLimits"\nkind = "ineq"\n'

# (id, old text, new text, expected key, the text of the line the error points to (or None
#  for "no line"), fragments the message must hold)
CASES = [
    ("toml syntax", 'name = "reach"\nfeature', 'name = reach\nfeature', None,
     "name = reach", ["invalid TOML", "strings in quotes"]),
    ("unknown top-level key", 'scaling = "auto"', 'scalling = "auto"', "scalling",
     'scalling = "auto"', ["did you mean 'scaling'?"]),
    ("bad scaling", 'scaling = "auto"', 'scaling = "automatic"', "scaling",
     'scaling = "automatic"', ["must be one of auto, none"]),
    ("missing robot", '[robot]\nbundled = "panda"\n', "", None, None, ["missing table [robot]"]),
    ("unknown bundled robot", 'bundled = "panda"', 'bundled = "pandas"', "robot.bundled",
     'bundled = "pandas"', ["did you mean 'panda'?", "urdf ="]),
    ("bundled option", 'bundled = "panda"', 'bundled = "panda"\noptions = { finger_widht = 0.1 }',
     "robot.options.finger_widht", "finger_widht", ["did you mean 'finger_width'?"]),
    ("urdf missing", 'bundled = "panda"', 'urdf = "no/such.urdf"', "robot.urdf",
     'urdf = "no/such.urdf"', ["does not exist", "relative to the task file"]),
    ("base pose keys", 'bundled = "panda"', 'bundled = "panda"\nbase = { xyz = [0, 0, 1] }',
     "robot.base", "base = { xyz", ["position = [x, y, z], rpy"]),
    ("horizon T type", "T = 20", "T = 20.5", "horizon.T", "T = 20.5", ["must be an integer"]),
    ("horizon incomplete", "T = 20\ntau = 0.05", "T = 20", "horizon", "[horizon]",
     ["give T and tau"]),
    ("horizon steps not whole", "T = 20\ntau = 0.05", "duration = 1.01\ntau = 0.05",
     "horizon.duration", "duration = 1.01", ["not a whole number", "use duration = 1 or 1.05"]),
    ("order", "tau = 0.05", "tau = 0.05\norder = 3", "horizon.order", "order = 3",
     ["must be 0, 1 or 2"]),
    ("x0 length", "tau = 0.05\n", "tau = 0.05\n\n[start]\nx0 = [0, 0, 0]\n", "start.x0",
     "x0 = [0, 0, 0]", ["must have shape [7]"]),
    ("x0 outside the joint limits", "tau = 0.05\n",
     "tau = 0.05\n\n[start]\nx0 = [0, 0, 0, 0, 0, 0, 0]\n", "start.x0",
     "x0 = [0, 0, 0, 0, 0, 0, 0]",
     ["x0[3] = 0 for joint 'panda_joint4'", "outside its limits [-3.0718, -0.0698]"]),
    ("env default shape", 'default = [0.45, 0.2, 0.35]', "default = [0.45, 0.2]",
     "env.target.default", "default = [0.45, 0.2]", ["must have shape [3]"]),
    ("env shape vs feature", "shape = [3]\ndefault", "shape = [2]\ndefault", "env.target.default",
     "default = [0.45", ["must have shape [2]"]),
    ("env undeclared", 'center = "obstacle"', 'center = "obstacles"', "terms[2].args.center",
     'center = "obstacles"', ["did you mean 'obstacle'?", "[env.obstacles] with shape = [3]"]),
    ("env without shape", "[env.obstacle]\nshape = [3]", '[env.obstacle]\nunit = "m"',
     "env.obstacle", "[env.obstacle]", ["give shape"]),
    ("no terms", GOOD[GOOD.index("[[terms]]"):], "", "terms", None, ["at least one [[terms]]"]),
    ("unknown feature", '"FramePosition"', '"FramePositon"', "terms[1].feature",
     'feature = "FramePositon"', ["did you mean 'FramePosition'"]),
    ("custom feature", '"FramePosition"', '"CustomFeature"', "terms[1].feature",
     'feature = "CustomFeature"', ["Python function", "build this problem in Python"]),
    ("unknown arg", 'target = "target" }', 'targett = "target" }', "terms[1].args.targett",
     "targett", ["has no argument 'targett'", "did you mean 'target'?"]),
    ("missing arg", '{ frame = "panda_hand_tcp", target', "{ target", "terms[1].args",
     "args = { target", ["needs argument(s) ['frame']"]),
    ("arg type", 'frame = "panda_hand_tcp"', "frame = 7", "terms[1].args.frame",
     "frame = 7", ["must be a string (a frame name)"]),
    ("unknown frame", 'frame = "panda_hand_tcp"', 'frame = "panda_hand_tpc"',
     "terms[1].args.frame", "panda_hand_tpc", ["has no frame", "did you mean 'panda_hand_tcp'"]),
    ("unknown sphere frame", '"panda_hand", 0.06', '"panda_hnd", 0.06',
     "terms[2].args.spheres[0][0]", "panda_hnd", ["did you mean 'panda_hand'"]),
    ("constructor error", "radius_b = 0.08", "radius_b = -0.08", "terms[2].args.radius_b",
     "radius_b = -0.08", ["must be ≥ 0"]),
    ("unknown joint", LAST, LAST + 'args = { joints = ["panda_joint9"] }\n',
     "terms[3].args.joints[0]", "panda_joint9", ["is not a moving joint", "(joints: panda_joint1"]),
    ("bad kind", 'kind = "ineq"\nargs = { spheres', 'kind = "inequality"\nargs = { spheres',
     "terms[2].kind", 'kind = "inequality"', ["must be one of cost, eq, ineq"]),
    ("bad times word", 'times = "final"', 'times = "last"', "terms[1].times", 'times = "last"',
     ['"all", "final"', "{ phase = f }"]),
    ("time step out of range", 'times = "final"', "times = 21", "terms[1].times", "times = 21",
     ["outside 1..T = 1..20"]),
    ("time seconds beyond", 'times = "final"', "times = { seconds = 1.5 }",
     "terms[1].times.seconds", "times = { seconds = 1.5 }", ["outside the horizon (0, 1]"]),
    ("time phase order", 'times = "final"', "times = { phase = [0.8, 0.2] }",
     "terms[1].times.phase", "phase = [0.8, 0.2]", ["0 ≤ start ≤ end ≤ 1"]),
    ("time table keys", 'times = "final"', "times = { start = 3 }", "terms[1].times",
     "times = { start = 3 }", ["a time table is one of"]),
    ("weight on constraint", 'kind = "ineq"\nargs', 'kind = "ineq"\nweight = 2.0\nargs',
     "terms[2].weight", "weight = 2.0", ["only cost terms have weight"]),
    ("negative weight", 'times = "final"', 'times = "final"\nweight = -1.0', "terms[1].weight",
     "weight = -1.0", ["must be ≥ 0"]),
    ("zero scale", 'times = "final"', 'times = "final"\nscale = 0.0', "terms[1].scale",
     "scale = 0.0", ["must be > 0"]),
    ("duplicate term name", 'name = "limits"', 'name = "reach"', "terms[3].name",
     'name = "reach"', ["a term named 'reach' exists already"]),
    ("feature order above horizon", "tau = 0.05", "tau = 0.05\norder = 1", "terms[0].feature",
     'feature = "JointAcceleration"', ["set order = 2"]),
    # TOML reads nan and inf as numbers: refused at their key, wherever they are
    ("horizon rate inf", "T = 20\ntau = 0.05", "T = 20\nrate = inf", "horizon.rate",
     "rate = inf", ["must be a finite number, got inf"]),
    ("horizon duration inf", "T = 20\ntau = 0.05", "duration = inf\nrate = 20",
     "horizon.duration", "duration = inf", ["must be a finite number, got inf"]),
    ("horizon duration nan", "T = 20\ntau = 0.05", "duration = nan\nrate = 20",
     "horizon.duration", "duration = nan", ["must be a finite number, got nan"]),
    ("horizon rate nan", "T = 20\ntau = 0.05", "duration = 1.0\nrate = nan", "horizon.rate",
     "rate = nan", ["must be a finite number, got nan"]),
    ("horizon tau nan", "tau = 0.05", "tau = nan", "horizon.tau", "tau = nan",
     ["must be a finite number, got nan"]),
    ("time phase nan", 'times = "final"', "times = { phase = nan }", "terms[1].times.phase",
     "phase = nan", ["must be a finite number, got nan"]),
    ("time seconds inf", 'times = "final"', "times = { seconds = inf }",
     "terms[1].times.seconds", "seconds = inf", ["must be a finite number, got inf"]),
    ("time phase range nan", 'times = "final"', "times = { phase = [0.5, nan] }",
     "terms[1].times.phase[1]", "phase = [0.5, nan]", ["must be a finite number, got nan"]),
    ("weight nan", 'times = "final"', 'times = "final"\nweight = nan', "terms[1].weight",
     "weight = nan", ["must be a finite number, got nan"]),
    ("feature arg inf", "radius_b = 0.08", "radius_b = -inf", "terms[2].args.radius_b",
     "radius_b = -inf", ["must be a finite number, got -inf"]),
    ("env default nan", "default = [0.45, 0.2, 0.35]", "default = [0.45, nan, 0.35]",
     "env.target.default[1]", "default = [0.45, nan", ["must be a finite number, got nan"]),
    ("horizon T too long", "T = 20", "T = 100000000", "horizon.T", "T = 100000000",
     ["100000000 time steps", "T ≤ 100000"]),
    ("horizon rate too high", "T = 20\ntau = 0.05", "duration = 2.0\nrate = 1e9",
     "horizon.duration", "duration = 2.0", ["2000000000 time steps", "T ≤ 100000"]),
    ("horizon step too short", "tau = 0.05", "tau = 1e-9", "horizon.tau", "tau = 1e-9",
     ["a task's step is ≥ 1e-06 s"]),
    ("horizon rate too low", "T = 20\ntau = 0.05", "T = 20\nrate = 5e-324", "horizon.rate",
     "rate = 5e-324", ["gives no finite time step"]),
    ("learn key", LAST, LAST + '\n[learn]\nmethdo = "joint"\n',
     "learn.methdo", 'methdo = "joint"', ["did you mean 'method'?"]),
    ("learn value", LAST, LAST + '\n[learn]\nmethod = "simple"\n',
     "learn.method", 'method = "simple"', ["'simplex', 'sphere' or 'joint'"]),
    ("learn exclude", LAST, LAST + '\n[learn]\nexclude = ["rech"]\n',
     "learn.exclude", 'exclude = ["rech"]', ["unknown parameter(s) ['rech']"]),
]  # fmt: skip


@pytest.mark.parametrize(
    "old,new,key,line_text,fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_bad_task_file(
    tmp_path: Path, old: str, new: str, key: str | None, line_text: str | None, fragments: list[str]
) -> None:
    assert old in GOOD
    text = GOOD.replace(old, new, 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(TaskError) as info:
        load_task(path)
    err = info.value
    msg = str(err)
    assert msg.startswith(str(path)), msg
    assert err.path == str(path)
    assert err.key == key, msg
    if key is not None:
        assert f": {key}: " in msg
    if line_text is not None:
        lines = [i for i, ln in enumerate(text.splitlines(), 1) if line_text in ln]
        assert err.line in lines, (msg, lines)
        assert msg.startswith(f"{path}:{err.line}:")
    for fragment in fragments:
        assert fragment in msg, msg


def test_the_good_file_loads(tmp_path: Path) -> None:
    (tmp_path / "good.toml").write_text(GOOD)
    task = load_task(tmp_path / "good.toml")
    assert task.problem().parameters == ("transition", "reach")
    assert len(CASES) >= 20


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(TaskError, match="does not exist"):
        load_task(tmp_path / "none.toml")
    with pytest.raises(TaskError, match="it is a folder"):
        load_task(tmp_path)


def test_bad_json_task_names_the_line(tmp_path: Path) -> None:
    (tmp_path / "t.json").write_text('{\n  "name": "x",\n  "robot": ,\n}')
    with pytest.raises(TaskError, match=r"t\.json:3: invalid JSON") as info:
        load_task(tmp_path / "t.json")
    assert info.value.line == 3


SCENES = """\
[scenes.one]
target = [0.4, 0.1, 0.3]
obstacle = [0.4, 0.0, 0.6]

[scenes.two]
target = [0.4, 0.1]
obstacle = [0.4, 0.0, 0.6]

[scenes.three]
targett = [0.4, 0.1, 0.3]
obstacle = [0.4, 0.0, 0.6]

[scenes.four]
target = [0.4, 0.1, 0.3]
"""


def test_bad_scenes_name_the_scene_key_and_fix(tmp_path: Path) -> None:
    (tmp_path / "good.toml").write_text(GOOD)
    task = load_task(tmp_path / "good.toml")
    (tmp_path / "s.toml").write_text(SCENES)
    one, two, three, four = load_scenes(tmp_path / "s.toml")
    assert set(task.environment(one)) == {"target", "obstacle"}
    with pytest.raises(TaskError, match=r"s\.toml:6: scenes\.two\.target: must have shape \[3\]"):
        task.environment(two)
    with pytest.raises(TaskError, match=r"s\.toml:10: scenes\.three\.targett: .*did you mean"):
        task.environment(three)
    with pytest.raises(TaskError, match=r"gives no value for 'obstacle' .* default = \[\.\.\.\]"):
        task.environment(four)  # no default for obstacle: the missing-default case
    with pytest.raises(TaskError) as none:  # no scene at all: was "scene 'scene' gives no …"
        task.environment(None)
    said = str(none.value)
    assert said.startswith("no scene was given, and [env.obstacle] (shape [3]"), said
    assert "--env" in said and "default = [...]" in said and "'scene'" not in said, said
    (tmp_path / "x0.toml").write_text("[scenes.one]\nx0 = [0, 0, 0, 0, 0, 0, 0]\n")
    with pytest.raises(TaskError, match=r"x0\.toml:2: scenes\.one\.x0: .*'panda_joint4'.* limits"):
        load_scenes(tmp_path / "x0.toml")[0].start_for(task)
    (tmp_path / "nan.toml").write_text("[scenes.one]\ntarget = [0.4, inf, 0.3]\n")
    with pytest.raises(TaskError, match=r"nan\.toml:2: scenes\.one\.target\[1\]: must be a finite"):
        load_scenes(tmp_path / "nan.toml")  # TOML reads inf as a number
    (tmp_path / "bad.toml").write_text("[scenes]\nfirst = 3\n")
    with pytest.raises(TaskError, match=r"scenes\.first: must be a table"):
        load_scenes(tmp_path / "bad.toml")
    # [[scene]] / [[scenes]] (arrays of tables) were read as one scene with a value 'scene'
    (tmp_path / "arr.toml").write_text('[[scene]]\nname = "a"\ntarget = [0.4, 0.1, 0.3]\n')
    with pytest.raises(TaskError, match=r"arr\.toml: scene: an array of tables .*\[scenes\.a\]"):
        load_scenes(tmp_path / "arr.toml")
    (tmp_path / "arr2.toml").write_text("[[scenes]]\ntarget = [0.4, 0.1, 0.3]\n")
    with pytest.raises(TaskError, match=r"\(\[\[scenes\]\]\) .*\[scenes\.scene_1\]"):
        load_scenes(tmp_path / "arr2.toml")
    (tmp_path / "empty.toml").write_text("# nothing yet\n")
    with pytest.raises(TaskError, match=r"empty\.toml: the scene file is empty"):
        load_scenes(tmp_path / "empty.toml")  # it was one scene of defaults, silently


def test_a_misspelt_urdf_path_suggests_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``z1_descripton/urdf/z1.urdf`` (a folder misspelt) and ``z1.urfd``: the error names the
    path that exists (it said only "does not exist"); so does ``ikkt init --urdf``."""
    from ikkt.cli import main

    urdf = tmp_path / "z1_description" / "urdf"
    urdf.mkdir(parents=True)
    (urdf / "z1.urdf").write_text("<robot/>")  # only its name matters here
    task = tmp_path / "t.toml"
    for typo in ("z1_descripton/urdf/z1.urdf", "z1_description/urdf/z1.urfd"):
        task.write_text(GOOD.replace('bundled = "panda"', f'urdf = "{typo}"'))
        with pytest.raises(TaskError) as err:
            load_task(task)
        assert "does not exist" in str(err.value), err.value
        assert "did you mean 'z1_description/urdf/z1.urdf'?" in str(err.value), err.value
    far = tmp_path / "elsewhere.toml"  # no close name: the error as before
    far.write_text(GOOD.replace('bundled = "panda"', 'urdf = "robot/arm.urdf"'))
    with pytest.raises(TaskError, match=r"does not exist \(paths are relative to the task file\)$"):
        load_task(far)
    typo = str(urdf / "z1.urfd")
    assert main(["init", "--urdf", typo, "-o", str(tmp_path / "i.toml")]) == 2
    err = capsys.readouterr().err
    assert f"did you mean {str(urdf / 'z1.urdf')!r}?" in err, err
