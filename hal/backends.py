"""The vehicle backends by name, and the one way from a driver's URL and settings to a
``Vehicle``.

``missiond.backends`` (the daemon's composition root) builds the simulated vehicle from the
mission and every driver through ``make_driver``. Drivers are imported when one is made, so a
ground station without MAVSDK can still fly a Fotokite, and reading the names costs nothing.
Add a backend: its name in ``DRIVERS``, a URL hint in ``URL_HINTS``, a branch in
``make_driver``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hal.vehicle import Vehicle

Point = tuple[float, float, float]

SIM = "sim"                                  # the in-process simulated world
DRIVERS = ("fotokite", "mavlink", "mavsdk")  # the backends behind a wire protocol
BACKENDS = (SIM, *DRIVERS)

# what a driver's URL looks like, for the error that asks for one
URL_HINTS = {
    "fotokite": "tcp://host:port or serial:///dev/ttyACM0?baud=115200",
    "mavlink": "udpin://0.0.0.0:14540 or udpout://host:port",
    "mavsdk": "udpout://host:port",
}


def make_driver(name: str, url: str, settings: Mapping[str, Any], *,
                tether_origin_m: Point) -> Vehicle:
    """The driver ``name`` (one of ``DRIVERS``) on ``url`` with its ``settings`` (the daemon's
    flat ``vehicle.settings`` mapping). ``tether_origin_m`` is the reel's world position, the
    default of the MAVLink backends' setting of that name (they fly Cartesian setpoints; the
    Fotokite flies tether coordinates and needs none).

    Raises ``ValueError`` for an unknown name, an unknown or bad setting or a bad URL, and
    ``ImportError`` when the driver's libraries are missing here."""
    if name == "fotokite":
        from hal import fotokite

        return fotokite.FotokiteVehicle(url, fotokite.settings_from_mapping(settings))
    if name in ("mavlink", "mavsdk"):
        from hal.mavlink_link import settings_from_mapping

        mav = settings_from_mapping({"tether_origin_m": tether_origin_m, **settings})
        if name == "mavlink":
            from hal.mavlink import MavlinkVehicle

            return MavlinkVehicle(url, mav)
        from hal.mavsdk_backend import MavsdkVehicle

        return MavsdkVehicle(url, mav)
    raise ValueError(f"unknown vehicle driver {name!r}; expected one of {', '.join(DRIVERS)}")
