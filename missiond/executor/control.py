"""The executor's control laws: how the error to the steer point becomes tether rates
(``ExecutorConfig.control_law``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from missiond.executor.config import ExecutorConfig, PidGains

FloatArray = npt.NDArray[np.float64]
Rates = tuple[float, float, float]  # length m/s, elevation rad/s, azimuth rad/s


@dataclass(slots=True)
class _Pid:
    gains: PidGains
    integral: float = 0.0
    last_meas: float | None = None

    def update(self, error: float, meas: float, dt: float, limit: float = math.inf) -> float:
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


class ControlLaw:
    """``cartesian`` (a PID on the 3-D position error mapped through the tether Jacobian),
    ``axes`` (one PID per tether coordinate) or ``lab`` (the lab's bang-bang reel and clamped
    P on the angles); the three rates are then saturated together."""

    def __init__(self, config: ExecutorConfig) -> None:
        self.config = config
        self._pids = (_Pid(config.length_pid), _Pid(config.elevation_pid),
                      _Pid(config.azimuth_pid))
        self._cart_integral = np.zeros(3)
        self._cart_last: FloatArray | None = None
        self.last_rates: Rates = (0.0, 0.0, 0.0)  # the last command (zero while holding)

    def reset(self) -> None:
        """Forget the integrals and derivatives (a hold; a new top contact: new coordinates)."""
        for pid in self._pids:
            pid.reset()
        self._cart_last = None

    @property
    def commanding(self) -> bool:
        """The last command moved the vehicle (frozen readings then mean a stuck sensor)."""
        return any(abs(v) > 1e-3 for v in self.last_rates)

    def reset_axes(self) -> None:
        """Forget the per-axis PIDs only (a hold on bad sensing)."""
        for pid in self._pids:
            pid.reset()

    def rates(self, *, errors: Rates, measured: tuple[float, float], target_az_rad: float,
              rel_m: FloatArray, target_m: FloatArray, position_m: FloatArray,
              dt: float, top_velocity_m_s: FloatArray | None = None) -> Rates:
        """The saturated rate command. ``errors``: (length, elevation, azimuth) to the target;
        ``measured``: the estimate's (length, elevation) about the top contact; ``rel_m``: the
        estimate relative to the top contact; ``top_velocity_m_s``: how fast the top contact
        moves (a straight tether on a reel a robot drives; world m/s), fed forward: the
        vehicle is carried along with it, so the tether coordinates must turn against it."""
        cfg = self.config
        e_r, e_el, e_az = errors
        if cfg.control_law == "cartesian":
            raw = self._cartesian(rel_m, target_m, position_m, dt)
        elif cfg.control_law == "lab":
            kel, kaz = cfg.elevation_pid.kp, cfg.azimuth_pid.kp
            lim_el, lim_az = cfg.elevation_rate_max_rad_s, cfg.azimuth_rate_max_rad_s
            raw = (math.copysign(cfg.length_rate_max_m_s, e_r) if e_r != 0.0 else 0.0,
                   max(-lim_el, min(lim_el, kel * e_el)), max(-lim_az, min(lim_az, kaz * e_az)))
        else:
            raw = (
                self._pids[0].update(e_r, measured[0], dt),
                self._pids[1].update(e_el, measured[1], dt),
                # unwrap the measurement for the derivative across +-pi
                self._pids[2].update(e_az, target_az_rad - e_az, dt),
            )
        if top_velocity_m_s is not None:
            ff = tether_rates(rel_m, -np.asarray(top_velocity_m_s, dtype=np.float64))
            raw = (raw[0] + ff[0], raw[1] + ff[1], raw[2] + ff[2])
        # saturate the three rates together (one factor): clipping each on its own would bend
        # the motion off the line to the target (near the vertical, an azimuth turn takes
        # long while the elevation runs away)
        limits = (cfg.length_rate_max_m_s, cfg.elevation_rate_max_rad_s,
                  cfg.azimuth_rate_max_rad_s)
        scale = min([1.0] + [lim / abs(v) for v, lim in zip(raw, limits, strict=True)
                             if abs(v) > lim])
        self.last_rates = (raw[0] * scale, raw[1] * scale, raw[2] * scale)
        return self.last_rates

    def _cartesian(self, rel: FloatArray, target_m: FloatArray, position_m: FloatArray,
                   dt: float) -> Rates:
        """PID on the position error (world metres) to a velocity, capped at
        ``speed_max_m_s``, then the tether rates that move the UAV with that velocity:
        r' = u.v, elevation' = e_el.v / rho, azimuth' = e_az.v / (rho cos el)."""
        cfg = self.config
        g = cfg.position_pid
        err = target_m - position_m
        v = g.kp * err
        if g.ki > 0.0:
            self._cart_integral = np.clip(self._cart_integral + err * dt,
                                          -g.integral_limit / g.ki, g.integral_limit / g.ki)
            v = v + g.ki * self._cart_integral
        if g.kd > 0.0 and self._cart_last is not None and dt > 0.0:
            v = v - g.kd * (position_m - self._cart_last) / dt
        self._cart_last = position_m.copy()
        speed = float(np.linalg.norm(v))
        if speed > cfg.speed_max_m_s:
            v = v * (cfg.speed_max_m_s / speed)
        return tether_rates(rel, v)


def tether_rates(rel: FloatArray, v: FloatArray) -> Rates:
    """The tether rates that move the UAV at ``rel`` from the top contact with the world
    velocity ``v``: r' = u.v, elevation' = e_el.v / rho, azimuth' = e_az.v / (rho cos el)."""
    rho = max(float(np.linalg.norm(rel)), 0.05)
    el = math.atan2(float(rel[2]), math.hypot(float(rel[0]), float(rel[1])))
    az = math.atan2(float(rel[1]), float(rel[0]))
    ce, se, ca, sa = math.cos(el), math.sin(el), math.cos(az), math.sin(az)
    vx, vy, vz = float(v[0]), float(v[1]), float(v[2])
    r_dot = ce * ca * vx + ce * sa * vy + se * vz
    el_dot = (-se * ca * vx - se * sa * vy + ce * vz) / rho
    az_dot = (-sa * vx + ca * vy) / (rho * max(ce, 0.05))
    return r_dot, el_dot, az_dot
