"""``hal.backends.make_driver``: the one way from a driver's name, URL and settings mapping to
a ``Vehicle``."""

from __future__ import annotations

import math

import pytest

from hal.backends import BACKENDS, DRIVERS, SIM, URL_HINTS, make_driver
from hal.fotokite import FotokiteVehicle
from hal.mavlink import MavlinkVehicle

ORIGIN = (1.0, 2.0, 0.5)


def test_every_driver_has_a_url_hint_and_the_sim_is_a_backend() -> None:
    assert set(URL_HINTS) == set(DRIVERS)
    assert BACKENDS == (SIM, *DRIVERS)


def test_the_fotokite_driver_takes_its_settings_and_no_origin() -> None:
    v = make_driver("fotokite", "tcp://127.0.0.1:1", {"m_per_tick": 0.003, "reel_length_m": 7},
                    tether_origin_m=ORIGIN)
    assert isinstance(v, FotokiteVehicle)
    assert v.settings.calibration.m_per_tick == 0.003
    assert v.reel_length_m() == 7.0


def test_the_mavlink_drivers_default_their_origin_to_the_reel() -> None:
    v = make_driver("mavlink", "udpout://127.0.0.1:9", {}, tether_origin_m=ORIGIN)
    assert isinstance(v, MavlinkVehicle)
    assert v.settings.tether_origin_m == ORIGIN
    assert v.reel_length_m() == math.inf
    given = make_driver("mavlink", "udpout://127.0.0.1:9", {"tether_origin_m": [0, 0, 1]},
                        tether_origin_m=ORIGIN)
    assert isinstance(given, MavlinkVehicle)
    assert given.settings.tether_origin_m == (0.0, 0.0, 1.0)
    pytest.importorskip("mavsdk")
    from hal.mavsdk_backend import MavsdkVehicle

    sdk = make_driver("mavsdk", "udpout://127.0.0.1:9", {"heartbeat_timeout_s": 2},
                      tether_origin_m=ORIGIN)
    assert isinstance(sdk, MavsdkVehicle)
    assert sdk.settings.heartbeat_timeout_s == 2.0


def test_unknown_names_settings_and_urls_are_value_errors() -> None:
    with pytest.raises(ValueError, match="unknown vehicle driver 'px4'; expected one of"):
        make_driver("px4", "udpout://127.0.0.1:9", {}, tether_origin_m=ORIGIN)
    with pytest.raises(ValueError, match="unknown fotokite setting"):
        make_driver("fotokite", "tcp://127.0.0.1:1", {"tether_origin_m": [0, 0, 0]},
                    tether_origin_m=ORIGIN)
    with pytest.raises(ValueError, match="expected udpout://host:port"):
        make_driver("mavlink", "tcp://127.0.0.1:1", {}, tether_origin_m=ORIGIN)
