"""What the daemon tells the world: telemetry samples, ``status`` replies, events, and systemd.

Builders read the ``Flight`` and return JSON-ready dicts (no NaN); ``Events`` numbers what goes
on ``missiond/<id>/events``; ``Systemd`` throttles ``STATUS=`` and pets the watchdog.
"""

from __future__ import annotations

import asyncio
import collections
import itertools
import logging
import math
import time
from collections.abc import Awaitable, Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.types import Health
from missiond.daemon.failsafe import Fault
from missiond.daemon.flight import Flight
from missiond.daemon.sdnotify import Notifier, watchdog_period_s
from missiond.executor.path import cross_track_m
from missiond.wire.daemon_bus import DaemonBus
from planners.kinematics import static_tether_length_m

log = logging.getLogger("missiond.daemon")

_DEFAULT_WINDOW_TICKS = 1200
# no WATCHDOG=1 while this many control ticks in a row have failed
MAX_TICK_ERRORS = 5


@dataclass(slots=True)
class LoopStats:
    """Control-loop timing: (tick number, period between tick starts in s, tick duration in s)
    for the last ``maxlen`` ticks (10 minutes at 20 Hz)."""

    samples: collections.deque[tuple[int, float, float]] = field(
        default_factory=lambda: collections.deque(maxlen=12000)
    )
    ticks: int = 0
    overruns: int = 0
    errors: int = 0
    errors_in_a_row: int = 0

    def summary(self, period_s: float, since_tick: int = 0) -> dict[str, Any]:
        """Percentiles over the retained ticks numbered above ``since_tick`` (with 0: the last
        minute at 20 Hz, so that a status reply stays cheap)."""
        limit = len(self.samples) if since_tick > 0 else _DEFAULT_WINDOW_TICKS
        rows = []
        for n, p, d in itertools.islice(reversed(self.samples), limit):
            if n <= since_tick:
                break
            rows.append((p, d))
        out: dict[str, Any] = {"ticks": self.ticks, "overruns": self.overruns,
                               "errors": self.errors, "period_ms": period_s * 1e3,
                               "since_tick": since_tick, "samples": len(rows)}
        if rows:
            arr = np.asarray(rows, dtype=np.float64)
            per, dur = arr[:, 0], arr[:, 1]
            jitter = np.abs(per - period_s)
            out.update(
                period_ms_p50=round(float(np.percentile(per, 50)) * 1e3, 3),
                jitter_ms_p50=round(float(np.percentile(jitter, 50)) * 1e3, 3),
                jitter_ms_p99=round(float(np.percentile(jitter, 99)) * 1e3, 3),
                jitter_ms_max=round(float(jitter.max()) * 1e3, 3),
                tick_ms_p99=round(float(np.percentile(dur, 99)) * 1e3, 3),
            )
        return out


