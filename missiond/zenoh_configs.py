"""The Zenoh session configs shipped inside the package (``configs/zenoh/*.json5``, installed as
``missiond/data/zenoh/``), named in a daemon config as ``zenoh.config_file: missiond:NAME``.

A relative path in ``config_file`` resolves against the daemon's working directory, which under
systemd is whatever the unit says; the ``missiond:`` form finds the file wherever pip put the
package, so a unit or a config written once keeps working across reinstalls.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Protocol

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


class JsonConfig(Protocol):
    """What the warning reads of a ``zenoh.Config``."""

    def get_json(self, key: str) -> str: ...


def _setting(cfg: JsonConfig, key: str) -> object:
    try:
        return json.loads(cfg.get_json(key))
    except (ValueError, TypeError):
        return None  # absent or unreadable: counts as not configured


def is_authenticated(cfg: JsonConfig) -> bool:
    """Whether only a CA-signed peer gets a link and access control decides what it may do:
    TLS as the only link protocol, mutual TLS, and access control on (daemon-mtls.json5)."""
    return (_setting(cfg, "transport/link/protocols") == ["tls"]
            and _setting(cfg, "transport/link/tls/enable_mtls") is True
            and _setting(cfg, "access_control/enabled") is True)


def unauthenticated_warning(cfg: JsonConfig, endpoints: Iterable[str],
                            ground_token_key: str) -> str | None:
    """The one start-up warning line for a session anyone can command (None when
    ``is_authenticated``); ``endpoints``: the daemon's listen and connect endpoints,
    ``ground_token_key``: the watched token ("" when not watched)."""
    if is_authenticated(cfg):
        return None
    where = ", ".join(endpoints) or "its Zenoh session"
    if ground_token_key:
        return (f"zenoh: commands and the ground-robot token {ground_token_key} are "
                f"unauthenticated: any peer that reaches {where} can command the vehicle, and "
                f"by declaring then dropping {ground_token_key} trigger the "
                "ground_robot_link_lost failsafe; use mutual TLS "
                f"({BUNDLED_PREFIX}daemon-mtls.json5, docs/service.md)")
    return (f"zenoh: commands are unauthenticated: any peer that reaches {where} can command "
            f"the vehicle; use mutual TLS ({BUNDLED_PREFIX}daemon-mtls.json5, docs/service.md)")
