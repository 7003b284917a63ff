"""What the dashboard has heard, and the frozen ``Snapshot`` of it that one frame shows.

``DashboardModel`` holds the latest telemetry, a cross-track history, the last events, the
liveliness of the daemon and the ground robot, and the operator's pending prompt. It is owned
by the asyncio loop; nothing else touches it.
"""

from __future__ import annotations

import collections
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from missiond.ui.values import as_number
from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_VEHICLE_ID

TELEMETRY_STALE_S = 1.0        # no telemetry for this long: shown as stale
HISTORY_LEN = 60               # cross-track samples kept for the sparkline (one per frame)
EVENTS_KEPT = 50
VERBS = {"p": "pause", "r": "resume", "l": "land"}   # key -> command, sent once confirmed


@dataclass(frozen=True, slots=True)
class FleetEntry:
    """One daemon in the fleet line: its id, liveliness (None: never heard of) and the state
    its last telemetry gave (None: none yet)."""

    vehicle_id: str
    alive: bool | None = None
    state: str | None = None


@dataclass(frozen=True, slots=True)
class Snapshot:
    """Everything one frame shows, with ages already computed (seconds)."""

    vehicle_id: str = DEFAULT_VEHICLE_ID
    endpoint: str = DEFAULT_ENDPOINT
    telemetry: Mapping[str, Any] | None = None
    telemetry_age_s: float | None = None
    cross_track_history_m: tuple[float, ...] = ()
    events: tuple[tuple[float, Mapping[str, Any]], ...] = ()   # (wall time, event), oldest first
    daemon_alive: bool | None = None                           # None: never heard of
    daemon_change_age_s: float | None = None
    ground_alive: bool | None = None
    ground_key: str = ""
    prompt: str = ""           # a pending confirmation, e.g. "land? y/n"
    message: str = ""          # the last command's outcome
    # every daemon found behind the router (the fleet view), in order; empty: one daemon
    fleet: tuple[FleetEntry, ...] = ()


@dataclass(slots=True)
class DashboardModel:
    """What the dashboard has heard. Call its methods from the event loop only."""

    vehicle_id: str = DEFAULT_VEHICLE_ID
    endpoint: str = DEFAULT_ENDPOINT
    ground_key: str = ""
    telemetry: dict[str, Any] | None = None
    telemetry_at_s: float | None = None   # monotonic
    history: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=HISTORY_LEN)
    )
    events: collections.deque[tuple[float, dict[str, Any]]] = field(
        default_factory=lambda: collections.deque(maxlen=EVENTS_KEPT)
    )
    daemon_alive: bool | None = None
    daemon_changed_at_s: float | None = None
    ground_alive: bool | None = None
    pending_verb: str | None = None
    message: str = ""

    def on_telemetry(self, sample: dict[str, Any], now_s: float) -> None:
        self.telemetry = sample
        self.telemetry_at_s = now_s
        if self.daemon_alive is None:
            # telemetry is proof of life even before the liveliness history arrives
            self.daemon_alive = True
            self.daemon_changed_at_s = now_s

    def on_frame(self, now_s: float) -> None:
        """Once per frame: sample the cross-track error for the sparkline."""
        if self.telemetry is None or self.telemetry_at_s is None:
            return
        if now_s - self.telemetry_at_s > TELEMETRY_STALE_S:
            return
        ct = as_number(self.telemetry.get("cross_track"))
        if ct is not None:
            self.history.append(abs(ct))

    def on_event(self, event: dict[str, Any], wall_s: float) -> None:
        """``wall_s`` is when it arrived; the daemon's own stamp ``t`` wins when present."""
        stamp = as_number(event.get("t"))
        self.events.append((stamp if stamp is not None and stamp > 1e9 else wall_s, event))

    def on_daemon_alive(self, alive: bool, now_s: float) -> None:
        if alive != self.daemon_alive:
            text = "daemon lost" if not alive else (
                "daemon back" if self.daemon_alive is False else "daemon alive")
            self.daemon_alive = alive
            self.daemon_changed_at_s = now_s
            self.events.append((time.time(), {"kind": "link", "message": text}))
        if not alive:
            self.pending_verb = None

    def on_ground_alive(self, alive: bool) -> None:
        self.ground_alive = alive

    def on_key(self, key: str) -> str | None:
        """Handle one key press; returns a verb to send once the operator has confirmed."""
        if self.pending_verb is not None:
            verb = self.pending_verb
            if key in ("y", "Y"):
                self.pending_verb = None
                self.message = f"{verb}: sent, waiting for the daemon..."
                return verb
            self.pending_verb = None
            self.message = f"{verb}: cancelled"
            return None
        asked = VERBS.get(key.lower())
        if asked is not None:
            self.pending_verb = asked
            self.message = ""
        return None

    def on_reply(self, verb: str, reply: dict[str, Any] | None, error: str = "") -> None:
        if reply is None:
            self.message = f"{verb}: {error or 'no reply'}"
        elif reply.get("ok"):
            state = reply.get("state")
            self.message = f"{verb}: ok" + (f" (state {state})" if state else "")
        else:
            self.message = f"{verb}: refused: {reply.get('error', 'no reason given')}"

    def snapshot(self, now_s: float) -> Snapshot:
        age = None if self.telemetry_at_s is None else max(0.0, now_s - self.telemetry_at_s)
        change = None if self.daemon_changed_at_s is None else now_s - self.daemon_changed_at_s
        return Snapshot(
            vehicle_id=self.vehicle_id,
            endpoint=self.endpoint,
            telemetry=dict(self.telemetry) if self.telemetry is not None else None,
            telemetry_age_s=age,
            cross_track_history_m=tuple(self.history),
            events=tuple(self.events),
            daemon_alive=self.daemon_alive,
            daemon_change_age_s=change,
            ground_alive=self.ground_alive,
            ground_key=self.ground_key,
            prompt=f"{self.pending_verb}? y/n" if self.pending_verb else "",
            message=self.message,
        )