def telemetry_sample(vehicle_id: str, flight: Flight, active: Iterable[Fault]) -> dict[str, Any]:
    """The telemetry sample (also the core of ``status``); ``active``: the monitor's faults
    whose condition holds now. JSON-ready, no NaN."""
    core, state, vehicle = flight.core, flight.state, flight.vehicle
    reading = flight.reading()
    rd = ({"r": reading.tether_length_m, "elevation": reading.elevation_rad,
           "azimuth": reading.azimuth_rad} if reading is not None else None)
    contacts = flight.contacts()
    pos = flight.position_or_none()
    if core is not None:
        snap = core.snapshot()
        sp: dict[str, Any] | None = dict(snap.setpoint) if flight.following else None
        wi, wc = snap.waypoint_index, snap.waypoint_count
        xt = snap.cross_track_m if pos is not None else None
        health = [h for h in snap.health if h != "ok"]
        executor_state = snap.state
    else:
        sp, wi, wc, xt, health, executor_state = None, 0, 0, None, [], None
        if pos is not None and flight.plan is not None:
            xt = cross_track_m(np.asarray(pos), flight.plan.waypoints_m)
    if reading is not None:
        health += [m.name.lower() for m in Health
                   if m.value and m.name and (reading.health & m) == m
                   and m.name.lower() not in health]
    health += [f.cause_name for f in active if f.cause_name not in health]
    if flight.collision is not None and "collision" not in health:
        health.append("collision")  # terminal: stays until a new mission or plan
    if sp is None and rd is not None:
        sp = dict(rd) if flight.airborne else None
    return finite({
        "t": time.time(),
        "id": vehicle_id,
        "state": state.phase.value,
        "reason": state.reason,
        "waypoint_index": wi,
        "waypoint_count": wc,
        "position": list(pos) if pos is not None else None,
        "setpoint": sp,
        "reading": rd,
        "contacts": [list(c) for c in contacts],
        "static_length": static_tether_length_m(contacts),
        "cross_track": xt,
        "health": health or ["ok"],
        "planning": state.planning.value if state.planning else None,
        "failsafe": sorted(c.cause_name for c in state.failsafe_causes),
        "executor": executor_state,
        "vehicle_phase": vehicle.phase().value if vehicle is not None else None,
        "map_digest": flight.mission.map_digest if flight.mission is not None else None,
        "tether_origin": list(origin) if (origin := flight.tether_origin()) else None,
    })


def status_body(sample: dict[str, Any], flight: Flight, **more: Any) -> dict[str, Any]:
    """The ``status`` reply: the telemetry ``sample``, the mission, the plan, the reel and
    ``more`` (loop timing, dropped telemetry, journal sequence)."""
    body = dict(sample)
    m, plan, vehicle = flight.mission, flight.plan, flight.vehicle
    body["mission"] = None if m is None else {
        "name": m.name, "source": m.source, "map": m.obstacles.name,
        "tether_origin": list(m.tether_origin_m), "max_tether_length": m.max_tether_length_m,
        "acceptance_radius": m.acceptance_radius_m,
        "start": list(m.start_m), "goals": [list(g) for g in m.goals_m],
        "bounds": [list(map(float, m.obstacles.origin_m)),
                   list(map(float, m.obstacles.max_m))],
    }
    body["plan"] = None if plan is None else {
        "purpose": flight.plan_purpose.value if flight.plan_purpose else None,
        "waypoint_count": len(plan.waypoints_m),
        "goal_indices": list(plan.goal_indices),
        "max_contact_depth": plan.max_contact_depth(),
    }
    body["reel_length"] = vehicle.reel_length_m() if vehicle is not None else None
    body["has_mission"] = flight.state.has_mission
    body["has_plan"] = flight.state.has_plan
    body.update(more)
    return finite(body)


def status_line(flight: Flight) -> str:
    """One line for systemd's ``STATUS=`` and the log."""
    s = flight.state
    parts = [s.phase.value]
    if flight.mission is not None:
        parts.append(f"mission {flight.mission.name}")
    if flight.core is not None:
        parts.append(f"waypoint {flight.core.index}/{len(flight.core.waypoints)}")
        parts.append(f"contacts {len(flight.core.stack) - 1}")
    if s.planning:
        parts.append(f"planning {s.planning.value}")
    if s.failsafe_causes:
        parts.append("failsafe " + ",".join(sorted(c.cause_name for c in s.failsafe_causes)))
    return ", ".join(parts)


class Events:
    """Numbers and stamps what is published on ``missiond/<id>/events``."""

    def __init__(self, bus: DaemonBus, phase: Callable[[], str]) -> None:
        self._bus = bus
        self._phase = phase
        self._seq = 0

    def publish(self, body: dict[str, Any]) -> None:
        self._seq += 1
        self._bus.publish_event({"t": time.time(), "seq": self._seq, "state": self._phase(),
                                 **body})

    def warning(self, text: str) -> None:
        self.publish({"kind": "warning", "text": text})


