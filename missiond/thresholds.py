"""The sensor and progress thresholds that the executor and the failsafe monitor both apply.

Defined once here: the executor stops commanding on a stale or frozen reading and gives up on a
waypoint after the same limits the failsafe monitor raises its faults on, and the daemon's
``failsafe.policy`` settings reach both (``FailsafePolicy.thresholds`` ->
``ExecutorConfig.thresholds``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class FlightThresholds:
    """Seconds on the readings' clock."""

    stale_after_s: float = 0.5  # newest reading older than this: stale
    stuck_after_s: float = 1.5  # (length, elevation, azimuth) unchanged this long while moving
    waypoint_timeout_s: float = 30.0  # the same waypoint this long while executing


DEFAULT_THRESHOLDS = FlightThresholds()
