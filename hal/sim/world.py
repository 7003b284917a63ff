"""The simulated world every test and experiment flies in: a tethered UAV whose body is a
sphere, a reel with an encoder, a capacity and an end stop, tether angle sensing at 10 Hz, and
a physical tether (``hal.sim.tether``) that never passes through an obstacle.

A test instrument first: it is never kinder than physics. The UAV body touching an obstacle
box or leaving the map (the whole body beyond a bound: a map's bounds are where its knowledge
ends, walls are boxes) is a *collision*: terminal (the UAV stops where it hit, every later
reading carries ``Health.COLLISION``). The reel pays out at most
``reel_length_m`` of arc length; at the stop the readings carry ``Health.END_STOP`` and
``end_stop_hits`` counts the arrivals.

Deterministic under a seed (its own ``numpy.random.Generator``, no global RNG) and driven by
simulated time: ``world.step(dt_s)`` advances the clock, so it runs as fast as the CPU allows.

Error sources, each switchable through ``SimConfig``:
* rate limits and a first-order response (elevation 0.25 rad/s, azimuth 0.2 rad/s, reel speed);
* wind gusts (Ornstein-Uhlenbeck velocity disturbance);
* sensing: angle bias (drawn per seed), white noise, 0.01 rad quantisation, encoder ticks;
* sag: the free span is an exact catenary (``hal.sim.catenary``; tether weight per metre and
  the tension the reel holds drawn per seed around the nominal values of
  ``planners.catenary``): the encoder pays out its arc length, and the angle sensor reads its
  tangent where a Fotokite senses it, at the UAV end (steeper than the chord: the elevation
  reads high and uncorrected flights come out low, as the reference paper's did;
  ``angle_sensor_at_uav=False`` senses at the lower end instead);
* contact points that form where the string really touches and slip along their edge.

Faults (``Fault``): sensor dropout, stale readings (old time stamp re-sent), stuck values,
encoder spikes.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np
import numpy.typing as npt

from hal.sim.catenary import span_seen
from hal.sim.geometry import (
    boxes_array,
    polyline_penetration_m,
    polyline_penetration_m_scalar,
    small_scene,
    sphere_hit,
    sphere_hit_scalar,
)
from hal.sim.tether import PhysicalTether
from hal.types import Health, TetherRates, TetherReading, TetherSetpoint
from planners.catenary import NOMINAL_TENSION_N, NOMINAL_WEIGHT_N_PER_M
from planners.grid import Box, OccupancyGrid, voxel_boxes
from planners.kinematics import (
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


# Height above the floor at which a vehicle taking off counts as airborne (gusts reach it).
_LIFTED_M = 0.2


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Parameters of the simulated vehicle and its sensors (SI units, radians)."""

    tether_origin_m: Point = (0.0033, 0.0033, 0.0033)
    start_m: Point | None = None          # None: hover 0.7 m above the reel
    # the tether's wraps at the start (reel excluded): a flight resumed mid-air, wrapped
    start_contacts_m: tuple[Point, ...] = ()
    reel_length_m: float = 10.0           # reel capacity: the most arc length it pays out
    vehicle_radius_m: float = 0.2         # the UAV body, a sphere
    physics_rate_hz: float = 100.0
    elevation_rate_max_rad_s: float = 0.25
    azimuth_rate_max_rad_s: float = 0.2
    reel_speed_max_m_s: float = 0.5
    response_time_s: float = 0.25
    min_elevation_rad: float = -1.55      # about the top contact (a UAV may fly below a ledge)
    max_elevation_rad: float = 1.55
    gust_std_m_s: float = 0.03
    gust_time_s: float = 2.0
    # the vehicle's wobble about where it is held: a zero-mean Ornstein-Uhlenbeck offset of the
    # body (the lab's estimates travel 1.5-2x their target paths); 0: none
    wobble_std_m: float = 0.0
    wobble_time_s: float = 1.5
    sensor_rate_hz: float = 10.0
    sensor_delay_s: float = 0.0           # telemetry latency: a reading arrives this much later
    angle_quantum_rad: float = 0.01
    angle_noise_rad: float = 0.004
    angle_bias_std_rad: float = 0.005
    encoder_tick_m: float = 0.001
    sag: bool = True
    angle_sensor_at_uav: bool = True
    tether_weight_n_per_m: float = NOMINAL_WEIGHT_N_PER_M
    tether_tension_n: float = NOMINAL_TENSION_N   # held by the reel, at the span's lower end
    # per-seed relative spread of weight / tension: a datasheet weight and a reel that
    # regulates its tension are known to a few per cent
    sag_spread: float = 0.05
    contact_slip_std_m: float = 0.002     # per physics step, along the edge
    contact_slip_max_m: float = 0.1
    faults: tuple[Fault, ...] = ()
    # ground truth for tests that judge a flight from outside (the daemon's): one CSV row per
    # sensor sample, t_s,true_x,true_y,true_z,true_contacts,collision ("" -> none)
    truth_log_path: str = ""
    # a ground robot driving the reel: timed waypoints (t_s, x, y, z), t in simulated seconds
    # from the take-off (``SimWorld.start_reel_path``); the reel moves in straight lines at
    # constant speed from where it is (the tether origin) through each, and stays at the last
    reel_path: tuple[tuple[float, float, float, float], ...] = ()


