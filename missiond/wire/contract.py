"""The wire contract itself, with no Zenoh session: the key expressions, the JSON codec and the
bounds on what crosses the wire (see ``docs/protocol.md``)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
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


def reel_key(vid: str) -> str:
    """Where the ground robot puts its reel position (``parse_reel``)."""
    return f"missiond/{vid}/reel"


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


# ------------------------------------------------------------------- the reel

MAX_REEL_PAYLOAD = 512  # bytes; a reel sample is ~60: anything longer is refused unparsed


@dataclass(frozen=True, slots=True)
class ReelSample:
    """The ground robot's reel position: map frame, metres, at Unix time ``t_unix_s``."""

    position_m: tuple[float, float, float]
    t_unix_s: float


def parse_reel(data: bytes) -> ReelSample:
    """A ``missiond/<id>/reel`` payload, ``{"position": [x, y, z], "t": unix_s}``, checked
    for shape and finiteness (where the position lies and how old it is are the daemon's to
    judge). ``ValueError`` with one line naming the field and its value. Any thread; bounded
    work (``MAX_REEL_PAYLOAD``)."""
    if len(data) > MAX_REEL_PAYLOAD:
        raise ValueError(f"reel: payload of {len(data)} bytes is above the limit "
                         f"{MAX_REEL_PAYLOAD}")
    try:
        value = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"reel: payload is not JSON: {exc}"[:200]) from None
    if not isinstance(value, dict):
        raise ValueError(f"reel: payload must be a JSON object, got {type(value).__name__}")
    extra = sorted(set(value) - {"position", "t"})
    if extra:
        raise ValueError(f"reel: unknown field {extra[0]!r}"[:120] + "; expected position, t")
    pos, t = value.get("position"), value.get("t")
    if (not isinstance(pos, list) or len(pos) != 3
            or not all(_finite_number(v) for v in pos)):
        raise ValueError(f"reel: position: expected [x, y, z] finite metres, got {pos!r}"[:160])
    if not isinstance(t, int | float) or not _finite_number(t):
        raise ValueError(f"reel: t: expected a finite Unix time in seconds, got {t!r}"[:160])
    return ReelSample((float(pos[0]), float(pos[1]), float(pos[2])), float(t))


def _finite_number(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
