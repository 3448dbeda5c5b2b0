"""How to install one of ikkt's optional extras, said the way that works where ikkt came from.

ikkt is installed from a clone (it is not on PyPI), so ``pip install 'ikkt[viewer]'`` fails
for most users. :func:`extra_hint` reads the installation's own record (PEP 610's
``direct_url.json``): from a clone it says ``pip install -e '/path/to/clone[viewer]'``, and it
names the extra's own packages (from the installed metadata, so they are pyproject.toml's),
which ``pip install`` takes anywhere. The installation is read only when a hint is made
(``importlib.metadata`` is imported then: tens of milliseconds that no import of ikkt pays).
"""

from __future__ import annotations

import json
import re
from urllib.parse import unquote, urlparse


def _source() -> tuple[str | None, bool]:
    """The folder ikkt was installed from (``None``: an index or unknown) and whether the
    install is editable."""
    from importlib import metadata

    try:
        text = metadata.distribution("ikkt").read_text("direct_url.json")
    except metadata.PackageNotFoundError:
        return None, False
    if not text:
        return None, False
    try:
        url = json.loads(text)
    except ValueError:
        return None, False
    parsed = urlparse(str(url.get("url", "")))
    if parsed.scheme != "file" or "dir_info" not in url:
        return None, False
    return unquote(parsed.path), bool(url["dir_info"].get("editable", False))


def extra_packages(extra: str) -> list[str]:
    """The requirements the installed ikkt declares for ``extra`` (``[]`` when unknown)."""
    from importlib import metadata

    try:
        requires = metadata.requires("ikkt") or []
    except metadata.PackageNotFoundError:
        return []
    marker = re.compile(r"""extra\s*==\s*["']""" + re.escape(extra) + r"""["']""")
    return [r.split(";")[0].strip() for r in requires if ";" in r and marker.search(r)]


def extra_hint(extra: str) -> str:
    """The command that installs ``extra``: ``pip install -e '<clone>[extra]'`` when ikkt was
    installed from a folder (``-e`` when it was editable), else ``pip install 'ikkt[extra]'``;
    followed by the extra's packages (``or: pip install 'viser>=1.1.1,<2'``)."""
    folder, editable = _source()
    if folder is None:
        cmd = f"pip install 'ikkt[{extra}]'"
    else:
        cmd = f"pip install {'-e ' if editable else ''}'{folder}[{extra}]'"
    packages = extra_packages(extra)
    if packages:
        cmd += " (or: pip install " + " ".join(f"'{p}'" for p in packages) + ")"
    return cmd
