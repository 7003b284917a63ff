"""The wire contract itself, with no Zenoh session: the key expressions, the JSON codec and the
bounds on what crosses the wire (see ``docs/protocol.md``)."""

from __future__ import annotations

import json
from typing import Any

from planners.errors import MissiondError

TELEMETRY_QUEUE = 4    # samples; the oldest is dropped when the writer falls behind
COMMAND_QUEUE = 256    # queries waiting for the event loop; beyond this: ok:false "busy"
MAX_PAYLOAD = 1 << 20  # bytes; a larger query payload is refused before parsing

class BusError(MissiondError, ConnectionError):
    """The Zenoh session could not be opened (endpoint in use, bad config file)."""


# ------------------------------------------------------------------------- keys


def telemetry_key(vid: str) -> str:
    return f"missiond/{vid}/telemetry"


def events_key(vid: str) -> str:
    return f"missiond/{vid}/events"


def cmd_key(vid: str, verb: str) -> str:
    return f"missiond/{vid}/cmd/{verb}"


def alive_key(vid: str) -> str:
    return f"missiond/{vid}/alive"


# every daemon's liveliness token: what a fleet view subscribes to
FLEET_ALIVE_KEYS = alive_key("*")


def vehicle_of_alive_key(key: str) -> str | None:
    """The vehicle id in a ``missiond/<id>/alive`` key (None for any other key)."""
    parts = key.split("/")
    if len(parts) == 3 and parts[0] == "missiond" and parts[2] == "alive" and parts[1]:
        return parts[1]
    return None


def ground_token_key(template: str, vid: str) -> str:
    """The ground robot's token key for a vehicle (``template`` as ``DEFAULT_GROUND_TOKEN``)."""
    return template.replace("{id}", vid)


# ------------------------------------------------------------------------ codec


def ok(**fields: Any) -> dict[str, Any]:
    return {"ok": True, **fields}


def error(message: str, **fields: Any) -> dict[str, Any]:
    return {"ok": False, "error": message, **fields}


def encode(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def decode(data: bytes) -> Any:
    """The JSON value in a payload; ``ValueError`` (``JSONDecodeError``) when it is not JSON."""
    return json.loads(data)
