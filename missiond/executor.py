"""The motion executor (reference paper, "Motion Executor"): fly a 6-D plan in tether
coordinates relative to the top of a contact stack.

``ExecutorCore`` is pure and synchronous: ``update(reading, now_s) -> ExecutorCommand`` holds
all the logic (waypoint sequencing with the acceptance radius, contact push / pop with the lab's
rule and a tolerance, static length bookkeeping, PID on r, elevation and azimuth with rate
clamps, per-waypoint timeout, hold on stale / stuck / spiking sensors). Two shells drive it:

* ``fly_simulated(world, core)``: a fast loop against ``hal.sim.world.SimWorld``'s simulated
  clock (experiments, tests, benchmarks);
* ``run_executor(vehicle, core)``: an asyncio loop against any ``hal.vehicle.Vehicle`` at the
  configured control rate (the daemon).

Frames: world metres, z up; tether coordinates as in ``hal.types``.
"""

from __future__ import annotations

import asyncio
import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from hal.types import Health, TetherRates, TetherReading, TetherSetpoint
from missiond.contacts import ContactTracker
from planners.catenary import (
    NOMINAL_TENSION_N,
    NOMINAL_WEIGHT_N_PER_M,
    chord_from_span,
    chord_from_span_lower,
    sag_excess_m,
)
from planners.kinematics import (
    Point,
    StackAction,
    static_tether_length_m,
    tether_from_cartesian,
    update_contact_stack,
    wrap_angle_rad,
)
from planners.plan import Plan, required_tether_length_m, tether_fit_problem

if TYPE_CHECKING:
    from hal.sim.world import SimWorld
    from hal.vehicle import Vehicle

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class PidGains:
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    integral_limit: float = 0.2  # bound on ki * integral (same unit as the output rate)


CONTROL_LAWS = ("cartesian", "axes", "lab")


@dataclass(frozen=True, slots=True)
class ExecutorConfig:
    """Executor parameters. Rates in m/s and rad/s; the defaults are the paper's and the
    Fotokite Pro's (acceptance radius 0.4 m, elevation 0.25 rad/s, azimuth 0.2 rad/s)."""

    control_rate_hz: float = 20.0
    acceptance_radius_m: float = 0.4
    final_acceptance_radius_m: float = 0.4
    waypoint_timeout_s: float = 30.0
    stale_after_s: float = 0.5
    stuck_after_s: float = 1.5
    # readings frozen this long while commanding motion: stop moving (quietly) until they
    # change; a sensor that stays frozen for stuck_after_s is then reported stuck. Flying on
    # for the whole stuck_after_s on a frozen estimate runs the UAV a metre off its path.
    frozen_hold_s: float = 0.3
    contact_tolerance_m: float = 1e-3
    length_pid: PidGains = PidGains(kp=1.2, ki=0.15, kd=0.05)
    elevation_pid: PidGains = PidGains(kp=1.5, ki=0.2, kd=0.05)
    azimuth_pid: PidGains = PidGains(kp=1.5, ki=0.2, kd=0.05)
    length_rate_max_m_s: float = 0.5
    elevation_rate_max_rad_s: float = 0.25
    azimuth_rate_max_rad_s: float = 0.2
    encoder_spike_m: float = 0.3  # a length jump above reel speed * dt + this is rejected
    # what to steer at: "path", a point ``lookahead_m`` ahead of the estimate's projection on
    # the planned path (it stays on the path between waypoints and round corners by little);
    # "waypoint", the current waypoint itself (the paper's executor)
    setpoint_mode: str = "path"
    lookahead_m: float = 0.3
    # how the error becomes tether rates: "cartesian", a PID on the 3-D position error mapped
    # through the tether Jacobian (the UAV moves straight at the setpoint); "axes", one PID per
    # tether coordinate (the paper's executor: the motion bends where one axis saturates);
    # "lab", the lab's C++ executor: the reel bang-bang at full speed by the sign of the length
    # error, elevation and azimuth rates proportional (kp of their PidGains), each clamped
    control_law: str = "cartesian"
    position_pid: PidGains = PidGains(kp=1.5, ki=0.0, kd=0.0)
    speed_max_m_s: float = 0.6
    # waypoints whose target elevation about their contact lies below this are skipped (the
    # lab's executor: "Fotokite can only reach elevation angle of 0.5"); None: none skipped
    min_target_elevation_rad: float | None = None
    # sag: the span is a catenary (planners.catenary); the sensed angle is its tangent at the
    # UAV end on a Fotokite
    sag_compensation: bool = True
    angle_sensor_at_uav: bool = True
    tether_weight_n_per_m: float = NOMINAL_WEIGHT_N_PER_M
    tether_tension_n: float = NOMINAL_TENSION_N
    # contacts from sensing and the map's edges (missiond.contacts); off, or on a map without
    # boxes: pushed and popped at the plan's waypoint indices (the lab's rule)
    contact_tracking: bool = True

    def __post_init__(self) -> None:
        if self.control_rate_hz < 10.0:
            raise ValueError(f"control_rate_hz: {self.control_rate_hz} < 10 Hz")
        if self.setpoint_mode not in ("path", "waypoint"):
            raise ValueError(f"setpoint_mode: unknown '{self.setpoint_mode}'; expected path "
                             "or waypoint")
        if self.control_law not in CONTROL_LAWS:
            raise ValueError(f"control_law: unknown '{self.control_law}'; expected one of "
                             f"{', '.join(CONTROL_LAWS)}")
        if not self.lookahead_m > 0.0:
            raise ValueError(f"lookahead_m: {self.lookahead_m} must be > 0")


