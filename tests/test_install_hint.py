"""The install hint of an optional extra says what works where ikkt came from: a clone's
folder (ikkt is not on PyPI), editable or not, else the index's name; then the extra's own
packages, as pyproject.toml declares them."""

from __future__ import annotations

import json
import sys
from importlib import metadata
from pathlib import Path

import pytest

from ikkt.optional import extra_hint, extra_packages

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
REAL = metadata.distribution("ikkt")


class _Dist:
    def __init__(self, direct_url: dict | str | None) -> None:
        self.text = (
            direct_url
            if direct_url is None or isinstance(direct_url, str)
            else (json.dumps(direct_url))
        )

    @property
    def requires(self) -> list[str] | None:  # the installed ikkt's (metadata.requires reads it)
        return REAL.requires

    def read_text(self, name: str) -> str | None:
        assert name == "direct_url.json"
        return self.text


@pytest.mark.parametrize(
    ("record", "command"),
    [
        ({"url": "file:///home/me/ikkt", "dir_info": {"editable": True}},
         "pip install -e '/home/me/ikkt[viewer]'"),
        ({"url": "file:///home/me/my%20ikkt", "dir_info": {}},
         "pip install '/home/me/my ikkt[viewer]'"),
        ({"url": "https://example.org/ikkt-0.1.tar.gz", "archive_info": {}},
         "pip install 'ikkt[viewer]'"),
        (None, "pip install 'ikkt[viewer]'"),
        ("not json", "pip install 'ikkt[viewer]'"),
    ],
)  # fmt: skip
def test_the_command_follows_where_ikkt_was_installed_from(monkeypatch, record, command) -> None:
    monkeypatch.setattr(metadata, "distribution", lambda name: _Dist(record))
    hint = extra_hint("viewer")
    assert hint.startswith(command + " (or: pip install '")


def test_not_installed_at_all(monkeypatch) -> None:
    def missing(name: str) -> None:
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "distribution", missing)
    monkeypatch.setattr(metadata, "requires", missing)
    assert extra_hint("plot") == "pip install 'ikkt[plot]'"


def test_the_packages_are_pyproject_s() -> None:
    declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for extra, reqs in declared["optional-dependencies"].items():
        got = extra_packages(extra)
        # the installed metadata normalises the specifiers' order; compare the names
        assert sorted(r.split("=")[0].split(">")[0].split("<")[0] for r in got) == sorted(
            r.split("=")[0].split(">")[0].split("<")[0] for r in reqs
        ), extra
    assert extra_packages("no-such-extra") == []
    assert "'viser" in extra_hint("viewer") and "'rosbags>=0.11'" in extra_hint("bags")