def world_boxes(grid: OccupancyGrid | None, boxes: tuple[Box, ...] | None) -> tuple[Box, ...]:
    """What the world's obstacles are: ``boxes`` when given, else the grid's own boxes, else
    (a voxel-only map: ``.npz``, ``.bt``) its occupied voxels merged into boxes, so a map
    without boxes is as solid in the world as it is to the planners. ``ValueError`` when the
    voxels need more boxes than the world models."""
    if boxes is not None:
        return boxes
    if grid is None:
        return ()
    if grid.boxes or not grid.occupied.any():
        return grid.boxes
    merged = voxel_boxes(grid)
    if merged is None:
        raise ValueError(f"map '{grid.name}': more voxel boxes than the simulated world models")
    return merged


def reel_along(path: tuple[tuple[float, float, float, float], ...], start_m: FloatArray,
               t_s: float) -> FloatArray:
    """The reel at ``t_s`` on ``path`` (timed waypoints (t_s, x, y, z), times increasing),
    moving in straight lines at constant speed from ``start_m`` at 0 through each waypoint;
    at the last one after its time."""
    prev_t, prev = 0.0, np.asarray(start_m, dtype=np.float64)
    for t_k, x, y, z in path:
        p = np.array([x, y, z], dtype=np.float64)
        if t_s < t_k:
            if t_s <= prev_t:
                return prev.copy()
            a = (t_s - prev_t) / (t_k - prev_t)
            return prev + a * (p - prev)
        prev_t, prev = t_k, p
    return prev.copy()


