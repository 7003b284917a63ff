"""The ``ros2`` section of the daemon config: defaults, the namespace that follows the id, and
one-line errors naming file:line, the field and the value."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from missiond.config import ConfigError, DaemonConfig, load_config, parse_config, with_overrides

EXAMPLE = Path(__file__).resolve().parents[2] / "configs" / "missiond.yaml"
REPO = EXAMPLE.parents[1]


def test_ros2_is_off_by_default_and_the_example_config_says_so() -> None:
    d = DaemonConfig()
    assert (d.ros2.enabled, d.ros2.domain_id, d.ros2_namespace, d.ros2.reel_pose_topic) == \
        (False, 0, "/uav", "")
    assert load_config(str(EXAMPLE)).ros2 == d.ros2


def test_the_namespace_defaults_to_the_id_and_follows_an_id_override() -> None:
    cfg = parse_config("id: uav1\nros2:\n  enabled: true\n  domain_id: 232\n"
                       "  reel_pose_topic: /robot/reel_pose\n", "m.yaml")
    assert (cfg.ros2.enabled, cfg.ros2.domain_id, cfg.ros2_namespace) == (True, 232, "/uav1")
    assert cfg.ros2.reel_pose_topic == "/robot/reel_pose"
    assert with_overrides(cfg, vehicle_id="uav2").ros2_namespace == "/uav2"
    named = parse_config("ros2: {namespace: fleet/uav/}\n", "m.yaml")
    assert with_overrides(named, vehicle_id="uav2").ros2_namespace == "/fleet/uav"


@pytest.mark.parametrize(("text", "message"), [
    ("ros2: {domain_id: 233}",
     "m.yaml:1: ros2.domain_id: must be <= 232 (ROS_DOMAIN_ID), got 233"),
    ("ros2: {domain_id: -1}", "m.yaml:1: ros2.domain_id: must be >= 0, got -1"),
    ("ros2: {domain_id: '7'}", "m.yaml:1: ros2.domain_id: expected an integer, got '7'"),
    ("ros2: {enabled: yes please}",
     "m.yaml:1: ros2.enabled: expected true or false, got 'yes please'"),
    ("ros2:\n  namespace: /uav//1\n",
     "m.yaml:2: ros2.namespace: '/uav//1' is not a ROS namespace; each part must be "
     "[A-Za-z_][A-Za-z0-9_]*, e.g. /uav"),
    ("ros2: {reel_pose_topic: robot/reel-pose}",
     "m.yaml:1: ros2.reel_pose_topic: 'robot/reel-pose' is not a ROS topic name; each part "
     "must be [A-Za-z_][A-Za-z0-9_]*, e.g. /robot/reel_pose"),
    ("id: uav-2\nros2:\n  enabled: true\n",
     "m.yaml:3: ros2.namespace: the default /<id> '/uav-2' is not a ROS namespace (each part "
     "must be [A-Za-z_][A-Za-z0-9_]*); set ros2.namespace"),
    ("ros2: {enable: true}",
     "m.yaml:1: ros2.enable: unknown key; expected one of enabled, domain_id, namespace, "
     "reel_pose_topic"),
])
def test_bad_ros2_values_are_one_line_config_errors_naming_field_and_value(
        text: str, message: str) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config(text, "m.yaml")
    assert str(exc.value) == message


def test_an_id_override_that_is_no_ros_name_needs_a_namespace() -> None:
    cfg = parse_config("ros2: {enabled: true}", "m.yaml")
    with pytest.raises(ConfigError, match=r"^--id: the default /<id> '/9uav' is not a ROS "
                       r"namespace .*; set ros2.namespace$"):
        with_overrides(cfg, vehicle_id="9uav")
    named = parse_config("ros2: {enabled: true, namespace: /uav9}", "m.yaml")
    assert with_overrides(named, vehicle_id="9uav").ros2_namespace == "/uav9"


def test_reading_the_config_and_building_a_disabled_daemon_import_no_ros_types() -> None:
    code = ("import sys; import missiond.config, missiond.daemon.service; "
            "print(sorted(m for m in sys.modules if m.startswith(('rosbags', 'missiond.ros2.'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         check=True, timeout=60)
    assert out.stdout.strip() == "['missiond.ros2.wire']", out.stdout
