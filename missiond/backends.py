"""The composition root for vehicles: one function turns the daemon's vehicle config into a
``Vehicle``: the simulated world built from the mission here, every driver through
``hal.backends.make_driver``.

Backends are imported lazily, so a ground station without MAVSDK can still run the simulated
vehicle, and ``missiond --help`` stays fast. A new driver goes in ``hal.backends``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from hal.backends import BACKENDS, SIM, URL_HINTS, make_driver
from missiond.config import ConfigError, VehicleConfig
from planners.errors import InputError

if TYPE_CHECKING:
    from hal.vehicle import Vehicle
    from missiond.mission import Mission

Point = tuple[float, float, float]


def make_vehicle(
    cfg: VehicleConfig, mission: Mission, *, resume_at_m: Point | None = None,
    resume_contacts_m: tuple[Point, ...] = (),
) -> Vehicle:
    """The vehicle named by ``cfg.backend``; ``mission`` gives the sim its world (and its
    reel: ``cfg.reel_length_m``, else the mission's tether.max_length).

    ``resume_at_m`` is where a restarted daemon's journal says the vehicle is; a real vehicle
    is simply there, the simulated one is created airborne at that point (on the ground at the
    reel otherwise), its tether wrapped on ``resume_contacts_m`` (the journal's contact stack
    without the reel: the physical tether kept its wraps while the daemon was down). Raises
    ``ConfigError`` for an unknown backend or one that cannot be imported here.
    """
    name = cfg.backend
    if name == SIM:
        return _make_sim(cfg, mission, resume_at_m, resume_contacts_m)
    if name not in BACKENDS:
        raise ConfigError(
            f"vehicle.backend: unknown backend '{name}'; expected one of {', '.join(BACKENDS)}"
        )
    if not cfg.url:
        raise ConfigError(f"vehicle.url: backend '{name}' needs a URL ({URL_HINTS[name]}); "
                          "set vehicle.url or pass --vehicle-url")
    try:
        return make_driver(name, cfg.url, _with_reel(cfg.settings, cfg.reel_length_m),
                           tether_origin_m=mission.tether_origin_m)
    except ImportError as exc:
        raise ConfigError(f"vehicle.backend: backend '{name}' cannot be imported here: "
                          f"{exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"vehicle: backend '{name}': {exc}") from None


SIM_SETTINGS = ("time_scale", "seed", "step_s")


def _with_reel(settings: dict[str, Any], reel_length_m: float | None) -> dict[str, Any]:
    """The backend settings with ``vehicle.reel_length_m`` (when set) as ``reel_length_m``:
    the daemon config's value overrides the backend setting."""
    out = dict(settings)
    if reel_length_m is not None:
        out["reel_length_m"] = reel_length_m
    return out


def _make_sim(cfg: VehicleConfig, mission: Mission, resume_at_m: Point | None,
              resume_contacts_m: tuple[Point, ...] = ()) -> Vehicle:
    # lazy: the simulated world pulls in its tether model
    import dataclasses

    from hal.sim.vehicle import SimVehicle
    from hal.sim.world import SimConfig

    settings = dict(cfg.settings)
    sim_fields = {f.name for f in dataclasses.fields(SimConfig)}
    overrides: dict[str, Any] = {}
    for key in list(settings):
        if key in SIM_SETTINGS:
            continue
        if key not in sim_fields or key in ("tether_origin_m", "start_m", "vehicle_radius_m",
                                            "start_contacts_m"):
            raise ConfigError(
                f"vehicle.settings.{key}: unknown sim setting; expected one of "
                f"{', '.join(SIM_SETTINGS)} or a hal.sim.world.SimConfig field"
            )
        overrides[key] = settings.pop(key)
    if "faults" in overrides:
        overrides["faults"] = _sim_faults(overrides["faults"])
    if "reel_path" in overrides:  # the sim's own, else the mission's
        from missiond.mission import parse_reel_path

        try:
            overrides["reel_path"] = parse_reel_path(overrides["reel_path"],
                                                     "vehicle.settings.reel_path",
                                                     mission.obstacles)
        except InputError as exc:
            raise ConfigError(str(exc)) from None
    elif mission.reel_path:
        overrides["reel_path"] = mission.reel_path
    if cfg.reel_length_m is not None:  # vehicle.reel_length_m: the simulated reel
        overrides["reel_length_m"] = cfg.reel_length_m
    if "reel_length_m" in overrides:
        overrides["reel_length_m"] = _positive(overrides["reel_length_m"], "reel_length_m")
    time_scale = _positive(settings.get("time_scale", 1.0), "time_scale")
    step_s = _positive(settings.get("step_s", 0.01), "step_s")
    seed = settings.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"vehicle.settings.seed: expected an integer >= 0, got {seed!r}")
    origin = mission.tether_origin_m
    # on the ground: on its pad beside the reel, 0.15 m towards the middle of the map and a few
    # centimetres up (below the sim's 0.3 m airborne line), so the tether leaves the reel at a
    # defined azimuth (straight above it the angle sensors cannot tell one)
    start = resume_at_m if resume_at_m is not None else _pad(mission)
    try:
        sim_cfg = SimConfig(
            tether_origin_m=origin,
            start_m=start,
            start_contacts_m=tuple(resume_contacts_m) if resume_at_m is not None else (),
            vehicle_radius_m=mission.vehicle_radius_m,
            **{"reel_length_m": mission.max_tether_length_m, **overrides},
        )
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"vehicle.settings: {exc}") from None
    return SimVehicle(grid=mission.obstacles, config=sim_cfg, seed=seed, realtime=True,
                      time_scale=time_scale, step_s=step_s)


def _pad(mission: Mission) -> Point:
    import math

    o = mission.tether_origin_m
    g = mission.obstacles
    mid = 0.5 * (g.origin_m + g.max_m)
    az = math.atan2(float(mid[1] - o[1]), float(mid[0] - o[0]))
    return (o[0] + 0.15 * math.cos(az), o[1] + 0.15 * math.sin(az), o[2] + 0.06)


def _sim_faults(value: Any) -> tuple[Any, ...]:
    """``vehicle.settings.faults``: sensor faults of the simulated world (tests, drills), each
    ``{kind: dropout | stale | stuck | encoder_spike, start_s, duration_s, magnitude}`` with
    ``start_s`` on the world's clock (seconds since the daemon connected, times time_scale)."""
    from hal.sim.world import Fault, FaultKind

    kinds = ", ".join(k.value for k in FaultKind)
    if not isinstance(value, list):
        raise ConfigError("vehicle.settings.faults: expected a list of faults")
    out = []
    for i, item in enumerate(value):
        key = f"vehicle.settings.faults[{i}]"
        if not isinstance(item, dict) or not set(item) <= {"kind", "start_s", "duration_s",
                                                           "magnitude"}:
            raise ConfigError(f"{key}: expected {{kind, start_s, duration_s, magnitude}}")
        try:
            kind = FaultKind(item.get("kind"))
        except ValueError:
            raise ConfigError(f"{key}.kind: expected one of {kinds}") from None
        nums = {}
        for name in ("start_s", "duration_s", "magnitude"):
            if name in item:
                v = item[name]
                if isinstance(v, bool) or not isinstance(v, int | float) or not v >= 0:
                    raise ConfigError(f"{key}.{name}: expected a number >= 0, got {v!r}"[:160])
                nums[name] = float(v)
        out.append(Fault(kind, nums.pop("start_s", 0.0), **nums))
    return tuple(out)


def _positive(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise ConfigError(f"vehicle.settings.{key}: expected a positive number, got {value!r}")
    return float(value)