def lab_executor_config(**overrides: Any) -> ExecutorConfig:
    """The executor that flew the reference paper's trials (``oredions/Fotokite`` at commit
    0256bf67, ``Fotokite.cpp`` ``goToWaypoint``; docs/lab-executor.md): the waypoint itself as
    the target about the row's contact point (pushed and popped at the plan's indices), the
    straight-tether formulas, ``PosL +-3`` counts each loop (the reel at full speed by the sign
    of the length error), ``PosV 0.25 * elevation error`` and ``PosH 0.2 * azimuth error`` in
    rad/s clamped at 0.25 and 0.2, acceptance radius 0.4 m with no dead bands, waypoints below
    0.5 rad of elevation skipped, and no timeouts, stale or stuck checks."""
    cfg: dict[str, Any] = {
        "acceptance_radius_m": 0.4, "final_acceptance_radius_m": 0.4,
        "setpoint_mode": "waypoint", "control_law": "lab",
        "sag_compensation": False, "contact_tracking": False,
        "elevation_pid": PidGains(kp=0.25), "azimuth_pid": PidGains(kp=0.2),
        "elevation_rate_max_rad_s": 0.25, "azimuth_rate_max_rad_s": 0.2,
        "length_rate_max_m_s": 3.3,  # 3 counts x 0.00406 m at ~270 loops/s: above any reel
        "min_target_elevation_rad": 0.5,
        "waypoint_timeout_s": 3600.0, "stale_after_s": 3600.0, "stuck_after_s": math.inf,
        "frozen_hold_s": math.inf, "encoder_spike_m": math.inf,
    }
    cfg.update(overrides)
    return ExecutorConfig(**cfg)


EXECUTORS = ("missiond", "lab")


def executor_config(name: str, **overrides: Any) -> ExecutorConfig:
    """``missiond`` (the default executor) or ``lab`` (``lab_executor_config``)."""
    if name == "lab":
        return lab_executor_config(**overrides)
    if name == "missiond":
        return ExecutorConfig(**overrides)
    raise ValueError(f"executor: unknown '{name}'; expected one of {', '.join(EXECUTORS)}")


def plan_fit_problem(plan: Plan, mission_max_m: float, reel_m: float,
                     config: ExecutorConfig | None = None) -> str | None:
    """Why ``plan`` cannot be flown on this tether, or None: it must fit min(mission
    ``tether.max_length``, the vehicle's reel) with a margin for the sag of its longest span
    (``planners.plan.tether_fit_problem``)."""
    cfg = config or ExecutorConfig()
    need = required_tether_length_m(plan)
    margin = sag_excess_m(need, cfg.tether_weight_n_per_m, cfg.tether_tension_n)
    return tether_fit_problem(plan, mission_max_m=mission_max_m, reel_m=reel_m,
                              sag_margin_m=margin)


class ExecutorState(enum.Enum):
    FLYING = "flying"
    HOLDING = "holding"
    COMPLETED = "completed"
    ABORTED = "aborted"


@dataclass(frozen=True, slots=True)
class ExecutorEvent:
    t_s: float
    kind: str  # waypoint | push | pop | hold | resume | completed | timeout | rejected
    detail: str = ""
    waypoint_index: int = -1


@dataclass(frozen=True, slots=True)
class ExecutorCommand:
    """What to send: the tether-coordinate target and the PID rate command; ``hold`` means
    stop where you are (rates are zero then)."""

    setpoint: TetherSetpoint | None
    rates: TetherRates
    hold: bool
    events: tuple[ExecutorEvent, ...] = ()


@dataclass(frozen=True, slots=True)
class ExecutorSnapshot:
    """Telemetry view; ``to_dict`` gives the JSON the daemon publishes."""

    t_s: float
    state: str
    waypoint_index: int
    waypoint_count: int
    position_m: tuple[float, float, float]
    setpoint: dict[str, float]
    reading: dict[str, float]
    contacts: tuple[Point, ...]
    static_length_m: float
    cross_track_m: float
    health: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "state": self.state,
            "waypoint_index": self.waypoint_index,
            "waypoint_count": self.waypoint_count,
            "position": list(self.position_m),
            "setpoint": dict(self.setpoint),
            "reading": dict(self.reading),
            "contacts": [list(c) for c in self.contacts],
            "static_length": self.static_length_m,
            "cross_track": self.cross_track_m,
            "health": list(self.health),
        }


