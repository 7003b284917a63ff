"""The simulated world every test and experiment flies in: a point-mass tethered UAV, a reel
with an encoder, tether angle sensing at 10 Hz, and a physical tether (``hal.sim.tether``).

Deterministic under a seed (its own ``numpy.random.Generator``, no global RNG) and driven by
simulated time: ``world.step(dt_s)`` advances the clock, so it runs as fast as the CPU allows.

Error sources, each switchable through ``SimConfig``:
* rate limits and a first-order response (elevation 0.25 rad/s, azimuth 0.2 rad/s, reel speed);
* wind gusts (Ornstein-Uhlenbeck velocity disturbance);
* sensing: angle bias (drawn per seed), white noise, 0.01 rad quantisation, encoder ticks;
* sag: the sensed elevation reads low by the catenary end-angle of the free span (angle sensor
  at the lower end, reel or contact; ``angle_sensor_at_uav=True`` puts it at the UAV end, where
  the catenary is steeper than the chord and the elevation reads high instead)
  (``planners.kinematics.sag_elevation_error_rad``, tether weight and tension drawn per seed
  around the nominal values);
* contact points that form where the string really touches and slip along their edge.

Faults (``Fault``): sensor dropout, stale readings (old time stamp re-sent), stuck values,
encoder spikes.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hal.sim.tether import PhysicalTether
from hal.types import Health, TetherRates, TetherReading, TetherSetpoint
from planners.grid import Box, OccupancyGrid
from planners.kinematics import (
    cartesian_from_tether,
    sag_elevation_error_rad,
    tether_from_cartesian,
    wrap_angle_rad,
)

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float, float]


class FaultKind(enum.Enum):
    DROPOUT = "dropout"              # no readings at all
    STALE = "stale"                  # the last reading is re-sent with its old time stamp
    STUCK = "stuck"                  # values frozen, fresh time stamps
    ENCODER_SPIKE = "encoder_spike"  # the reel length jumps by ``magnitude`` metres


@dataclass(frozen=True, slots=True)
class Fault:
    kind: FaultKind
    start_s: float
    duration_s: float = 1.0
    magnitude: float = 2.0

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.start_s + self.duration_s


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Parameters of the simulated vehicle and its sensors (SI units, radians)."""

    tether_origin_m: Point = (0.0033, 0.0033, 0.0033)
    start_m: Point | None = None          # None: hover 0.7 m above the reel
    max_tether_length_m: float = 10.0
    physics_rate_hz: float = 100.0
    elevation_rate_max_rad_s: float = 0.25
    azimuth_rate_max_rad_s: float = 0.2
    reel_speed_max_m_s: float = 0.5
    response_time_s: float = 0.25
    min_elevation_rad: float = -0.3
    max_elevation_rad: float = 1.55
    gust_std_m_s: float = 0.03
    gust_time_s: float = 2.0
    sensor_rate_hz: float = 10.0
    angle_quantum_rad: float = 0.01
    angle_noise_rad: float = 0.004
    angle_bias_std_rad: float = 0.015
    encoder_tick_m: float = 0.001
    sag: bool = True
    angle_sensor_at_uav: bool = False
    tether_weight_n_per_m: float = 0.1
    tether_tension_n: float = 1.5
    sag_spread: float = 0.2               # per-seed relative spread of weight / tension
    contact_slip_std_m: float = 0.002     # per physics step, along the edge
    contact_slip_max_m: float = 0.1
    faults: tuple[Fault, ...] = ()


@dataclass(slots=True)
class _Sensor:
    last: TetherReading | None = None
    next_sample_s: float = 0.0
    spikes_done: set[int] = field(default_factory=set)


