"""Bad input found by the s23 audit: each gets a named ikkt error (or a right answer), and no
file is written for it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from ikkt.cli import main

P = pytest.param


def _cli_error(argv: list[str], capsys: Any) -> str:
    """The one ``error:`` line of a command that fails with status 2."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert "internal error" not in err, err
    return err


# ------------------------------------------------------------------------------ ikkt init
INIT_CASES = [
    # an option name the bundled robot does not take: was "internal error (TypeError ...)"
    P(
        ["--robot", "panda", "--option", "finger_widht=0.04"],
        "did you mean 'finger_width'",
        id="opt-name",
    ),
    # a value that is not a number: was "internal error (ValueError ...)"
    P(
        ["--robot", "panda", "--option", "finger_width=wide"],
        "finger_width='wide' is not a number",
        id="opt-value",
    ),
    # ignored without a word before
    P(
        ["--robot", "panda", "--joints", "panda_joint1"],
        "--joints is for --urdf",
        id="joints-bundled",
    ),
    P(
        ["--urdf", "{urdf}", "--option", "finger_width=0.04"],
        "is for a bundled robot",
        id="option-urdf",
    ),
    # TOML was written to the .json path, then read back as JSON: error, and the file left
    P(["--robot", "panda", "-o", "{dir}/t.json"], "give a path ending in .toml", id="json-path"),
    P(["--robot", "panda", "-o", "{dir}/t.npz"], "give a path ending in .toml", id="npz-path"),
]


@pytest.mark.parametrize("argv,fragment", INIT_CASES)
def test_init_refuses_options_it_would_ignore_or_crash_on(
    argv: list[str], fragment: str, tmp_path: Path, capsys: Any
) -> None:
    from ikkt import robots

    urdf = robots.robots_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    argv = ["init", *(a.format(urdf=urdf, dir=tmp_path) for a in argv)]
    if "-o" not in argv:
        argv += ["-o", str(tmp_path / "t.toml")]
    err = _cli_error(argv, capsys)
    assert fragment in err, err
    assert not any(tmp_path.iterdir())  # nothing written


def test_init_takes_a_bundled_robots_option(tmp_path: Path, capsys: Any) -> None:
    dest = tmp_path / "p.toml"
    assert main(["init", "--robot", "panda", "--option", "finger_width=0.04", "-o", str(dest)]) == 0
    assert "finger_width" in dest.read_text()