@dataclass(slots=True)
class _Pid:
    gains: PidGains
    integral: float = 0.0
    last_meas: float | None = None

    def update(self, error: float, meas: float, dt: float, limit: float) -> float:
        g = self.gains
        d = 0.0
        if self.last_meas is not None and dt > 0.0:
            d = -(meas - self.last_meas) / dt  # derivative on measurement: no kick
        self.last_meas = meas
        if g.ki > 0.0:
            self.integral += error * dt
            bound = g.integral_limit / g.ki
            self.integral = max(-bound, min(bound, self.integral))
        u = g.kp * error + g.ki * self.integral + g.kd * d
        return max(-limit, min(limit, u))

    def reset(self) -> None:
        self.integral = 0.0
        self.last_meas = None


class ExecutorCore:
    """The executor's logic, pure and synchronous (no clock, no I/O): the caller passes the
    newest reading (or None) and the time. One instance flies one plan.

    Each step: filter the reading; estimate the position from it and the contact stack the
    tether really has (``missiond.contacts`` over the map's edges, or the plan's stacks when
    the map has none), with the span's sag compensated; sequence waypoints with the acceptance
    radius; steer, by PID on the tether coordinates about the top contact, at a point on the
    planned path ahead of the estimate (or at the waypoint)."""

    def __init__(
        self,
        plan: Plan,
        config: ExecutorConfig | None = None,
        *,
        edges_m: tuple[FloatArray, FloatArray] | None = None,
    ) -> None:
        self.config = cfg = config or ExecutorConfig()
        if len(plan.waypoints_m) == 0:
            raise ValueError("plan has no waypoints")
        self.plan = plan
        self.waypoints = np.asarray(plan.waypoints_m, dtype=np.float64)
        seg = np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1)
        self._arc = np.concatenate([[0.0], np.cumsum(seg)])  # arc length at each waypoint
        self._progress_m = 0.0
        self.planned_tops = [stack[-1] for stack in plan.contact_stacks]
        self.reel: Point = plan.contact_stacks[0][0]
        self.stack: tuple[Point, ...] = (self.reel,)
        self.static_length_m = 0.0
        self.index = 0
        self.state = ExecutorState.FLYING
        self.tracker: ContactTracker | None = None
        if cfg.contact_tracking and edges_m is not None and len(edges_m[0]) > 0:
            self.tracker = ContactTracker(self.reel, edges_m)
            self.tracker.set_prior(sorted({c for st in plan.contact_stacks for c in st[1:]}))
        self._pids = (_Pid(cfg.length_pid), _Pid(cfg.elevation_pid), _Pid(cfg.azimuth_pid))
        self._last_reading: TetherReading | None = None
        self._stuck_since: float | None = None
        self._last_values: tuple[float, float, float] | None = None
        self._waypoint_since: float | None = None
        self._last_update: float | None = None
        self._setpoint: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._target_m: FloatArray = self.waypoints[0].copy()
        self._rates: tuple[float, float, float] = (0.0, 0.0, 0.0)  # last PID command
        self._cart_integral = np.zeros(3)
        self._cart_last: FloatArray | None = None
        self._position = np.asarray(self.reel, dtype=np.float64)
        self._has_estimate = False
        self._health = Health.OK
        self._now = 0.0
        self.pushes = 0
        self.pops = 0
        self.events: list[ExecutorEvent] = []
        self.reached: list[tuple[int, float]] = []  # (waypoint index, time) as reached
        self.skipped = 0
        self._planned_stack: tuple[Point, ...] = (self.reel,)
        self._apply_planned_contact(0, 0.0, [])

    # ------------------------------------------------------------ public controls

    def resume_at(self, index: int, stack: tuple[Point, ...] | None = None) -> None:
        """Start (or restart) at waypoint ``index`` with the given actual contact stack
        (reel first; default: the plan's stack there). For journal restores and goto."""
        i = min(max(0, int(index)), len(self.waypoints) - 1)
        self.index = i
        self._progress_m = float(self._arc[max(0, i - 1)])
        if i > 0 and not self.reached:  # resumed on the path: the waypoints before are behind
            self.reached.append((i - 1, math.nan))
        self._planned_stack = tuple(self.plan.contact_stacks[i])
        self.stack = tuple(stack) if stack is not None else tuple(self.plan.contact_stacks[i])
        if self.tracker is not None:
            self.tracker.reset(self.stack, self.waypoints[i])
            self.stack = self.tracker.stack()
        self.static_length_m = static_tether_length_m(self.stack)
        self._has_estimate = False
        self._waypoint_since = None
        self.state = ExecutorState.FLYING
        for pid in self._pids:
            pid.reset()

    def observe(self, reading: TetherReading) -> None:
        """Update the position estimate from a reading without flying (telemetry while the
        mission is not executing)."""
        self._last_reading = reading
        self._position = self.estimate_position(reading)

    # ------------------------------------------------------------ contacts

    def _apply_planned_contact(self, i: int, now: float, events: list[ExecutorEvent]) -> None:
        """Without contact tracking: apply waypoint i's planned top contact to the stack (the
        lab's rule)."""
        cp = self.planned_tops[i]
        new, action = update_contact_stack(
            self._planned_stack, cp, tolerance_m=self.config.contact_tolerance_m
        )
        if action is StackAction.KEEP:
            return
        self._planned_stack = new
        if self.tracker is not None:
            return
        if action is StackAction.PUSH and len(new) == 2 and _near(cp, self.reel):
            return
        if action is StackAction.POP:
            self._set_stack(self.stack[:-1], now, i, events, "pop",
                            f"relaxed to depth {len(self.stack) - 2}")
        else:
            self._set_stack((*self.stack, cp), now, i, events, "push", "contact at " + _fmt(cp))

    def _set_stack(self, stack: tuple[Point, ...], now: float, i: int,
                   events: list[ExecutorEvent], kind: str, detail: str) -> None:
        self.stack = stack
        if kind == "pop":
            self.pops += 1
        else:
            self.pushes += 1
        events.append(ExecutorEvent(now, kind, detail, i))
        self.static_length_m = static_tether_length_m(self.stack)
        for pid in self._pids:
            pid.reset()
        self._cart_last = None

    def _track_contacts(self, reading: TetherReading, now: float,
                        events: list[ExecutorEvent]) -> FloatArray | None:
        """Follow the estimated tether from the last estimate to this one over the map's
        edges; every push and pop re-anchors the estimate on the new top contact. Returns the
        estimate on the final stack when the tracker computed it (None: compute it)."""
        assert self.tracker is not None
        if not self._has_estimate:
            return None
        changes = self.tracker.update(self._position,
                                      lambda st: self.estimate_position(reading, st))
        for ch in changes:
            stack = self.tracker.stack()
            if ch.kind == "push":
                detail = "contact at " + _fmt(ch.contact.point_m)
            else:
                detail = f"relaxed {_fmt(ch.contact.point_m)} to depth {len(stack) - 1}"
            self._set_stack(stack, now, self.index, events, ch.kind, detail)
        self.stack = self.tracker.stack()
        self.static_length_m = static_tether_length_m(self.stack)
        last = self.tracker.last_estimate_m
        return last[1] if last is not None and last[0] == self.stack else None

    # ------------------------------------------------------------ sensing

    def _accept(self, reading: TetherReading | None, now: float) -> TetherReading | None:
        """Filter the reading: stale, stuck and encoder-spike readings are rejected."""
        cfg = self.config
        self._health = Health.OK
        if reading is None:
            self._health |= Health.DROPOUT
            return None
        if now - reading.t_s > cfg.stale_after_s:
            self._health |= Health.STALE
            return None
        if reading.health & (Health.DROPOUT | Health.STUCK | Health.STALE | Health.LINK_LOST):
            self._health |= reading.health
            return None
        last = self._last_reading
        if last is not None and reading.t_s > last.t_s:
            dt = reading.t_s - last.t_s
            jump = abs(reading.tether_length_m - last.tether_length_m)
            if jump > cfg.length_rate_max_m_s * dt + cfg.encoder_spike_m:
                self._health |= Health.ENCODER_SPIKE
                return None
        values = (reading.tether_length_m, reading.elevation_rad, reading.azimuth_rad)
        fresh = last is None or reading.t_s > last.t_s
        if fresh:
            commanding = any(abs(v) > 1e-3 for v in self._rates)
            if values == self._last_values and commanding:
                if self._stuck_since is None:
                    self._stuck_since = now
            elif values != self._last_values:
                self._stuck_since = None
            self._last_values = values
        if self._stuck_since is not None and now - self._stuck_since > cfg.stuck_after_s:
            self._health |= Health.STUCK
            self._last_reading = reading
            return None
        self._last_reading = reading
        return reading

    def _chord(self, reading: TetherReading, static_m: float) -> tuple[float, float]:
        """(horizontal, vertical) chord of the free span from the reading: the catenary
        inverse when sag compensation is on, the straight tether otherwise."""
        cfg = self.config
        span = max(0.0, reading.tether_length_m - static_m)
        el = reading.elevation_rad
        if cfg.sag_compensation:
            if cfg.angle_sensor_at_uav:
                return chord_from_span(span, el, cfg.tether_weight_n_per_m,
                                       cfg.tether_tension_n)
            return chord_from_span_lower(span, el, cfg.tether_weight_n_per_m,
                                         cfg.tether_tension_n)
        return span * math.cos(el), span * math.sin(el)

    def estimate_position(self, reading: TetherReading,
                          stack: tuple[Point, ...] | None = None) -> FloatArray:
        """Position from the reading, the stack top and the static length (paper eq. 2-4,
        with the span's sag compensated)."""
        st = self.stack if stack is None else stack
        static = self.static_length_m if stack is None else static_tether_length_m(st)
        d, z = self._chord(reading, static)
        az = reading.azimuth_rad
        top = st[-1]
        return np.array([top[0] + d * math.cos(az), top[1] + d * math.sin(az), top[2] + z])

    # ------------------------------------------------------------ the step

    def update(self, reading: TetherReading | None, now_s: float) -> ExecutorCommand:
        """One control step. ``reading`` is the newest sample (the same one may be passed
        again; its time stamp decides staleness)."""
        cfg = self.config
        events: list[ExecutorEvent] = []
        self._now = now_s
        dt = 0.0 if self._last_update is None else max(0.0, now_s - self._last_update)
        self._last_update = now_s
        if self._waypoint_since is None:
            self._waypoint_since = now_s
            if not self._skip_low_waypoints(now_s, events):
                return self._hold_command(events)
        if self.state in (ExecutorState.COMPLETED, ExecutorState.ABORTED):
            return self._hold_command(events)
        good = self._accept(reading, now_s)
        if good is None:
            if self.state is not ExecutorState.HOLDING:
                self.state = ExecutorState.HOLDING
                events.append(ExecutorEvent(now_s, "hold", _health_text(self._health),
                                            self.index))
            # the timeout clock does not run while holding on bad sensing
            self._waypoint_since += dt
            for pid in self._pids:
                pid.reset()
            return self._hold_command(events)
        if self.state is ExecutorState.HOLDING:
            self.state = ExecutorState.FLYING
            events.append(ExecutorEvent(now_s, "resume", "", self.index))
        if self._stuck_since is not None and now_s - self._stuck_since > cfg.frozen_hold_s:
            self._waypoint_since += dt
            return self._hold_command(events)
        if self.tracker is not None:
            tracked = self._track_contacts(good, now_s, events)
        else:
            tracked = None
        self._position = tracked if tracked is not None else self.estimate_position(good)
        self._has_estimate = True
        # sequencing: advance through every waypoint already inside the acceptance ball (and,
        # following the path, every one the estimate's progress has left behind)
        self._advance_progress()
        last = len(self.waypoints) - 1
        while True:
            radius = cfg.final_acceptance_radius_m if self.index == last else (
                cfg.acceptance_radius_m
            )
            dist = float(np.linalg.norm(self._position - self.waypoints[self.index]))
            passed = (cfg.setpoint_mode == "path" and self.index < last
                      and self._arc[self.index] < self._progress_m - radius)
            if dist > radius and not passed:
                break
            self.reached.append((self.index, now_s))
            if self.index == last:
                self.state = ExecutorState.COMPLETED
                events.append(ExecutorEvent(now_s, "completed", "", self.index))
                return self._hold_command(events)
            self.index += 1
            self._waypoint_since = now_s
            self._apply_planned_contact(self.index, now_s, events)
            if not self._skip_low_waypoints(now_s, events):
                return self._hold_command(events)
        if now_s - self._waypoint_since > cfg.waypoint_timeout_s:
            self.state = ExecutorState.ABORTED
            events.append(
                ExecutorEvent(now_s, "timeout",
                              f"waypoint {self.index} not reached in {cfg.waypoint_timeout_s} s",
                              self.index)
            )
            return self._hold_command(events)
        self._target_m = self._steer_point()
        top = self.stack[-1]
        length_t, el_t, az_t = tether_from_cartesian(self._target_m, top, self.static_length_m)
        target = (float(length_t), float(el_t), float(az_t))
        self._setpoint = target
        # the estimate in the same tether coordinates (chord about the top contact)
        rel = self._position - np.asarray(top, dtype=np.float64)
        r_m = float(np.linalg.norm(rel)) + self.static_length_m
        el_m = math.atan2(float(rel[2]), math.hypot(float(rel[0]), float(rel[1])))
        az_m = good.azimuth_rad
        e_r = target[0] - r_m
        e_el = target[1] - el_m
        e_az = wrap_angle_rad(target[2] - az_m)
        ctl_dt = dt if dt > 0.0 else 1.0 / cfg.control_rate_hz
        if cfg.control_law == "cartesian":
            raw = self._cartesian_rates(rel, ctl_dt)
        elif cfg.control_law == "lab":
            kel, kaz = cfg.elevation_pid.kp, cfg.azimuth_pid.kp
            lim_el, lim_az = cfg.elevation_rate_max_rad_s, cfg.azimuth_rate_max_rad_s
            raw = (math.copysign(cfg.length_rate_max_m_s, e_r) if e_r != 0.0 else 0.0,
                   max(-lim_el, min(lim_el, kel * e_el)), max(-lim_az, min(lim_az, kaz * e_az)))
        else:
            raw = (
                self._pids[0].update(e_r, r_m, ctl_dt, math.inf),
                self._pids[1].update(e_el, el_m, ctl_dt, math.inf),
                # unwrap the measurement for the derivative across +-pi
                self._pids[2].update(e_az, target[2] - e_az, ctl_dt, math.inf),
            )
        # saturate the three rates together (one factor): clipping each on its own would bend
        # the motion off the line to the target (near the vertical, an azimuth turn takes
        # long while the elevation runs away)
        limits = (cfg.length_rate_max_m_s, cfg.elevation_rate_max_rad_s,
                  cfg.azimuth_rate_max_rad_s)
        scale = min([1.0] + [lim / abs(v) for v, lim in zip(raw, limits, strict=True)
                             if abs(v) > lim])
        rates = (raw[0] * scale, raw[1] * scale, raw[2] * scale)
        self._rates = rates
        self.events.extend(events)
        sp = TetherSetpoint(  # in the sensors' terms (arc length, sensed angle)
            tether_length_m=target[0] + (good.tether_length_m - r_m),
            elevation_rad=target[1] + (good.elevation_rad - el_m),
            azimuth_rad=target[2],
            static_tether_length_m=self.static_length_m,
            contact_points=self.stack,
        )
        return ExecutorCommand(sp, TetherRates(*rates), False, tuple(events))

    def _cartesian_rates(self, rel: FloatArray, dt: float) -> tuple[float, float, float]:
        """PID on the position error (world metres) to a velocity, capped at
        ``speed_max_m_s``, then the tether rates that move the UAV with that velocity:
        r' = u.v, elevation' = e_el.v / rho, azimuth' = e_az.v / (rho cos el)."""
        cfg = self.config
        g = cfg.position_pid
        err = self._target_m - self._position
        v = g.kp * err
        if g.ki > 0.0:
            self._cart_integral = np.clip(self._cart_integral + err * dt,
                                          -g.integral_limit / g.ki, g.integral_limit / g.ki)
            v = v + g.ki * self._cart_integral
        if g.kd > 0.0 and self._cart_last is not None and dt > 0.0:
            v = v - g.kd * (self._position - self._cart_last) / dt
        self._cart_last = self._position.copy()
        speed = float(np.linalg.norm(v))
        if speed > cfg.speed_max_m_s:
            v = v * (cfg.speed_max_m_s / speed)
        rho = max(float(np.linalg.norm(rel)), 0.05)
        el = math.atan2(float(rel[2]), math.hypot(float(rel[0]), float(rel[1])))
        az = math.atan2(float(rel[1]), float(rel[0]))
        ce, se, ca, sa = math.cos(el), math.sin(el), math.cos(az), math.sin(az)
        vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
        r_dot = ce * ca * vx + ce * sa * vy + se * vz
        el_dot = (-se * ca * vx - se * sa * vy + ce * vz) / rho
        az_dot = (-sa * vx + ca * vy) / (rho * max(ce, 0.05))
        return r_dot, el_dot, az_dot

    def _skip_low_waypoints(self, now: float, events: list[ExecutorEvent]) -> bool:
        """Skip waypoints below ``min_target_elevation_rad`` about their planned contact (the
        stack still follows each one's contact, as in the lab's executor). False when that
        skipped the last one: the plan is done."""
        floor = self.config.min_target_elevation_rad
        if floor is None:
            return True
        last = len(self.waypoints) - 1
        while True:
            _, el, _ = tether_from_cartesian(self.waypoints[self.index],
                                             self.planned_tops[self.index], 0.0)
            if float(el) >= floor:
                return True
            self.skipped += 1
            if self.index == last:
                self.state = ExecutorState.COMPLETED
                events.append(ExecutorEvent(now, "completed", "last waypoints skipped (too low)",
                                            self.index))
                return False
            self.index += 1
            self._apply_planned_contact(self.index, now, events)

    def _advance_progress(self) -> None:
        """Progress along the path: the estimate's projection onto the segments near the
        current progress (never backwards, never more than a few metres ahead at once)."""
        if self.config.setpoint_mode != "path" or len(self.waypoints) < 2 or not self.reached:
            return
        arc = self._arc
        s0 = self._progress_m
        i0 = max(0, int(np.searchsorted(arc, s0, side="right")) - 2)
        i1 = min(len(self.waypoints) - 1, int(np.searchsorted(arc, s0 + 1.0, side="right")) + 1)
        a = self.waypoints[i0:i1]
        b = self.waypoints[i0 + 1:i1 + 1]
        if len(a) == 0:
            return
        ab = b - a
        den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
        u = np.clip(np.sum((self._position - a) * ab, axis=1) / den, 0.0, 1.0)
        q = a + u[:, None] * ab
        d = np.sum((q - self._position) ** 2, axis=1)
        j = int(np.argmin(d))
        s = float(arc[i0 + j] + u[j] * math.sqrt(float(den[j])))
        # continuous: no faster than the UAV can fly (a path that loops back past the UAV must
        # not pull the progress, and the carrot, across the loop)
        step = 2.0 * self.config.speed_max_m_s / self.config.control_rate_hz + 0.02
        self._progress_m = max(s0, min(s, s0 + step))

    def _steer_point(self) -> FloatArray:
        """What to fly at: the waypoint, or the point ``lookahead_m`` ahead of the progress
        on the path, but never past the current waypoint's acceptance ball."""
        cfg = self.config
        wp = self.waypoints[self.index]
        if cfg.setpoint_mode != "path" or len(self.waypoints) < 2 or not self.reached:
            # until the first waypoint is reached the UAV is not on the path yet (it comes
            # from where it took off): straight at the waypoint, not at a point beyond it
            return wp
        arc = self._arc
        s = min(self._progress_m + cfg.lookahead_m, float(arc[-1]),
                float(arc[self.index]) + cfg.acceptance_radius_m)
        j = min(len(arc) - 2, max(0, int(np.searchsorted(arc, s, side="right")) - 1))
        seg = arc[j + 1] - arc[j]
        u = 0.0 if seg <= 0.0 else min(1.0, max(0.0, (s - arc[j]) / seg))
        return np.asarray(self.waypoints[j] + u * (self.waypoints[j + 1] - self.waypoints[j]),
                          dtype=np.float64)

    def _hold_command(self, events: list[ExecutorEvent]) -> ExecutorCommand:
        self._rates = (0.0, 0.0, 0.0)
        self.events.extend(events)
        return ExecutorCommand(None, TetherRates(0.0, 0.0, 0.0), True, tuple(events))

    # ------------------------------------------------------------ telemetry

    def cross_track_m(self, p: FloatArray) -> float:
        """Distance from a point to the planned path polyline."""
        return cross_track_m(p, self.waypoints)

    @property
    def position_m(self) -> tuple[float, float, float] | None:
        """The position estimate, or None before the first reading with a finite length.

        Cheap (no cross-track search): the daemon reads it several times per control tick.
        """
        r = self._last_reading
        if r is None or not math.isfinite(r.tether_length_m):
            return None
        p = self._position
        return (float(p[0]), float(p[1]), float(p[2]))

    def snapshot(self) -> ExecutorSnapshot:
        r = self._last_reading
        return ExecutorSnapshot(
            t_s=self._now,
            state=self.state.value,
            waypoint_index=self.index,
            waypoint_count=len(self.waypoints),
            position_m=(float(self._position[0]), float(self._position[1]),
                        float(self._position[2])),
            setpoint={"r": self._setpoint[0], "elevation": self._setpoint[1],
                      "azimuth": self._setpoint[2]},
            reading=(
                {"r": r.tether_length_m, "elevation": r.elevation_rad, "azimuth": r.azimuth_rad}
                if r is not None else {"r": math.nan, "elevation": math.nan, "azimuth": math.nan}
            ),
            contacts=self.stack,
            static_length_m=self.static_length_m,
            cross_track_m=self.cross_track_m(self._position),
            health=_health_names(self._health),
        )

    @property
    def done(self) -> bool:
        return self.state in (ExecutorState.COMPLETED, ExecutorState.ABORTED)


