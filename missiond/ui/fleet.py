"""The dashboard's fleet: one ``DashboardModel`` per daemon and the one shown.

``missiond dashboard`` without ``--id`` watches every daemon's liveliness token
(``missiond/*/alive``) on one session, typically at a Zenoh router that client-mode daemons
dial; each daemon found gets its own model and link on that session, and Tab shows the next.
With ``--id`` the fleet is that one daemon and no fleet line is drawn (the view as before).
A daemon that goes away stays listed, as lost, until the dashboard quits.
"""

from __future__ import annotations

import asyncio
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from missiond.ui.link import COMMAND_TIMEOUT_S, ZenohLink
from missiond.ui.model import DashboardModel, FleetEntry, Snapshot
from missiond.wire.client import Client
from missiond.wire.contract import ground_token_key
from missiond.wire.session import call_on_loop

NEXT_KEY = "\t"  # Tab: show the next daemon


@dataclass(slots=True)
class FleetModel:
    """What the dashboard has heard of every daemon. Call its methods from the event loop.

    ``listed``: draw the fleet line and take Tab (a fleet found by liveliness); False for the
    single daemon named by ``--id``. ``ground_template``: the ground robot's token key with
    ``{id}`` for the vehicle id ("" to not watch it).
    """

    endpoint: str
    ground_template: str = ""
    listed: bool = True
    vehicles: dict[str, DashboardModel] = field(default_factory=dict)
    shown: str | None = None

    def add(self, vehicle_id: str) -> DashboardModel | None:
        """A model for a daemon not seen before (shown if it is the first); None if known."""
        if vehicle_id in self.vehicles:
            return None
        m = DashboardModel(vehicle_id=vehicle_id, endpoint=self.endpoint,
                           ground_key=self.ground_key(vehicle_id))
        self.vehicles[vehicle_id] = m
        if self.shown is None:
            self.shown = vehicle_id
        return m

    def ground_key(self, vehicle_id: str) -> str:
        return ground_token_key(self.ground_template, vehicle_id) if self.ground_template else ""

    def ids(self) -> list[str]:
        """The daemons in the order the fleet line lists them (by id)."""
        return sorted(self.vehicles)

    @property
    def current(self) -> DashboardModel | None:
        return None if self.shown is None else self.vehicles[self.shown]

    def show_next(self) -> None:
        ids = self.ids()
        if self.shown is not None and ids:
            self.shown = ids[(ids.index(self.shown) + 1) % len(ids)]

    def on_key(self, key: str) -> tuple[str, str] | None:
        """One key press: Tab shows the next daemon (cancelling a prompt on this one, so a
        ``y`` never lands on a daemon other than the one asked about); any other key goes
        to the shown daemon's model. Returns ``(vehicle_id, verb)`` to send once confirmed."""
        m = self.current
        if m is None:
            return None
        if key == NEXT_KEY and self.listed:
            if m.pending_verb is not None:
                m.on_key(key)
            self.show_next()
            return None
        verb = m.on_key(key)
        return None if verb is None else (m.vehicle_id, verb)

    def entries(self) -> tuple[FleetEntry, ...]:
        out = []
        for vid in self.ids():
            m = self.vehicles[vid]
            state = m.telemetry.get("state") if m.telemetry is not None else None
            out.append(FleetEntry(vid, m.daemon_alive, str(state) if state is not None else None))
        return tuple(out)

    def snapshot(self, now_s: float) -> Snapshot:
        """The shown daemon's frame (with the fleet line when ``listed``)."""
        m = self.current
        if m is None:  # nothing found yet
            return Snapshot(vehicle_id="*", endpoint=self.endpoint, fleet=())
        snap = m.snapshot(now_s)
        return replace(snap, fleet=self.entries()) if self.listed else snap


class FleetLink:
    """One session for the whole fleet: discovery by liveliness, then a ``ZenohLink`` per
    daemon on that session. Open, drain and command from the event loop's thread (commands
    block: run them in a worker thread)."""

    def __init__(self, connect: Sequence[str]) -> None:
        self.connect = list(connect)
        self._client: Client | None = None
        self._links: dict[str, ZenohLink] = {}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._model: FleetModel | None = None

    def open(self, loop: asyncio.AbstractEventLoop, model: FleetModel,
             vehicle_id: str | None = None) -> None:
        """Watch ``vehicle_id`` only, or (None) every daemon whose token appears."""
        self._loop, self._model = loop, model
        self._client = c = Client(connect=self.connect, retry_connect=True)
        if vehicle_id is not None:
            self._attach(vehicle_id)
        else:
            c.watch_fleet(lambda vid, alive: call_on_loop(loop, self._on_token, vid, alive))

    def _on_token(self, vehicle_id: str, alive: bool) -> None:
        # on the loop: a new daemon gets its link; a known one's link watches its own token
        if alive and self._model is not None and vehicle_id not in self._model.vehicles:
            self._attach(vehicle_id)

    def _attach(self, vehicle_id: str) -> None:
        assert self._model is not None and self._loop is not None and self._client is not None
        m = self._model.add(vehicle_id)
        if m is None:
            return
        link = ZenohLink(vehicle_id, self.connect, m.ground_key, client=self._client)
        link.open(self._loop, on_event=m.on_event, on_daemon_alive=m.on_daemon_alive,
                  on_ground_alive=m.on_ground_alive)
        self._links[vehicle_id] = link

    def drain_telemetry(self, now_s: float) -> None:
        """Hand every daemon's samples since the last call to its model; never blocks."""
        if self._model is None:
            return
        for vid, link in self._links.items():
            m = self._model.vehicles[vid]
            for sample in link.drain_telemetry():
                m.on_telemetry(sample, now_s)

    def command(self, vehicle_id: str, verb: str,
                timeout_s: float = COMMAND_TIMEOUT_S) -> dict[str, Any]:
        """Blocking query ``missiond/<vehicle_id>/cmd/<verb>``: run it in a worker thread.

        Raises ``TimeoutError`` when the daemon does not answer within ``timeout_s``.
        """
        link = self._links.get(vehicle_id)
        if link is None:
            raise RuntimeError(f"dashboard: command {verb!r} to {vehicle_id!r}, which is not "
                               f"in the fleet ({', '.join(self._links) or 'none found'})")
        return link.command(verb, timeout_s)

    def close(self) -> None:
        """Undeclare everything and close the one session; idempotent."""
        for link in self._links.values():
            link.close()
        self._links.clear()
        if self._client is not None:
            self._client.close()
            self._client = None
