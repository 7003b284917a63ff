"""The composition root for vehicles: one function turns a backend name into a ``Vehicle``.

Backends are imported lazily, so a ground station without MAVSDK can still run the simulated
vehicle, and ``missiond --help`` stays fast. Add a backend by adding its name to ``BACKENDS``
and a branch to ``make_vehicle``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from missiond.config import ConfigError, VehicleConfig

if TYPE_CHECKING:
    from hal.vehicle import Vehicle
    from missiond.mission import Mission

BACKENDS = ("sim", "fotokite", "mavlink", "mavsdk")
DEFAULT_BACKEND = "sim"


def make_vehicle(cfg: VehicleConfig, mission: Mission) -> Vehicle:
    """The vehicle named by ``cfg.backend``; ``mission`` gives the sim its world.

    Raises ``ConfigError`` for an unknown backend or one that cannot be imported here.
    """
    name = cfg.backend
    if name == "sim":
        return _make_sim(cfg, mission)
    if name not in BACKENDS:
        raise ConfigError(
            f"vehicle.backend: unknown backend '{name}'; expected one of {', '.join(BACKENDS)}"
        )
    raise ConfigError(
        f"vehicle.backend: backend '{name}' is not available in this build yet "
        f"(url '{cfg.url}'); use 'sim'"
    )


def _make_sim(cfg: VehicleConfig, mission: Mission) -> Vehicle:
    from hal.sim import SimVehicle  # lazy: pulls in the simulated world

    raise NotImplementedError(SimVehicle)