def cross_track_m(p: npt.ArrayLike, path_m: FloatArray) -> float:
    """Distance from point(s) p to the polyline ``path_m`` (n, 3); vectorised over segments."""
    pt = np.asarray(p, dtype=np.float64)
    a = path_m[:-1]
    b = path_m[1:]
    if len(a) == 0:
        return float(np.linalg.norm(pt - path_m[0]))
    ab = b - a
    den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    u = np.clip(np.sum((pt - a) * ab, axis=1) / den, 0.0, 1.0)
    q = a + u[:, None] * ab
    return float(np.sqrt(np.min(np.sum((q - pt) ** 2, axis=1))))


def _near(a: Point, b: Point, tol: float = 1e-3) -> bool:
    return math.dist(a, b) <= tol


def _fmt(p: Point) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ")"


def _health_names(h: Health) -> tuple[str, ...]:
    if h == Health.OK:
        return ("ok",)
    return tuple(m.name.lower() for m in Health if m.value and (h & m) == m and m.name)


def _health_text(h: Health) -> str:
    return ", ".join(_health_names(h))


# ---------------------------------------------------------------- shells


@dataclass(slots=True)
class FlightSample:
    t_s: float
    true_m: FloatArray
    estimate_m: FloatArray
    setpoint: tuple[float, float, float]
    reading: tuple[float, float, float]
    depth: int
    true_depth: int
    waypoint_index: int
    true_contacts: tuple[Point, ...] = ()  # the physical wrap points, reel excluded
    collision: bool = False