class Systemd:
    """``STATUS=`` at most once a second (at once when forced) and ``WATCHDOG=1`` while the
    control loop is healthy."""

    def __init__(self, notifier: Notifier) -> None:
        self.notifier = notifier
        self.watchdog_period_s = watchdog_period_s() if notifier.enabled else None
        self._watchdog_due = 0.0
        self._status_text = ""
        self._status_sent = 0.0

    def status(self, text: Callable[[], str], *, force: bool = False) -> None:
        if not self.notifier.enabled:
            return
        now = time.monotonic()
        if not force and now - self._status_sent < 1.0:
            return
        line = text()
        if line != self._status_text or force:
            self._status_text = line
            self._status_sent = now
            self.notifier.status(line)

    def pet_watchdog(self, now: float, errors_in_a_row: int) -> None:
        """Called by the control loop after each tick: WATCHDOG=1 when due and healthy, so a
        stuck or failing loop (or a blocked event loop) stops the pings and systemd restarts
        the service."""
        if self.watchdog_period_s is None or now < self._watchdog_due:
            return
        self._watchdog_due = now + self.watchdog_period_s
        if errors_in_a_row < MAX_TICK_ERRORS:
            self.notifier.watchdog()
        else:
            log.error("watchdog: control loop failing (%d ticks in a row); not petting",
                      errors_in_a_row)


async def telemetry_loop(sinks: Sequence[Callable[[dict[str, Any]], None]],
                         sample: Callable[[], dict[str, Any]], rate_hz: float) -> None:
    """Hand ``sample()`` to each of ``sinks`` (the bus, the ROS 2 node) at ``rate_hz`` until
    cancelled; a failing sample or sink is logged (1st, 2nd, 4th, ... in a row) and skipped."""
    loop = asyncio.get_running_loop()
    period = 1.0 / rate_hz
    next_t = loop.time()
    failures = 0
    while True:
        try:
            body = sample()
            for publish in sinks:
                publish(body)
            failures = 0
        except Exception as exc:
            failures += 1
            if worth_logging(failures):
                log.exception("telemetry: sample failed (%d in a row): %s", failures, exc)
        next_t += period
        now = loop.time()
        if next_t < now:
            next_t = now + period
        await asyncio.sleep(next_t - now)


async def run_ticks(tick: Callable[[], Awaitable[None]], period_s: float, stats: LoopStats,
                    pet_watchdog: Callable[[float, int], None]) -> None:
    """Run ``tick`` every ``period_s`` on the loop's clock, for ever: a failing tick is
    counted and logged (1, 2, 4, ... in a row, not 20 a second) and the next one runs; an
    overrun skips the missed ticks instead of bursting; each tick's timing goes to ``stats``
    and the watchdog is petted after it (``Systemd.pet_watchdog``)."""
    loop = asyncio.get_running_loop()
    next_t = loop.time()
    last_start: float | None = None
    while True:
        start = loop.time()
        try:
            await tick()
            stats.errors_in_a_row = 0
        except Exception as exc:
            stats.errors += 1
            stats.errors_in_a_row += 1
            if worth_logging(stats.errors_in_a_row):
                log.exception("control: tick failed (%d in a row): %s",
                              stats.errors_in_a_row, exc)
        end = loop.time()
        stats.ticks += 1
        if last_start is not None:
            stats.samples.append((stats.ticks, start - last_start, end - start))
        last_start = start
        pet_watchdog(end, stats.errors_in_a_row)
        next_t += period_s
        if next_t < end:
            stats.overruns += 1
            next_t = end + period_s
        await asyncio.sleep(next_t - loop.time())


def worth_logging(n: int) -> bool:
    """Log the 1st, 2nd, 4th, 8th, ... failure in a row."""
    return n > 0 and n & (n - 1) == 0


def finite(obj: Any) -> Any:
    """Replace NaN and infinities by None (JSON has neither)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    if isinstance(obj, np.floating):
        return finite(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


__all__ = ["MAX_TICK_ERRORS", "Events", "LoopStats", "Systemd", "finite", "status_body",
           "run_ticks", "status_line", "telemetry_loop", "telemetry_sample",
           "worth_logging"]