class SimWorld:
    """The simulated world. Not thread-safe; one owner drives ``step``.

    Commands: ``command_rates`` (what the Fotokite ground station takes) or
    ``command_setpoint`` (an onboard P regulator on the sensed values flies to it).
    """

    def __init__(
        self,
        grid: OccupancyGrid | None = None,
        *,
        config: SimConfig | None = None,
        seed: int = 0,
        boxes: tuple[Box, ...] | None = None,
    ) -> None:
        self.config = cfg = config or SimConfig()
        self.rng = np.random.default_rng(seed)
        self.grid = grid
        obstacle_boxes = boxes if boxes is not None else (grid.boxes if grid is not None else ())
        origin = np.asarray(cfg.tether_origin_m, dtype=np.float64)
        start = (
            np.asarray(cfg.start_m, dtype=np.float64)
            if cfg.start_m is not None
            else origin + np.array([0.0, 0.0, 0.7])
        )
        self.tether = PhysicalTether(cfg.tether_origin_m, obstacle_boxes, start)
        self.t_s = 0.0
        self._rates = np.zeros(3)        # actual (lagged) rates: length, elevation, azimuth
        self._rate_cmd = np.zeros(3)
        self._setpoint: TetherSetpoint | None = None
        self._gust = np.zeros(3)
        self._sensor = _Sensor(next_sample_s=1.0 / cfg.sensor_rate_hz)
        # per-seed sensor personality
        self.elevation_bias_rad = float(self.rng.normal(0.0, cfg.angle_bias_std_rad))
        self.azimuth_bias_rad = float(self.rng.normal(0.0, cfg.angle_bias_std_rad))
        spread = cfg.sag_spread
        self.tether_weight_n_per_m = cfg.tether_weight_n_per_m * float(
            1.0 + spread * self.rng.uniform(-1.0, 1.0)
        )
        self.tether_tension_n = cfg.tether_tension_n * float(
            1.0 + spread * self.rng.uniform(-1.0, 1.0)
        )
        self.readings_taken = 0

    # ------------------------------------------------------------ truth (for scoring, tests)

    @property
    def uav_m(self) -> FloatArray:
        return self.tether.uav_m

    def contact_points_m(self) -> list[FloatArray]:
        """The true contact stack (reel first)."""
        return self.tether.points()

    # ------------------------------------------------------------ commands

    def command_rates(self, rates: TetherRates) -> None:
        self._setpoint = None
        self._rate_cmd = np.array(
            [rates.length_rate_m_s, rates.elevation_rate_rad_s, rates.azimuth_rate_rad_s]
        )

    def command_setpoint(self, setpoint: TetherSetpoint) -> None:
        self._setpoint = setpoint

    def hold(self) -> None:
        self._setpoint = None
        self._rate_cmd = np.zeros(3)

    # ------------------------------------------------------------ time

    def step(self, dt_s: float) -> list[TetherReading]:
        """Advance simulated time by ``dt_s`` (in physics sub-steps); returns the readings the
        sensors produced meanwhile (10 Hz; none during a dropout)."""
        cfg = self.config
        h = 1.0 / cfg.physics_rate_hz
        out: list[TetherReading] = []
        end = self.t_s + dt_s - 1e-12
        while self.t_s < end:
            sub = min(h, end + 1e-12 - self.t_s)
            self._physics(sub)
            self.t_s += sub
            if self.t_s + 1e-9 >= self._sensor.next_sample_s:
                self._sensor.next_sample_s += 1.0 / cfg.sensor_rate_hz
                r = self._sample()
                if r is not None:
                    out.append(r)
        return out

    def _physics(self, dt: float) -> None:
        # scalar math on purpose: numpy's per-call overhead dominates on 3-vectors
        cfg = self.config
        if self._setpoint is not None and self._sensor.last is not None:
            sp, last = self._setpoint, self._sensor.last
            self._rate_cmd = np.array(
                [
                    1.0 * (sp.tether_length_m - last.tether_length_m),
                    1.2 * (sp.elevation_rad - last.elevation_rad),
                    1.2 * wrap_angle_rad(sp.azimuth_rad - last.azimuth_rad),
                ]
            )
        k = min(1.0, dt / cfg.response_time_s)
        rates = self._rates
        cmd = self._rate_cmd
        for i, lim in enumerate(
            (cfg.reel_speed_max_m_s, cfg.elevation_rate_max_rad_s, cfg.azimuth_rate_max_rad_s)
        ):
            c = min(lim, max(-lim, float(cmd[i])))
            rates[i] += (c - rates[i]) * k
        top = self.tether.top_m()
        p = self.tether.uav_m
        r_arr, el_arr, az_arr = tether_from_cartesian(p, top, 0.0)
        r, el, az = float(r_arr), float(el_arr), float(az_arr)
        r_eff = max(0.05, r + float(rates[0]) * dt)
        max_r = cfg.max_tether_length_m - self.tether.static_length_m()
        r_eff = min(r_eff, max(0.05, max_r))
        el_new = min(cfg.max_elevation_rad, max(cfg.min_elevation_rad,
                                                el + float(rates[1]) * dt))
        az_new = az + float(rates[2]) * dt
        # gusts: Ornstein-Uhlenbeck velocity disturbance
        g = self._gust
        if cfg.gust_std_m_s > 0.0:
            a = dt / cfg.gust_time_s
            g += -a * g + cfg.gust_std_m_s * math.sqrt(2.0 * a) * self.rng.standard_normal(3)
        p_new = cartesian_from_tether(r_eff, el_new, az_new, top) + g * dt
        p_new[2] = max(0.05, p_new[2])
        self.tether.move_uav(p_new)
        self.tether.slip(self.rng, cfg.contact_slip_std_m, cfg.contact_slip_max_m)

    def _sample(self) -> TetherReading | None:
        cfg = self.config
        t = self.t_s
        faults = [f for f in cfg.faults if f.active(t)]
        kinds = {f.kind for f in faults}
        last = self._sensor.last
        if FaultKind.DROPOUT in kinds:
            return None
        if FaultKind.STALE in kinds and last is not None:
            return last
        if FaultKind.STUCK in kinds and last is not None:
            r = TetherReading(t, last.tether_length_m, last.elevation_rad, last.azimuth_rad)
            self._sensor.last = r
            return r
        top = self.tether.top_m()
        r_eff_arr, el, az = tether_from_cartesian(self.tether.uav_m, top, 0.0)
        r_eff = float(r_eff_arr)
        noise = self.rng.normal(0.0, cfg.angle_noise_rad, size=2)
        el_s = float(el) + self.elevation_bias_rad + float(noise[0])
        if cfg.sag:
            el_s -= (-1.0 if cfg.angle_sensor_at_uav else 1.0) * sag_elevation_error_rad(
                r_eff, float(el), self.tether_weight_n_per_m, self.tether_tension_n
            )
        az_s = float(az) + self.azimuth_bias_rad + float(noise[1])
        q = cfg.angle_quantum_rad
        if q > 0.0:
            el_s = round(el_s / q) * q
            az_s = round(az_s / q) * q
        ticks = round(self.tether.length_m() / cfg.encoder_tick_m)
        length = ticks * cfg.encoder_tick_m
        for i, f in enumerate(cfg.faults):
            spike = f.kind is FaultKind.ENCODER_SPIKE and f.active(t)
            if spike and i not in self._sensor.spikes_done:
                self._sensor.spikes_done.add(i)
                length += f.magnitude
        r = TetherReading(t, length, el_s, wrap_angle_rad(az_s), Health.OK)
        self._sensor.last = r
        self.readings_taken += 1
        return r
