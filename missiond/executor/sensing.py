"""The executor's reading filter: which readings it flies on, and why it holds on the others."""

from __future__ import annotations

from hal.types import Health, TetherReading
from missiond.executor.config import ExecutorConfig

_BAD_HEALTH = Health.DROPOUT | Health.STUCK | Health.STALE | Health.LINK_LOST


class ReadingFilter:
    """Rejects stale, flagged, stuck and encoder-spike readings; ``health`` says why the last
    one was rejected (``Health.OK``: accepted). Frozen values count as stuck only while the
    executor commands motion (a hovering UAV's readings may well repeat)."""

    def __init__(self, config: ExecutorConfig) -> None:
        self.config = config
        self.health = Health.OK
        self.last_reading: TetherReading | None = None
        self.stuck_since_s: float | None = None  # when the values froze while commanding
        self._last_values: tuple[float, float, float] | None = None

    def accept(self, reading: TetherReading | None, now_s: float,
               commanding: bool) -> TetherReading | None:
        """``reading`` when the executor may fly on it, else None (``health`` says why)."""
        cfg = self.config
        limits = cfg.thresholds
        self.health = Health.OK
        if reading is None:
            self.health |= Health.DROPOUT
            return None
        if now_s - reading.t_s > limits.stale_after_s:
            self.health |= Health.STALE
            return None
        if reading.health & _BAD_HEALTH:
            self.health |= reading.health
            return None
        last = self.last_reading
        if last is not None and reading.t_s > last.t_s:
            dt = reading.t_s - last.t_s
            jump = abs(reading.tether_length_m - last.tether_length_m)
            if jump > cfg.length_rate_max_m_s * dt + cfg.encoder_spike_m:
                self.health |= Health.ENCODER_SPIKE
                return None
        values = (reading.tether_length_m, reading.elevation_rad, reading.azimuth_rad)
        fresh = last is None or reading.t_s > last.t_s
        if fresh:
            if values == self._last_values and commanding:
                if self.stuck_since_s is None:
                    self.stuck_since_s = now_s
            elif values != self._last_values:
                self.stuck_since_s = None
            self._last_values = values
        self.last_reading = reading
        if self.stuck_since_s is not None and now_s - self.stuck_since_s > limits.stuck_after_s:
            self.health |= Health.STUCK
            return None
        return reading

    def frozen_longer_than(self, limit_s: float, now_s: float) -> bool:
        """The values have been frozen while commanding for more than ``limit_s``."""
        return self.stuck_since_s is not None and now_s - self.stuck_since_s > limit_s


def health_names(h: Health) -> tuple[str, ...]:
    if h == Health.OK:
        return ("ok",)
    return tuple(m.name.lower() for m in Health if m.value and (h & m) == m and m.name)


def health_text(h: Health) -> str:
    return ", ".join(health_names(h))
