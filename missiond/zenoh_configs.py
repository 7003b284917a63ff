"""The Zenoh session configs shipped inside the package (``configs/zenoh/*.json5``, installed as
``missiond/data/zenoh/``), named in a daemon config as ``zenoh.config_file: missiond:NAME``.

A relative path in ``config_file`` resolves against the daemon's working directory, which under
systemd is whatever the unit says; the ``missiond:`` form finds the file wherever pip put the
package, so a unit or a config written once keeps working across reinstalls.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from planners.errors import InputError

BUNDLED_PREFIX = "missiond:"


def bundled_zenoh_dir() -> Path:
    """The installed package's directory of Zenoh configs."""
    return Path(str(resources.files("missiond") / "data" / "zenoh"))


def bundled_zenoh_configs() -> dict[str, Path]:
    """Every shipped Zenoh config by file name (``daemon-mtls.json5``, ``robot-mtls.json5``)."""
    root = bundled_zenoh_dir()
    return {p.name: p for p in sorted(root.glob("*.json5"))} if root.is_dir() else {}


def resolve_zenoh_config_file(value: str) -> str:
    """``zenoh.config_file`` as a path Zenoh can open: ``missiond:NAME`` names a shipped config
    (an unknown NAME is an ``InputError`` listing the shipped ones); anything else is returned
    unchanged (``""``: no file; a path: the operator's own config)."""
    if not value.startswith(BUNDLED_PREFIX):
        return value
    name = value[len(BUNDLED_PREFIX):]
    shipped = bundled_zenoh_configs()
    path = shipped.get(name)
    if path is None:
        names = ", ".join(f"{BUNDLED_PREFIX}{n}" for n in shipped) or "none installed"
        raise InputError(f"zenoh.config_file: no shipped Zenoh config {value!r}; "
                         f"expected one of {names}")
    return str(path)
