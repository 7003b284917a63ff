"""The reel's capacity and the executor's parameters, from the daemon config to the vehicle
and the executor: ``vehicle.reel_length_m`` (overrides each backend's ``reel_length_m``
setting; the simulated reel, whose default is the mission's tether.max_length),
``control.sag_compensation`` and the mission's acceptance radius."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from missiond.backends import make_vehicle
from missiond.config import ConfigError, DaemonConfig, VehicleConfig, parse_config
from missiond.daemon.service import Daemon
from missiond.mission import Mission, data_dir, load_mission

EXAMPLE = Path(__file__).resolve().parents[2] / "configs" / "missiond.yaml"


@pytest.fixture(scope="module")
def mission() -> Mission:
    return load_mission(str(data_dir() / "studio-relaxation.yaml"))


def test_reel_length_and_sag_compensation_parse_with_their_defaults() -> None:
    d = parse_config("id: uav\n", "m.yaml")
    assert d.vehicle.reel_length_m is None and d.sag_compensation is True
    assert DaemonConfig().sag_compensation is True
    cfg = parse_config("vehicle:\n  reel_length_m: 5.5\ncontrol:\n  sag_compensation: false\n",
                       "m.yaml")
    assert cfg.vehicle.reel_length_m == 5.5 and cfg.sag_compensation is False
    assert parse_config("vehicle: {reel_length_m: null}\n", "m.yaml").vehicle.reel_length_m is None
    # the shipped example states the default (no reel length: the backend's)
    example = parse_config(EXAMPLE.read_text(), str(EXAMPLE))
    assert example.vehicle.reel_length_m is None and example.sag_compensation is True


@pytest.mark.parametrize(("text", "message"), [
    ("vehicle:\n  reel_length_m: 0\n", "m.yaml:2: vehicle.reel_length_m: must be > 0, got 0"),
    ("vehicle:\n  reel_length_m: -3\n", "m.yaml:2: vehicle.reel_length_m: must be > 0"),
    ("vehicle:\n  reel_length_m: long\n",
     "m.yaml:2: vehicle.reel_length_m: expected a number, got 'long'"),
    ("vehicle:\n  reel_length_m: .inf\n",
     "m.yaml:2: vehicle.reel_length_m: expected a finite number"),
    ("control:\n  sag_compensation: yes please\n",
     "m.yaml:2: control.sag_compensation: expected true or false"),
    ("control:\n  sag: true\n", "m.yaml:2: control.sag: unknown key"),
])
def test_bad_values_are_named_by_file_line_and_field(text: str, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_config(text, "m.yaml")
    assert str(err.value).startswith(message), err.value


def test_the_sim_reel_is_the_missions_tether_unless_configured(mission: Mission) -> None:
    assert make_vehicle(VehicleConfig(), mission).reel_length_m() == mission.max_tether_length_m
    assert make_vehicle(VehicleConfig(settings={"reel_length_m": 4.0}),
                        mission).reel_length_m() == 4.0
    both = VehicleConfig(reel_length_m=3.0, settings={"reel_length_m": 4.0})
    assert make_vehicle(both, mission).reel_length_m() == 3.0
    with pytest.raises(ConfigError, match="vehicle.settings.reel_length_m: expected a positive"):
        make_vehicle(VehicleConfig(settings={"reel_length_m": 0}), mission)


@pytest.mark.parametrize(("backend", "url"), [
    ("fotokite", "tcp://127.0.0.1:1"), ("mavlink", "udpout://127.0.0.1:9"),
    ("mavsdk", "udpout://127.0.0.1:9"),
])
def test_the_configured_reel_overrides_the_backend_setting(
    mission: Mission, backend: str, url: str,
) -> None:
    if backend == "mavsdk":
        pytest.importorskip("mavsdk")
    unknown = make_vehicle(VehicleConfig(backend=backend, url=url), mission)
    assert unknown.reel_length_m() == math.inf
    setting = VehicleConfig(backend=backend, url=url, settings={"reel_length_m": 9.0})
    assert make_vehicle(setting, mission).reel_length_m() == 9.0
    both = VehicleConfig(backend=backend, url=url, reel_length_m=6.0,
                         settings={"reel_length_m": 9.0})
    assert make_vehicle(both, mission).reel_length_m() == 6.0
    with pytest.raises(ConfigError, match=f"{backend if backend != 'mavsdk' else 'mavlink'} "
                       "setting reel_length_m: expected a number > 0"):
        make_vehicle(VehicleConfig(backend=backend, url=url, settings={"reel_length_m": -1}),
                     mission)


@pytest.fixture
def daemon_of(tmp_path: Path) -> Iterator[list[Daemon]]:
    made: list[Daemon] = []
    yield made
    for d in made:  # never run: only its executors and the bus writer thread to release
        d.bus.close()
        d.journal.close()
        d.planner.close()


def test_the_executor_flies_with_the_missions_acceptance_radius_and_the_sag_setting(
    tmp_path: Path, mission: Mission, daemon_of: list[Daemon],
) -> None:
    from dataclasses import replace

    for sag in (True, False):
        cfg = parse_config(f"state_dir: {tmp_path / str(sag)}\ncontrol:\n"
                           f"  sag_compensation: {str(sag).lower()}\n", "m.yaml")
        d = Daemon(cfg)
        daemon_of.append(d)
        assert d.executor_config().sag_compensation is sag
        for radius in (0.25, 0.6):
            d.flight.mission = replace(mission, acceptance_radius_m=radius)
            ex = d.executor_config()
            assert ex.acceptance_radius_m == radius and ex.final_acceptance_radius_m == radius
            assert ex.sag_compensation is sag


def test_control_executor_lab_flies_with_the_labs_executor(mission: Mission) -> None:
    from missiond.daemon.service import executor_config

    assert parse_config("id: uav\n", "m.yaml").executor == "missiond"
    lab = parse_config("control:\n  executor: lab\n  rate_hz: 25\n", "m.yaml")
    ex = executor_config(lab, mission)
    # the lab's control law and rules (no sag correction), the mission's radius (as fly)
    assert ex.control_law == "lab" and ex.acceptance_radius_m == mission.acceptance_radius_m
    assert ex.sag_compensation is False and ex.control_rate_hz == 25.0
    ours = executor_config(parse_config("id: uav\n", "m.yaml"), mission)
    assert ours.control_law != "lab"
    assert ours.acceptance_radius_m == mission.acceptance_radius_m
    with pytest.raises(ConfigError, match=r"control\.executor.*'px4'"):
        parse_config("control:\n  executor: px4\n", "m.yaml")
    assert parse_config(EXAMPLE.read_text(), str(EXAMPLE)).executor == "missiond"
