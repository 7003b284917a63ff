"""The executor's parameters: ``ExecutorConfig`` (missiond's executor), ``lab_executor_config``
(the lab's, as it flew the paper's trials) and whether a plan fits the tether it is flown on."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from missiond.thresholds import DEFAULT_THRESHOLDS, FlightThresholds
from planners.catenary import NOMINAL_TENSION_N, NOMINAL_WEIGHT_N_PER_M, sag_excess_m
from planners.plan import Plan, required_tether_length_m, tether_fit_problem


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
    # stale, stuck and waypoint-timeout limits, the failsafe monitor's (the daemon passes its
    # configured ``failsafe.policy`` ones)
    thresholds: FlightThresholds = DEFAULT_THRESHOLDS
    # readings frozen this long while commanding motion: stop moving (quietly) until they
    # change; a sensor that stays frozen for thresholds.stuck_after_s is then reported stuck.
    # Flying on for the whole stuck_after_s on a frozen estimate runs the UAV a metre off its
    # path.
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
    # contacts from sensing and the map's edges (missiond.executor.contacts); off, or on a map
    # without boxes: pushed and popped at the plan's waypoint indices (the lab's rule)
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
        "thresholds": FlightThresholds(stale_after_s=3600.0, stuck_after_s=math.inf,
                                       waypoint_timeout_s=3600.0),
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
    raise ValueError(f"executor_config({name!r}): unknown executor; expected one of "
                     f"{', '.join(EXECUTORS)}")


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
