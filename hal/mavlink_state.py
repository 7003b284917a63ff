"""What a MAVLink vehicle last said, as ``hal.mavlink_link.MavlinkLink`` keeps it: the
autopilot's heartbeat and status (``AutopilotReport``) and the tether readings made of the
reel's ``WINCH_STATUS`` and the ``TETH_EL`` / ``TETH_AZ`` ``NAMED_VALUE_FLOAT`` pairs
(``TetherStream``; the conventions of ``hal.mavlink_conventions``)."""

from __future__ import annotations

import asyncio
import collections
import math
from collections.abc import AsyncIterator
from typing import Any

from hal._streams import ReadingFanout
from hal.mavlink_conventions import NAME_AZIMUTH, NAME_ELEVATION, M
from hal.types import FlightPhase, Health, TetherReading


def text_field(value: str | bytes) -> str:
    """A MAVLink char[] field as text, without its NUL padding."""
    text = value if isinstance(value, str) else value.decode(errors="replace")
    return text.rstrip("\x00")


class AutopilotReport:
    """The autopilot's last heartbeat (its mode, armed or not), landed state and local
    position, and its recent ``STATUSTEXT`` lines: the reasons it gives for a refusal."""

    def __init__(self) -> None:
        self.heartbeat: Any = None
        self.heartbeat_t = -math.inf
        self.heard = asyncio.Event()  # set on each heartbeat (and when the link goes)
        self.statustexts: collections.deque[tuple[float, str]] = collections.deque(maxlen=32)
        self.local_position: Any = None
        self.landed_state = M.MAV_LANDED_STATE_UNDEFINED
        self.gimbal_status: Any = None  # the newest GIMBAL_DEVICE_ATTITUDE_STATUS

    def beat(self, msg: Any, now: float) -> None:
        self.heartbeat = msg
        self.heartbeat_t = now
        self.heard.set()

    def statustext(self, msg: Any, now: float) -> None:
        self.statustexts.append((now, text_field(msg.text)))

    def reason_since(self, t0: float) -> str:
        """The last ``STATUSTEXT`` since ``t0`` (50 ms of slack), or ``""``."""
        texts = [t for (ts, t) in self.statustexts if ts >= t0 - 0.05]
        return texts[-1] if texts else ""

    def custom_mode(self) -> int:
        return int(self.heartbeat.custom_mode) if self.heartbeat is not None else -1

    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def in_air(self) -> bool:
        return bool(self.landed_state == M.MAV_LANDED_STATE_IN_AIR)

    def landed_phase(self) -> FlightPhase:
        """The phase a vehicle found on connect is in: FLYING when in the air."""
        return FlightPhase.FLYING if self.in_air() else FlightPhase.ON_GROUND


class TetherStream:
    """A reading on each ``TETH_AZ`` whose ``TETH_EL`` came with the same ``time_boot_ms``,
    with the latest ``WINCH_STATUS`` length: ``DROPOUT`` when unknown or the winch is not
    healthy, ``STALE`` when older than ``telemetry_timeout_s``."""

    def __init__(self, telemetry_timeout_s: float) -> None:
        self.telemetry_timeout_s = telemetry_timeout_s
        self.winch: Any = None
        self._last_winch_t = -math.inf
        self._elevation: tuple[int, float] | None = None
        self._fanout = ReadingFanout()
        self.changed = asyncio.Event()  # set on each reading (and when the link goes)

    def winch_status(self, msg: Any, now: float) -> None:
        self.winch = msg
        self._last_winch_t = now

    def named_value(self, msg: Any, now: float, *, link_lost: bool) -> None:
        name = text_field(msg.name)
        if name == NAME_ELEVATION:
            self._elevation = (msg.time_boot_ms, float(msg.value))
        elif name == NAME_AZIMUTH:
            el = self._elevation
            if el is not None and el[0] == msg.time_boot_ms:
                self._sample(el[1], float(msg.value), now, link_lost)

    def _sample(self, elevation_rad: float, azimuth_rad: float, now: float,
                link_lost: bool) -> None:
        h = Health.OK
        w = self.winch
        length = float(w.line_length) if w is not None else math.nan
        if not math.isfinite(length):
            h |= Health.DROPOUT
        elif now - self._last_winch_t > self.telemetry_timeout_s:
            h |= Health.STALE
        if w is not None and not (w.status & M.MAV_WINCH_STATUS_HEALTHY):
            h |= Health.DROPOUT
        if link_lost:
            h |= Health.LINK_LOST
        self._fanout.publish(TetherReading(now, length, elevation_rad, azimuth_rad, h))
        self.changed.set()

    def link_lost(self, now: float) -> None:
        """The latest reading again, stamped ``now`` and flagged ``LINK_LOST``."""
        self._fanout.publish_link_lost(now)
        self.changed.set()

    def latest(self) -> TetherReading | None:
        return self._fanout.latest

    def readings(self) -> AsyncIterator[TetherReading]:
        return self._fanout.subscribe()