class _SimMap:
    """What the world collides with: the obstacle boxes and the map's bounds (where its
    knowledge ends; none without a grid), and the floor a landed UAV rests on. A small scene
    (``hal.sim.geometry.SMALL_SCENE_BOXES``) is checked in plain floats, not numba."""

    __slots__ = ("_bounds", "boxes_hi_m", "boxes_lo_m", "bounds_m", "floor_z_m",
                 "grid", "rows", "small")

    def __init__(self, grid: OccupancyGrid | None, obstacle_boxes: tuple[Box, ...],
                 before: bool | None = None) -> None:
        self.grid = grid
        self.boxes_lo_m, self.boxes_hi_m = boxes_array(obstacle_boxes)
        self.small = small_scene(len(obstacle_boxes), before=before)
        self.bounds_m: tuple[FloatArray, FloatArray] | None = None
        if grid is not None:
            self.bounds_m = (np.asarray(grid.origin_m, dtype=np.float64),
                             np.asarray(grid.max_m, dtype=np.float64))
        self.floor_z_m = float(self.bounds_m[0][2]) if self.bounds_m is not None else 0.0
        # plain floats for the checks of every physics step (numpy's per-call overhead
        # dominates on 3-vectors and a few boxes): (lo x, y, z, hi x, y, z) per box
        self._bounds = (None if self.bounds_m is None else
                        (self.bounds_m[0].tolist(), self.bounds_m[1].tolist()))
        self.rows = tuple(tuple(lo) + tuple(hi) for lo, hi in
                           zip(self.boxes_lo_m.tolist(), self.boxes_hi_m.tolist(), strict=True))

    def collision_at(self, p: FloatArray, radius_m: float, t_s: float) -> str | None:
        """Why a UAV body of ``radius_m`` at p is in collision at ``t_s``, or None."""
        if self._bounds is not None:
            # the map's bounds are where its knowledge ends, not walls (walls are boxes): the
            # lab's reel sat 3 mm from the studio's corner. Out of the map is the whole body
            # beyond a bound.
            lo, hi = self._bounds
            r = radius_m
            q = p.tolist()
            for i, axis in enumerate("xyz"):
                if not lo[i] - r <= q[i] <= hi[i] + r:
                    return (f"collision at t={t_s:.2f} s: the UAV left the map "
                            f"({axis} = {q[i]:.3f} m, map {lo[i]:g}..{hi[i]:g} m, body "
                            f"radius {r:g} m)")
        if self.small:
            k = sphere_hit_scalar(p, radius_m, self.rows)
        else:
            k = sphere_hit(p, radius_m, self.boxes_lo_m, self.boxes_hi_m)
        if k >= 0:
            return (f"collision at t={t_s:.2f} s: the UAV body (radius "
                    f"{radius_m:g} m) at ({p[0]:.3f}, {p[1]:.3f}, "
                    f"{p[2]:.3f}) touches obstacle box {k} "
                    f"{[round(float(v), 3) for v in self.boxes_lo_m[k]]}.."
                    f"{[round(float(v), 3) for v in self.boxes_hi_m[k]]}")
        return None


@dataclass(slots=True)
class _Drive:
    """What moves the body: the commanded rates (or a setpoint the onboard P regulator flies
    to on the sensed values) and the actual rates lagging behind them (length, elevation,
    azimuth)."""

    rates: FloatArray = field(default_factory=lambda: np.zeros(3))
    rate_cmd: FloatArray = field(default_factory=lambda: np.zeros(3))
    setpoint: TetherSetpoint | None = None

    def halt(self) -> None:
        """Command zero rates (the actual rates still lag down to them)."""
        self.setpoint = None
        self.rate_cmd = np.zeros(3)


@dataclass(slots=True)
class _Disturbance:
    """Gusts (an Ornstein-Uhlenbeck velocity) and wobble (an Ornstein-Uhlenbeck offset about
    where the body is held); neither reaches a vehicle resting on the ground."""

    grounded: bool
    gust: FloatArray = field(default_factory=lambda: np.zeros(3))
    wobble: FloatArray = field(default_factory=lambda: np.zeros(3))


@dataclass(slots=True)
class _Reel:
    """The reel's end stop: whether the tether is at it, and how often it arrived there."""

    at_end_stop: bool = False
    end_stop_hits: int = 0


