"""What the Fotokite driver (``hal.fotokite``) keeps between lines: the ground station's
telemetry as last read (``GroundStationTelemetry``) and the reel's length steps
(``ReelSteps``). No I/O."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator

from hal import fotokite_protocol as fp
from hal._streams import ReadingFanout
from hal.types import Health, TetherReading


class GroundStationTelemetry:
    """The latest value of each telemetry kind, the tether readings ``!Pos`` lines make (the
    angles with the latest ``!GSStatus`` length, calibrated; ``STALE`` when that length is
    older than ``telemetry_timeout_s``) and ``stats``: lines by kind, ``malformed`` lines and
    ``overlong`` runs included."""

    def __init__(self, calibration: fp.Calibration, telemetry_timeout_s: float) -> None:
        self.cal = calibration
        self.telemetry_timeout_s = telemetry_timeout_s
        self.stats: dict[str, int] = {"lines": 0, "malformed": 0, "text": 0, "pos": 0}
        self.last_malformed: fp.Malformed | None = None
        self.gs_status: fp.GSStatus | None = None
        self.flight_status: fp.FlightStatus | None = None
        self.attitude: fp.Attitude | None = None
        self.gimbal: fp.Gimbal | None = None
        self.reading_t = -math.inf                # loop time of the last reading
        self.fresh_reading = asyncio.Event()      # a fresh !Pos reading (or link loss)
        self.any_line = asyncio.Event()           # any telemetry line (connect waits on it)
        self._gs_status_t = -math.inf
        self._splitter = fp.LineSplitter()
        self._fanout = ReadingFanout()

    def lines(self, data: bytes) -> list[bytes]:
        """The complete lines in ``data`` (bytes as read), an overlong run counted malformed."""
        before = self._splitter.overlong
        out = self._splitter.feed(data)
        self.stats["malformed"] += self._splitter.overlong - before
        return out

    def line(self, line: bytes, now: float) -> fp.Decoded:
        """Decode one line, keep its value and count it."""
        self.stats["lines"] += 1
        self.any_line.set()
        msg = fp.decode_telemetry(line)
        if isinstance(msg, fp.Malformed):
            self.stats["malformed"] += 1
            self.last_malformed = msg
        elif isinstance(msg, fp.Text):
            self.stats["text"] += 1
        elif isinstance(msg, fp.GSStatus):
            self.gs_status = msg
            self._gs_status_t = now
        elif isinstance(msg, fp.FlightStatus):
            self.flight_status = msg
        elif isinstance(msg, fp.Attitude):
            self.attitude = msg
        elif isinstance(msg, fp.Gimbal):
            self.gimbal = msg
        elif isinstance(msg, fp.Pos):
            self.stats["pos"] += 1
        return msg

    def reading(self, pos: fp.Pos, now: float) -> TetherReading | None:
        """The reading ``pos`` makes, published (None before the first ``!GSStatus``: no
        length yet)."""
        if self.gs_status is None:
            return None
        self.reading_t = now
        r = TetherReading(
            t_s=now,
            tether_length_m=self.cal.length_m(self.gs_status.tether_length_counts),
            elevation_rad=self.cal.elevation_rad(pos.elevation_rad),
            azimuth_rad=self.cal.azimuth_rad(pos.azimuth_rad),
            health=self._health(now),
        )
        self._fanout.publish(r)
        self.fresh_reading.set()
        return r

    def _health(self, now: float) -> Health:
        h = Health.OK
        if now - self._gs_status_t > self.telemetry_timeout_s:
            h |= Health.STALE  # the length is old even though the angles are fresh
        fs = self.flight_status
        if fs is not None:
            flags = fs.flags
            if flags & (fp.FlightFlag.LOW_BATT | fp.FlightFlag.CRIT_LOW_BATT):
                h |= Health.LOW_BATTERY
            if flags & fp.FlightFlag.NO_TETHER_DETECTED:
                h |= Health.NO_TETHER
            emergency = fs.flight_mode == fp.FlightMode.EMERGENCY_LAND
            if flags & fp.FlightFlag.EMERGENCY_LAND or emergency:
                h |= Health.EMERGENCY_LAND
        return h

    def link_lost(self, now: float) -> None:
        """The latest reading again, stamped ``now`` and flagged ``LINK_LOST``; wakes the
        waiters."""
        self._fanout.publish_link_lost(now)
        self.fresh_reading.set()
        self.any_line.set()

    def flight_mode(self) -> int:
        fs = self.flight_status
        return fs.flight_mode if fs is not None else fp.NO_FLIGHT_MODE

    def latest(self) -> TetherReading | None:
        return self._fanout.latest

    def readings(self) -> AsyncIterator[TetherReading]:
        return self._fanout.subscribe()


class ReelSteps:
    """Reel rates as ``Pos`` length steps in encoder counts: over the time since the previous
    rate command, the sub-count remainder carried so slow reel rates still move the reel."""

    def __init__(self) -> None:
        self._residual_counts = 0.0
        self._last_rates_t: float | None = None

    def interval_s(self, now: float) -> float:
        """Seconds since the previous rate command (0.1 s for the first, at most 0.25 s)."""
        last, self._last_rates_t = self._last_rates_t, now
        return 0.1 if last is None else min(0.25, max(0.0, now - last))

    def restart(self) -> None:
        """The next rate command is a first one (after a hold)."""
        self._last_rates_t = None

    def step(self, length_delta_m: float, m_per_tick: float, max_counts: int) -> int:
        """The step for ``length_delta_m``, clamped to ``max_counts``."""
        counts = length_delta_m / m_per_tick + self._residual_counts
        step = max(-max_counts, min(max_counts, round(counts)))
        self._residual_counts = (counts - step) if abs(counts) < 1.0 else 0.0
        return step
