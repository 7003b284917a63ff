"""The daemon's runtime parts: its life (ready, stop), its tasks, and the vehicle it builds.

Small objects the service (``missiond.daemon.service``) composes: ``Life`` says whether the
daemon serves and why it stops, ``Tasks`` owns every task it spawned (one vehicle action at a
time; all cancelled at exit), ``Vehicles`` builds the vehicle for a mission and knows what the
current one was built for; ``closing`` runs one step of the shutdown and logs its failure;
``warn_if_unauthenticated`` says at start-up when anyone on the network can command it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from typing import Any

from hal.vehicle import Vehicle
from missiond.backends import make_vehicle
from missiond.config import DaemonConfig, VehicleConfig
from missiond.daemon import events as evt
from missiond.daemon.events import Phase, PlanPurpose
from missiond.daemon.flight import Flight, Point
from missiond.mission import Mission
from missiond.wire.session import daemon_session_config
from missiond.zenoh_configs import unauthenticated_warning

log = logging.getLogger("missiond.daemon")

VehicleFactory = Callable[..., Vehicle]


@dataclass(slots=True)
class Life:
    """Start-up and stop: ``ready`` once serving; ``stop`` with its ``reason``."""

    autostart_pending: bool
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    stop: asyncio.Event = field(default_factory=asyncio.Event)
    reason: str = ""


class Tasks:
    """The daemon's tasks: failures logged, all cancelled at exit; one vehicle action
    (take-off, land) at a time."""

    def __init__(self) -> None:
        self._running: set[asyncio.Task[Any]] = set()
        self._action: asyncio.Task[None] | None = None

    def spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[Any]:
        task = asyncio.get_running_loop().create_task(coro, name=f"missiond-{name}")
        self._running.add(task)
        task.add_done_callback(self._done)
        return task

    def action(self, name: str, coro: Coroutine[Any, Any, None]) -> None:
        self.cancel_action()
        self._action = self.spawn(coro, name)

    def cancel_action(self) -> None:
        if self._action is not None and not self._action.done():
            self._action.cancel()
        self._action = None

    async def cancel_all(self) -> None:
        tasks = list(self._running)
        for t in tasks:
            t.cancel()
        for t in tasks:  # a failure was logged when the task ended
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t

    def _done(self, task: asyncio.Task[Any]) -> None:
        self._running.discard(task)
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None:
            log.error("task %s failed: %s: %s", task.get_name(), type(exc).__name__, exc,
                      exc_info=exc)


class Vehicles:
    """Builds the vehicle for a mission (the simulated world is built from the mission's
    map, reel and vehicle radius) and remembers what the current one was built for."""

    def __init__(self, cfg: VehicleConfig, factory: VehicleFactory | None) -> None:
        self._cfg = cfg
        self._factory = factory
        self._built_for: tuple[Any, ...] | None = None

    def make(self, mission: Mission, resume_at: Point | None,
             resume_contacts: tuple[Point, ...] = ()) -> Vehicle:
        self._built_for = self._key(mission)
        if self._factory is not None:
            return self._factory(self._cfg, mission, resume_at_m=resume_at)
        return make_vehicle(self._cfg, mission, resume_at_m=resume_at,
                            resume_contacts_m=resume_contacts)

    def built_for(self, mission: Mission) -> bool:
        return self._key(mission) == self._built_for

    def now_for(self, mission: Mission) -> None:
        """The current vehicle's world was given ``mission``'s map (a ``map`` command)."""
        self._built_for = self._key(mission)

    def _key(self, mission: Mission) -> tuple[Any, ...]:
        """What the simulated world is built from: the map, where the reel is and how much
        it holds (the mission's tether.max_length unless vehicle.reel_length_m or the sim
        settings name one) and the vehicle radius."""
        v = self._cfg
        reel = (v.reel_length_m if v.reel_length_m is not None
                else v.settings.get("reel_length_m", mission.max_tether_length_m))
        return (mission.obstacles.digest(), tuple(mission.tether_origin_m), reel,
                mission.vehicle_radius_m)


def closing(what: str, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    """One step of the shutdown: run it, log (and survive) its failure."""
    try:
        fn(*args, **kwargs)
    except Exception as exc:
        log.error("stop: closing the %s failed: %s: %s", what, type(exc).__name__, exc)


def warn_if_unauthenticated(cfg: DaemonConfig) -> str | None:
    """Log, once at start-up, that commands (and the ground-robot token the failsafe watches)
    are unauthenticated on this session config (the default one is: docs/security.md's
    threat model); the line, or None with mutual TLS and access control."""
    z = cfg.zenoh
    line = unauthenticated_warning(daemon_session_config(z), (*z.listen, *z.connect),
                                   cfg.ground_token_key)
    if line is not None:
        log.warning("%s", line)
    return line


__all__ = ["Life", "Tasks", "VehicleFactory", "Vehicles", "closing", "warn_if_unauthenticated"]


# SIGTERM while flying with on_sigterm=land: the retrace to a straight tether gets this long
# (a retrace that stalls, or takes longer, lands at once), so that retrace and landing fit
# systemd's TimeoutStopSec (90 s)
SIGTERM_RETRACE_S = 20.0


async def await_landing(flight: Flight, feed: Callable[[evt.Event], object], reason: str,
                        land_s: float) -> None:
    """Wait (bounded) until the vehicle is down before exiting: the retrace to a straight
    tether gets ``SIGTERM_RETRACE_S`` (a retrace that stalls, or takes longer, lands at
    once), the landing itself ``land_s``."""
    retrace_until = time.monotonic() + SIGTERM_RETRACE_S
    land_deadline: float | None = None
    while flight.airborne:
        now = time.monotonic()
        st = flight.state
        if st.phase in (Phase.LANDING, Phase.ABORTING):
            if land_deadline is None:
                land_deadline = now + land_s
            elif now > land_deadline:
                log.error("stop: vehicle not landed within %.0f s; exiting holding", land_s)
                return
        else:
            retracing = st.phase is Phase.RETURNING or (
                st.phase is Phase.FAILSAFE and st.planning is PlanPurpose.RETURN)
            if not retracing or now > retrace_until:
                why = (f"no retrace within {SIGTERM_RETRACE_S:g} s" if retracing
                       else f"the retrace stopped ({st.phase.value})")
                feed(evt.LandRequested(f"{reason}: {why}; landing before exit",
                                       emergency=True))
        await asyncio.sleep(0.05)  # the vehicle's state, polled: nothing signals it