class _Sensing:
    """The sensors: their schedule, their per-seed personality (angle biases; the tether's
    weight and the tension the reel holds, which shape the span they see), fault state and
    the delay line of readings still on their way."""

    __slots__ = ("azimuth_bias_rad", "elevation_bias_rad", "in_flight", "last",
                 "next_sample_s", "readings_taken", "spikes_done", "tether_tension_n",
                 "tether_weight_n_per_m")

    def __init__(self, cfg: SimConfig, rng: np.random.Generator) -> None:
        self.last: TetherReading | None = None
        self.next_sample_s = 1.0 / cfg.sensor_rate_hz
        self.spikes_done: set[int] = set()
        self.readings_taken = 0
        self.in_flight: deque[tuple[float, TetherReading]] = deque()  # delayed readings
        # per-seed sensor personality, drawn in this order (same seed, same flight)
        self.elevation_bias_rad = float(rng.normal(0.0, cfg.angle_bias_std_rad))
        self.azimuth_bias_rad = float(rng.normal(0.0, cfg.angle_bias_std_rad))
        spread = cfg.sag_spread
        self.tether_weight_n_per_m = cfg.tether_weight_n_per_m * float(
            1.0 + spread * rng.uniform(-1.0, 1.0)
        )
        self.tether_tension_n = cfg.tether_tension_n * float(
            1.0 + spread * rng.uniform(-1.0, 1.0)
        )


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
        obstacle_boxes = world_boxes(grid, boxes)
        origin = np.asarray(cfg.tether_origin_m, dtype=np.float64)
        start = (
            np.asarray(cfg.start_m, dtype=np.float64)
            if cfg.start_m is not None
            else origin + np.array([0.0, 0.0, 0.7])
        )
        self.tether = PhysicalTether(cfg.tether_origin_m, obstacle_boxes, start)
        if cfg.start_contacts_m:
            self.tether.restore(cfg.start_contacts_m)
        self.map = _SimMap(grid, obstacle_boxes)
        self.collision: str | None = None   # the first (terminal) collision, as a sentence
        self.collision_t_s: float | None = None
        # where the body would have been when it touched: the UAV stays at its last free
        # position, at most one physics step short of it
        self.collision_point_m: FloatArray | None = None
        self.max_tether_penetration_m = 0.0  # the world's own check, at every sample
        self._sag_excess_m = 0.0             # arc minus chord of the free span, last sample
        self.t_s = 0.0
        self.drive = _Drive()
        self.disturbance = _Disturbance(grounded=bool(start[2] <= self.map.floor_z_m + _LIFTED_M))
        self.reel = _Reel()
        self.sensing = _Sensing(cfg, self.rng)
        self._truth_log: TextIO | None = None
        self._reel_path_t0_s: float | None = None  # when the reel path's clock started
        self._reel_start_m = origin.copy()

    @property
    def bounds_m(self) -> tuple[FloatArray, FloatArray] | None:
        """The map's bounds (lo, hi), or None without a grid."""
        return self.map.bounds_m

    @property
    def floor_z_m(self) -> float:
        return self.map.floor_z_m

    @property
    def at_end_stop(self) -> bool:
        return self.reel.at_end_stop

    @property
    def end_stop_hits(self) -> int:
        return self.reel.end_stop_hits

    @property
    def readings_taken(self) -> int:
        return self.sensing.readings_taken

    # ------------------------------------------------------------ truth (for scoring, tests)

    @property
    def reel_m(self) -> FloatArray:
        """Where the reel (the tether's origin) is now, map frame."""
        return self.tether.reel_m

    def start_reel_path(self) -> None:
        """Start the reel path's clock (``SimConfig.reel_path``) now, from where the reel
        is; a second call does nothing."""
        if self._reel_path_t0_s is None:
            self._reel_path_t0_s = self.t_s
            self._reel_start_m = self.tether.reel_m.copy()

    def reel_path_at(self, t_s: float) -> FloatArray:
        """Where the reel path puts the reel at world time ``t_s`` (its start before the
        clock runs)."""
        path, t0 = self.config.reel_path, self._reel_path_t0_s
        if not path or t0 is None:
            return self._reel_start_m
        return reel_along(path, self._reel_start_m, t_s - t0)

    @property
    def uav_m(self) -> FloatArray:
        return self.tether.uav_m

    def contact_points_m(self) -> list[FloatArray]:
        """The true contact stack (reel first)."""
        return self.tether.points()

    @property
    def collided(self) -> bool:
        return self.collision is not None

    def arc_length_m(self) -> float:
        """What the encoder pays out: the static chain plus the free span's arc."""
        return self.tether.length_m() + self._sag_excess_m

    # ------------------------------------------------------------ commands

    def command_rates(self, rates: TetherRates) -> None:
        self.drive.setpoint = None
        self.drive.rate_cmd = np.array(
            [rates.length_rate_m_s, rates.elevation_rate_rad_s, rates.azimuth_rate_rad_s]
        )

    def command_setpoint(self, setpoint: TetherSetpoint) -> None:
        self.drive.setpoint = setpoint

    def hold(self) -> None:
        self.drive.halt()

    # ------------------------------------------------------------ time

    def step(self, dt_s: float) -> list[TetherReading]:
        """Advance simulated time by ``dt_s`` (in physics sub-steps); returns the readings the
        sensors produced meanwhile (10 Hz; none during a dropout)."""
        cfg = self.config
        h = 1.0 / cfg.physics_rate_hz
        out: list[TetherReading] = []
        sensing = self.sensing
        end = self.t_s + dt_s - 1e-12
        while self.t_s < end:
            sub = min(h, end + 1e-12 - self.t_s)
            self._physics(sub)
            self.t_s += sub
            if self.t_s + 1e-9 >= sensing.next_sample_s:
                sensing.next_sample_s += 1.0 / cfg.sensor_rate_hz
                r = self._sample()
                if r is not None:
                    if cfg.sensor_delay_s > 0.0:
                        sensing.in_flight.append((self.t_s + cfg.sensor_delay_s, r))
                    else:
                        out.append(r)
            while sensing.in_flight and sensing.in_flight[0][0] <= self.t_s + 1e-9:
                out.append(sensing.in_flight.popleft()[1])
        return out

    def _physics(self, dt: float) -> None:
        # scalar math on purpose: numpy's per-call overhead dominates on 3-vectors
        cfg = self.config
        drive = self.drive
        if drive.setpoint is not None and self.sensing.last is not None:
            sp, last = drive.setpoint, self.sensing.last
            drive.rate_cmd = np.array(
                [
                    1.0 * (sp.tether_length_m - last.tether_length_m),
                    1.2 * (sp.elevation_rad - last.elevation_rad),
                    1.2 * wrap_angle_rad(sp.azimuth_rad - last.azimuth_rad),
                ]
            )
        k = min(1.0, dt / cfg.response_time_s)
        rates = drive.rates
        # plain floats, the same IEEE operations as on the arrays' elements
        r0, r1, r2 = rates.tolist()
        c0, c1, c2 = drive.rate_cmd.tolist()
        lim = cfg.reel_speed_max_m_s
        r0 += (min(lim, max(-lim, c0)) - r0) * k
        lim = cfg.elevation_rate_max_rad_s
        r1 += (min(lim, max(-lim, c1)) - r1) * k
        lim = cfg.azimuth_rate_max_rad_s
        r2 += (min(lim, max(-lim, c2)) - r2) * k
        rates[0], rates[1], rates[2] = r0, r1, r2
        if self.collision is not None:
            return  # crashed: nothing moves any more
        tx, ty, tz = self.tether.top_m().tolist()
        px, py, pz = self.tether.uav_m.tolist()
        dx, dy, dz = px - tx, py - ty, pz - tz
        # a moving reel: the vehicle keeps its tether coordinates about the top contact, as a
        # tethered vehicle holding them does (with a straight tether it rides along with the
        # reel, the executor must steer it back); a wrap forming or going this step leaves it
        # where it is
        if self.config.reel_path and self._reel_path_t0_s is not None:
            straight = not self.tether.wraps
            r1_m = self.reel_path_at(self.t_s + dt)
            if float(np.max(np.abs(r1_m - self.tether.reel_m))) > 0.0:
                self.tether.move_reel(r1_m)
                if straight and not self.tether.wraps:
                    tx, ty, tz = self.tether.top_m().tolist()
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        el = math.atan2(dz, math.hypot(dx, dy)) if r > 1e-9 else math.pi / 2
        az = math.atan2(dy, dx) if r > 1e-9 else 0.0
        r_eff = max(0.05, r + r0 * dt)
        max_r = cfg.reel_length_m - self.tether.static_length_m() - self._sag_excess_m
        stop = r_eff >= max_r and r0 > 0.0
        if stop:
            r_eff = min(r_eff, max(0.05, max_r))
            rates[0] = 0.0
        reel = self.reel
        if stop and not reel.at_end_stop:
            reel.end_stop_hits += 1
        reel.at_end_stop = stop or (reel.at_end_stop and r_eff >= max_r - 1e-6)
        el_new = min(cfg.max_elevation_rad, max(cfg.min_elevation_rad, el + r1 * dt))
        az_new = az + r2 * dt
        # gusts: Ornstein-Uhlenbeck velocity disturbance
        dist = self.disturbance
        g = dist.gust
        airborne = not dist.grounded  # a vehicle resting on the ground does not drift
        if not airborne:
            g[:] = 0.0
        elif cfg.gust_std_m_s > 0.0:
            a = dt / cfg.gust_time_s
            s = cfg.gust_std_m_s * math.sqrt(2.0 * a)
            n0, n1, n2 = self.rng.standard_normal(3).tolist()
            g0, g1, g2 = g.tolist()
            g[0], g[1], g[2] = (g0 + (-a * g0 + s * n0), g1 + (-a * g1 + s * n1),
                                g2 + (-a * g2 + s * n2))
        g0, g1, g2 = g.tolist()
        ce = math.cos(el_new)
        x = tx + r_eff * ce * math.cos(az_new) + g0 * dt
        y = ty + r_eff * ce * math.sin(az_new) + g1 * dt
        z = tz + r_eff * math.sin(el_new) + g2 * dt
        if cfg.wobble_std_m > 0.0 and airborne:
            w = dist.wobble
            a = dt / cfg.wobble_time_s
            s = cfg.wobble_std_m * math.sqrt(2.0 * a)
            n0, n1, n2 = self.rng.standard_normal(3).tolist()
            w0, w1, w2 = w.tolist()
            d0, d1, d2 = -a * w0 + s * n0, -a * w1 + s * n1, -a * w2 + s * n2
            w[0], w[1], w[2] = w0 + d0, w1 + d1, w2 + d2
            x, y, z = x + d0, y + d1, z + d2
        floor_z_m = self.map.floor_z_m
        z = max(floor_z_m + 0.05, z)  # resting on the ground is no crash
        # on the ground until it has climbed clear of it; back on it once down at rest height
        if z > floor_z_m + _LIFTED_M:
            dist.grounded = False
        elif z <= floor_z_m + 0.06:
            dist.grounded = True
        p_new = np.array([x, y, z])
        why = self.map.collision_at(p_new, cfg.vehicle_radius_m, self.t_s)
        if why is not None:
            self.collision = why
            self.collision_t_s = self.t_s + dt
            self.collision_point_m = p_new
            drive.rates[:] = 0.0
            drive.halt()
            return
        self.tether.move_uav(p_new)
        self.tether.slip(self.rng, cfg.contact_slip_std_m, cfg.contact_slip_max_m)

    def replace_map(self, grid: OccupancyGrid | None, *,
                    boxes: tuple[Box, ...] | None = None) -> None:
        """What the world collides with becomes ``grid``'s (its boxes, or ``boxes``, and its
        bounds): a map update at run time, the world made what the new map says. A voxel-only
        map (``.npz``, ``.bt``) gives its occupied voxels as boxes (``voxel_boxes``). The
        tether keeps the wraps whose edges the new boxes still have and releases the others
        (what they bent around is gone: ``PhysicalTether.replace_boxes``). A body the new map
        puts inside an obstacle or out of its bounds is a collision at once."""
        obstacle_boxes = world_boxes(grid, boxes)
        self.map = _SimMap(grid, obstacle_boxes, before=self.map.small)
        self.tether.replace_boxes(obstacle_boxes)
        if self.collision is not None:
            return
        why = self.map.collision_at(self.tether.uav_m, self.config.vehicle_radius_m, self.t_s)
        if why is not None:
            self.collision = why
            self.collision_t_s = self.t_s
            self.collision_point_m = self.tether.uav_m.copy()
            self.drive.rates[:] = 0.0
            self.drive.halt()

    def close(self) -> None:
        """Release the truth log, if one is open (the world may be stepped on afterwards)."""
        if self._truth_log is not None:
            self._truth_log.close()
            self._truth_log = None

    def _log_truth(self) -> None:
        if self._truth_log is None:
            self._truth_log = open(self.config.truth_log_path, "a", buffering=1)  # noqa: SIM115
            if self._truth_log.tell() == 0:
                self._truth_log.write("t_s,true_x,true_y,true_z,true_contacts,collision,"
                                      "reel_x,reel_y,reel_z\n")
        p = self.tether.uav_m
        contacts = "|".join(" ".join(f"{v:.6f}" for v in w.point_m) for w in self.tether.wraps)
        r = self.tether.reel_m
        self._truth_log.write(f"{self.t_s:.3f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},{contacts},"
                              f"{int(self.collision is not None)},"
                              f"{r[0]:.6f},{r[1]:.6f},{r[2]:.6f}\n")

    def _sample(self) -> TetherReading | None:
        cfg = self.config
        t = self.t_s
        faults = [f for f in cfg.faults if f.active(t)]
        kinds = {f.kind for f in faults}
        sensing = self.sensing
        last = sensing.last
        if FaultKind.DROPOUT in kinds:
            return None
        if FaultKind.STALE in kinds and last is not None:
            return last
        if FaultKind.STUCK in kinds and last is not None:
            r = TetherReading(t, last.tether_length_m, last.elevation_rad, last.azimuth_rad)
            sensing.last = r
            return r
        top = self.tether.top_m()
        chord = self.tether.uav_m - top
        d = math.hypot(float(chord[0]), float(chord[1]))
        z = float(chord[2])
        az = math.atan2(float(chord[1]), float(chord[0]))
        if cfg.sag:
            arc, el_uav, el_low = span_seen(d, z, sensing.tether_weight_n_per_m,
                                            sensing.tether_tension_n)
            el = el_uav if cfg.angle_sensor_at_uav else el_low
        else:
            arc, el = math.hypot(d, z), math.atan2(z, d)
        self._sag_excess_m = max(0.0, arc - math.hypot(d, z))
        if self.map.small:
            pen = polyline_penetration_m_scalar(self.tether.polyline_m(), self.map.rows)
        else:
            pen = polyline_penetration_m(self.tether.polyline_m(), self.map.boxes_lo_m,
                                         self.map.boxes_hi_m)
        self.max_tether_penetration_m = max(self.max_tether_penetration_m, pen)
        if cfg.truth_log_path:
            self._log_truth()
        noise = self.rng.normal(0.0, cfg.angle_noise_rad, size=2)
        el_s = el + sensing.elevation_bias_rad + float(noise[0])
        az_s = az + sensing.azimuth_bias_rad + float(noise[1])
        q = cfg.angle_quantum_rad
        if q > 0.0:
            el_s = round(el_s / q) * q
            az_s = round(az_s / q) * q
        ticks = round(self.arc_length_m() / cfg.encoder_tick_m)
        length = ticks * cfg.encoder_tick_m
        for i, f in enumerate(cfg.faults):
            spike = f.kind is FaultKind.ENCODER_SPIKE and f.active(t)
            if spike and i not in sensing.spikes_done:
                sensing.spikes_done.add(i)
                length += f.magnitude
        health = Health.OK
        if self.collision is not None:
            health |= Health.COLLISION
        if self.reel.at_end_stop:
            health |= Health.END_STOP
        r = TetherReading(t, length, el_s, wrap_angle_rad(az_s), health)
        sensing.last = r
        sensing.readings_taken += 1
        return r