@dataclass(slots=True)
class FlightResult:
    completed: bool
    duration_s: float
    samples: list[FlightSample] = field(default_factory=list)
    events: list[ExecutorEvent] = field(default_factory=list)
    contacts_formed: int = 0      # pushes by the executor
    contacts_relaxed: int = 0     # pops by the executor
    true_contacts_formed: int = 0  # wraps of the physical tether
    true_contacts_relaxed: int = 0
    collision: str | None = None   # the world's first collision, as a sentence
    max_tether_penetration_m: float = 0.0  # the world's own check
    reel_end_stop_hits: int = 0

    def cross_track(self, path_m: FloatArray) -> FloatArray:
        return np.asarray([cross_track_m(s.true_m, path_m) for s in self.samples])


def fly_simulated(
    world: SimWorld,
    core: ExecutorCore,
    *,
    max_duration_s: float = 1800.0,
    sample_every: int = 2,
    on_sample: Callable[[FlightSample], None] | None = None,
) -> FlightResult:
    """Fly ``core``'s plan in ``world`` on the simulated clock (as fast as the CPU allows).

    The executor runs at its control rate; the world integrates physics in between and
    delivers its 10 Hz readings; every ``sample_every``-th control step is recorded."""
    dt = 1.0 / core.config.control_rate_hz
    latest: TetherReading | None = None
    result = FlightResult(completed=False, duration_s=0.0)
    t0 = world.t_s
    # let the first reading arrive
    for r in world.step(0.15):
        latest = r
    n = 0
    while not core.done and world.t_s - t0 < max_duration_s and not world.collided:
        cmd = core.update(latest, world.t_s)
        if cmd.hold:
            world.hold()
        else:
            world.command_rates(cmd.rates)
        if n % sample_every == 0:
            sp = core._setpoint
            rd = latest
            s = FlightSample(
                t_s=world.t_s,
                true_m=world.uav_m.copy(),
                estimate_m=core._position.copy(),
                setpoint=sp,
                reading=(rd.tether_length_m, rd.elevation_rad, rd.azimuth_rad) if rd else
                (math.nan, math.nan, math.nan),
                depth=len(core.stack) - 1,
                true_depth=len(world.tether.wraps),
                waypoint_index=core.index,
                true_contacts=tuple((float(w.point_m[0]), float(w.point_m[1]),
                                     float(w.point_m[2])) for w in world.tether.wraps),
                collision=world.collided,
            )
            result.samples.append(s)
            if on_sample is not None:
                on_sample(s)
        n += 1
        for r in world.step(dt):
            latest = r
    if world.collided:  # the sample at the crash, so that the log shows it
        result.samples.append(FlightSample(
            t_s=world.t_s, true_m=world.uav_m.copy(), estimate_m=core._position.copy(),
            setpoint=core._setpoint,
            reading=(latest.tether_length_m, latest.elevation_rad, latest.azimuth_rad)
            if latest else (math.nan, math.nan, math.nan),
            depth=len(core.stack) - 1, true_depth=len(world.tether.wraps),
            waypoint_index=core.index,
            true_contacts=tuple((float(w.point_m[0]), float(w.point_m[1]), float(w.point_m[2]))
                                for w in world.tether.wraps),
            collision=True))
    result.completed = core.state is ExecutorState.COMPLETED and not world.collided
    result.collision = world.collision
    result.max_tether_penetration_m = world.max_tether_penetration_m
    result.reel_end_stop_hits = world.end_stop_hits
    result.duration_s = world.t_s - t0
    result.events = list(core.events)
    result.contacts_formed = core.pushes
    result.contacts_relaxed = core.pops
    result.true_contacts_formed = world.tether.formed
    result.true_contacts_relaxed = world.tether.relaxed
    return result


