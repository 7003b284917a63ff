"""What the failsafe monitor is shown: the daemon's view of its links and readings, per tick.

The monitor (``missiond.daemon.failsafe``) is pure; this is the bookkeeping that turns what
the daemon sees (readings whose time stamps change or not, a ``LinkLost`` from the vehicle,
the ground robot's liveliness token, the executor's verdicts, the estimated tether cutting
an obstacle) into one ``Observation``. Times on the monotonic clock: a reading counts as fresh
when its time stamp changes, whatever clock the backend stamps with.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

from hal.types import Health, TetherReading
from missiond.daemon.events import Phase
from missiond.daemon.failsafe import FailsafePolicy, Observation
from missiond.daemon.flight import Flight
from planners.tether_checks import tether_penetration_m

log = logging.getLogger("missiond.daemon")

# the estimated tether must cut obstacles this long before it counts as a contact slip
SLIP_PERSIST_S = 3.0


class Senses:
    """Link and freshness bookkeeping for the failsafe monitor (module docstring)."""

    def __init__(self, policy: FailsafePolicy, ground_token_key: str) -> None:
        self._policy = policy
        self._ground_key = ground_token_key
        self._link_lost_at: float | None = None
        self._ground_seen = False
        self._ground_alive = True
        self._last_change_s = time.monotonic()  # when a fresh reading last arrived
        self._last_t: float | None = None  # its time stamp
        self._fresh_seen = False
        self._penetrating_since: float | None = None
        # the executor sent a motion command this tick (stuck values only count then)
        self.commanding = False

    def link_lost(self) -> None:
        """A vehicle command raised ``LinkLost``: the link is down until fresh readings."""
        self._link_lost_at = time.monotonic()

    def ground_link(self, alive: bool) -> None:
        """The ground robot's liveliness token appeared or went (the bus's callback); gone
        only counts once it was seen."""
        if alive:
            self._ground_seen = True
            self._ground_alive = True
            log.info("ground link: token %s present", self._ground_key)
        elif self._ground_seen:
            self._ground_alive = False
            log.warning("ground link: token %s gone", self._ground_key)

    def see(self, reading: TetherReading | None, now_s: float) -> None:
        """The newest reading at ``now_s``: fresh when its time stamp changed and it is
        neither stale nor a dropout."""
        if reading is None or reading.t_s == self._last_t:
            return
        self._last_t = reading.t_s
        if not reading.health & (Health.STALE | Health.DROPOUT):
            self._last_change_s = now_s
            self._fresh_seen = True

    def observation(self, flight: Flight, now_s: float) -> Observation:
        """The monitor's input for this tick."""
        if self._link_lost_at is not None and self._last_change_s > self._link_lost_at:
            self._link_lost_at = None  # fresh readings again after a LinkLost
        reading, mission, core = flight.reading(), flight.mission, flight.core
        seen = (replace(reading, t_s=self._last_change_s)
                if reading is not None and self._fresh_seen else None)
        if seen is not None and core is not None and "stuck" in core.snapshot().health:
            # the executor's verdict: it stops commanding motion (a quiet hold) once readings
            # freeze, so the monitor's frozen-while-moving check alone would never fire
            seen = replace(seen, health=seen.health | Health.STUCK)
        return Observation(
            airborne=flight.airborne,
            reading=seen,
            commanding_motion=self.commanding,
            vehicle_link_ok=self._link_lost_at is None,
            ground_robot_alive=self._ground_alive,
            max_tether_length_m=mission.max_tether_length_m if mission else math.inf,
            contact_disagreement_m=self._contact_disagreement_m(flight, now_s),
            executing=flight.state.phase is Phase.EXECUTING and flight.following,
            waypoint_index=core.index if core is not None else -1,
            collision=flight.collision,
        )

    def _contact_disagreement_m(self, flight: Flight, now_s: float) -> float:
        """How much of the estimated tether (reel -> contacts -> UAV) cuts through obstacles
        (``tether_penetration_m``): a contact that slipped, or formed unnoticed. While the
        tether wraps an edge the estimate lags the push of the new contact by a few tenths
        of a second (0.52 m measured on the studio shaft), so a penetration only counts once
        it has lasted ``SLIP_PERSIST_S``. Zero while nothing is flown."""
        core, mission = flight.core, flight.mission
        pos = flight.position_or_none()
        if core is None or mission is None or pos is None or not flight.airborne:
            self._penetrating_since = None
            return 0.0
        depth = tether_penetration_m(mission.obstacles, core.stack, pos)
        if depth <= self._policy.contact_slip_m:
            self._penetrating_since = None
            return 0.0
        if self._penetrating_since is None:
            self._penetrating_since = now_s
        return depth if now_s - self._penetrating_since >= SLIP_PERSIST_S else 0.0


__all__ = ["SLIP_PERSIST_S", "Senses"]
