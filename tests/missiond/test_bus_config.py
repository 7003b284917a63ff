"""The daemon config (Zenoh section and the rest): defaults, the example file, overrides,
and errors that name file:line: field."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from missiond.config import (
    ConfigError,
    DaemonConfig,
    load_config,
    parse_config,
    with_overrides,
)
from missiond.daemon.failsafe import Action as FailsafeAction
from missiond.wire.contract import ground_token_key
from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_GROUND_TOKEN
from missiond.wire.session import CONNECT_RETRY, daemon_session_config, session_config

EXAMPLE = Path(__file__).resolve().parents[2] / "configs" / "missiond.yaml"


def test_example_config_spells_out_the_embedded_defaults() -> None:
    cfg = load_config(str(EXAMPLE))
    d = DaemonConfig()
    assert cfg.id == d.id == "uav"
    assert cfg.zenoh == d.zenoh and cfg.zenoh.listen == (DEFAULT_ENDPOINT,)
    assert cfg.failsafe == d.failsafe
    assert cfg.telemetry_rate_hz == d.telemetry_rate_hz == 20.0
    assert cfg.vehicle.backend == "sim"


def test_command_line_overrides_win() -> None:
    cfg = with_overrides(DaemonConfig(), vehicle_id="uav2", listen=["tcp/127.0.0.1:9000"],
                         connect=["tcp/10.0.0.2:7447"], state_dir="/tmp/s", autostart=True,
                         sim_time_scale=4.0, telemetry_rate_hz=50.0)
    assert cfg.id == "uav2" and cfg.zenoh.listen == ("tcp/127.0.0.1:9000",)
    assert cfg.zenoh.connect == ("tcp/10.0.0.2:7447",)
    assert cfg.autostart and cfg.state_dir == "/tmp/s" and cfg.telemetry_rate_hz == 50.0
    assert cfg.vehicle.settings["time_scale"] == 4.0
    assert cfg.ground_token_key == "groundrobot/uav2/alive"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("vehicle:\n  backend: mavlnk\n", ":2: vehicle.backend: unknown backend 'mavlnk'"),
        ("zenoh:\n  mode: mesh\n", ":2: zenoh.mode: unknown value 'mesh'"),
        ("zenoh:\n  listen: [7447]\n", ":2: zenoh.listen: expected Zenoh endpoints"),
        ("telemetry:\n  rate_hz: 0\n", ":2: telemetry.rate_hz: must be > 0"),
        ("failsafe:\n  on_sigterm: warn\n", ":2: failsafe.on_sigterm: unknown value 'warn'"),
        ("id: UAV One\n", ":1: id: 'UAV One' is not a key chunk"),
        ("telemtry: {}\n", ":1: telemtry: unknown key"),
        ("id: [\n", "YAML syntax error"),
    ],
)
def test_bad_config_names_file_line_and_field(text: str, words: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_config(text, "site.yaml")
    assert str(info.value).startswith("site.yaml")
    assert words in str(info.value)


def test_bad_overrides_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="--backend: unknown backend 'px5'"):
        with_overrides(DaemonConfig(), backend="px5")
    with pytest.raises(ConfigError, match="--listen"):
        with_overrides(DaemonConfig(), listen=["7447"])
    with pytest.raises(ConfigError, match="--id"):
        with_overrides(DaemonConfig(), vehicle_id="a/b")


def test_missing_config_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(str(tmp_path / "none.yaml"))


def test_failsafe_actions_and_zenoh_session_config() -> None:
    cfg = parse_config("failsafe:\n  ground_link_lost: land\nzenoh:\n  lease_ms: 1500\n", "x")
    assert cfg.failsafe.ground_link_lost is FailsafeAction.LAND
    z = daemon_session_config(cfg.zenoh)
    assert z.get_json("scouting/multicast/enabled") == "false"
    assert z.get_json("transport/link/tx/lease") == "1500"
    assert '"tcp/127.0.0.1:7447"' in z.get_json("listen/endpoints")


def test_failsafe_policy_section_and_shorthands_fold_into_one_policy() -> None:
    from missiond.config import ConfigError, DaemonConfig
    from missiond.daemon.failsafe import Action, Fault

    cfg = parse_config("failsafe:\n  policy:\n    stale_after_s: 0.3\n    actions:\n"
                       "      low_battery: {action: land, delay_s: 2}\n"
                       "  ground_link_lost: land\n", "m.yaml")
    pol = cfg.failsafe.policy
    assert pol.thresholds.stale_after_s == 0.3 and cfg.failsafe.stale_sensors_s == 0.3
    assert pol.policy(Fault.LOW_BATTERY).action is Action.LAND
    assert pol.policy(Fault.LOW_BATTERY).delay_s == 2.0
    # the shorthand acts at once, keeping the return's fallback
    assert pol.policy(Fault.GROUND_ROBOT_LINK_LOST).action is Action.LAND
    assert pol.policy(Fault.GROUND_ROBOT_LINK_LOST).delay_s == 0.0
    assert DaemonConfig().failsafe.policy.policy(Fault.GROUND_ROBOT_LINK_LOST).action is (
        Action.RETURN)
    for text, words in (
        ("failsafe:\n  policy: {actions: {ground_robot_link_lost: hold}}\n"
         "  ground_link_lost: land\n", "m.yaml:3: failsafe.ground_link_lost: also set as "
         "policy.actions.ground_robot_link_lost"),
        ("failsafe:\n  policy:\n    actions: {low_battery: fly}\n",
         "m.yaml:3: failsafe.policy.actions.low_battery: unknown value 'fly'"),
        ("failsafe:\n  stale_sensors: warn\n", "failsafe.stale_sensors: unknown value 'warn'"),
    ):
        with pytest.raises(ConfigError, match=re.escape(words)):
            parse_config(text, "m.yaml")


def test_the_wire_defaults_are_the_documented_ones() -> None:
    # docs/protocol.md: the daemon listens on tcp/127.0.0.1:7447; groundrobot/<id>/alive
    assert DEFAULT_ENDPOINT == "tcp/127.0.0.1:7447"
    assert ground_token_key(DEFAULT_GROUND_TOKEN, "uav2") == "groundrobot/uav2/alive"
    assert DaemonConfig().ground_token_key == ground_token_key(DEFAULT_GROUND_TOKEN, "uav")


def test_only_a_session_that_asks_keeps_redialling() -> None:
    assert session_config(connect=[DEFAULT_ENDPOINT]).get_json("connect/retry") == "null"
    retry = session_config(connect=[DEFAULT_ENDPOINT], retry_connect=True)
    assert json.loads(retry.get_json("connect/retry")) == CONNECT_RETRY