async def run_executor(
    vehicle: Vehicle,
    core: ExecutorCore,
    *,
    clock: Callable[[], float] | None = None,
    on_snapshot: Callable[[ExecutorSnapshot], None] | None = None,
) -> ExecutorState:
    """Fly ``core``'s plan on any ``Vehicle`` inside asyncio at the configured control rate.

    Sends the PID rate command when the vehicle offers ``command_rates`` (the Fotokite ground
    station and ``SimVehicle`` do), else the tether setpoint; calls ``hold()`` once on entering
    a hold. The vehicle clock must match ``clock`` (default: the loop's monotonic time), since
    reading staleness is judged by time stamp. Returns the final state; cancel to stop."""
    loop = asyncio.get_running_loop()
    now = clock or loop.time
    period = 1.0 / core.config.control_rate_hz
    holding = False
    next_t = now()
    while not core.done:
        cmd = core.update(vehicle.latest(), now())
        if cmd.hold:
            if not holding:
                await vehicle.hold()
                holding = True
        else:
            holding = False
            await vehicle.steer(cmd.rates, cmd.setpoint)
        if on_snapshot is not None:
            on_snapshot(core.snapshot())
        next_t += period
        await asyncio.sleep(max(0.0, next_t - now()))
    await vehicle.hold()
    return core.state
