"""The rmw_zenoh wire format without a session: type hashes, key expressions, tokens, QoS strings
and the attachment, against values ROS 2 Jazzy publishes.

Sources (see docs/ros2.md):
- the format: ros2/rmw_zenoh ``docs/design.md`` and ``rmw_zenoh_cpp/src/detail/``:
  ``liveliness_utils.cpp``, ``attachment_helpers.cpp``, ``qos.cpp`` at commits
  bfc065f8c80cc3bc4d1963dc44ac5a472460903a and ce92cb21be8bab2fd247a2f4180b008edcf246d1;
- the bytes: tokens, a data key and a sample attachment captured from rmw_zenoh_cpp 0.2.13 (ROS 2
  Jazzy's demo talker, listener and static_transform_publisher on domain 87), as quoted in public
  interoperability tests of other rmw_zenoh implementations;
- the hashes: the RIHS01 values in ROS 2 Jazzy's generated type support (``*__type_support.c`` /
  ``*__description.c``), e.g. ``std_msgs/msg/String`` in the rmw_zenoh key example above.
"""

from __future__ import annotations

import zenoh
import zenoh.ext

from missiond.ros2 import types, wire

ZID = "78cf7f7f723020cd89f943acf3eb2710"
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
TALKER_NODE = f"@ros2_lv/87/{ZID}/0/0/NN/%/%/talker"
TALKER_CHATTER = (f"@ros2_lv/87/{ZID}/0/11/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
                  f"{STRING_HASH}/::,7:,:,:,,")
STATIC_TF_QOS = ":1:,1:,:,:,,"  # static_transform_publisher's /tf_static (transient local, depth 1)
LISTENER_QOS = "::,10:,:,:,,"  # the listener's subscription: rclcpp's default profile
TALKER_GET_PARAMETERS_QOS = "::,1000:,:,:,,"  # a service server, rclcpp's services profile
CHATTER_KEY = f"87/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
CHATTER_ATTACHMENT = bytes.fromhex(
    "0300000000000000dca5f02d39ace8181031b1bb10e2fda68e3b7018e216540748")

KNOWN_HASHES = {
    "std_msgs/msg/String": STRING_HASH,
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "geometry_msgs/msg/PoseArray":
        "RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0",
    "std_srvs/srv/Trigger":
        "RIHS01_eeff2cd6fa5ad9d27cdf4dec64818317839b62f212a91e6b5304b634b2062c5f",
    "service_msgs/msg/ServiceEventInfo":
        "RIHS01_41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45",
}


def test_type_hashes_are_the_ones_ros2_jazzy_publishes() -> None:
    for ros_type, known in KNOWN_HASHES.items():
        assert types.type_hash(ros_type) == known, ros_type


def test_data_key_is_domain_name_dds_type_and_hash() -> None:
    assert wire.data_key(87, "/chatter", "std_msgs/msg/String", STRING_HASH) == CHATTER_KEY
    assert wire.data_key(0, "/uav/pose", types.POSE_STAMPED, "H") == \
        "0/uav/pose/geometry_msgs::msg::dds_::PoseStamped_/H"
    assert wire.dds_type_name("std_srvs/srv/Trigger") == "std_srvs::srv::dds_::Trigger_"


def test_tokens_are_the_ones_rmw_zenoh_declares() -> None:
    talker = wire.NodeInfo(domain_id=87, zid=ZID, node_id=0, namespace="/", name="talker")
    assert talker.token() == TALKER_NODE
    chatter = wire.entity_token(talker, 11, wire.PUBLISHER, "/chatter", "std_msgs/msg/String",
                                STRING_HASH, wire.Qos(depth=7))
    assert chatter == TALKER_CHATTER
    uav = wire.NodeInfo(domain_id=0, zid=ZID, node_id=0, namespace="/uav1", name="missiond")
    assert uav.token() == f"@ros2_lv/0/{ZID}/0/0/NN/%/%uav1/missiond"
    assert wire.entity_token(uav, 3, wire.SERVICE, "/uav1/land", types.TRIGGER, "H",
                             wire.SERVICE_QOS) == (
        f"@ros2_lv/0/{ZID}/0/3/SS/%/%uav1/missiond/%uav1%land/std_srvs::srv::dds_::Trigger_/H/"
        + TALKER_GET_PARAMETERS_QOS)


def test_qos_strings_are_relative_to_rmw_zenohs_default_profile() -> None:
    assert wire.TOPIC_QOS.keyexpr() == LISTENER_QOS
    assert wire.LATCHED_QOS.keyexpr() == STATIC_TF_QOS
    assert wire.SERVICE_QOS.keyexpr() == TALKER_GET_PARAMETERS_QOS
    assert wire.Qos(reliability=wire.BEST_EFFORT, depth=5).keyexpr() == "2::,5:,:,:,,"
    assert wire.RMW_ZENOH_DEFAULT_QOS.keyexpr() == "::,:,:,:,,"


def test_attachment_is_rmw_zenohs_bytes() -> None:
    seq, stamp_ns, gid = wire.decode_attachment(CHATTER_ATTACHMENT)
    assert seq == 3 and len(gid) == 16 and stamp_ns > 1_700_000_000 * 10**9
    assert wire.encode_attachment(seq, stamp_ns, gid) == CHATTER_ATTACHMENT
    # Zenoh's own serializer reads it as (int64, int64, a byte sequence), as zenoh-cpp writes it
    ours = wire.encode_attachment(42, 1_797_000_000_123_456_789, bytes(range(16)))
    assert zenoh.ext.z_deserialize(tuple[zenoh.ext.Int64, zenoh.ext.Int64, bytes],
                                   zenoh.ZBytes(ours)) == (42, 1_797_000_000_123_456_789,
                                                           bytes(range(16)))


def test_names_are_mangled_and_checked() -> None:
    assert wire.mangle("/uav/pose") == "%uav%pose" and wire.demangle("%uav%pose") == "/uav/pose"
    assert wire.fully_qualified("/uav", "pose") == "/uav/pose"
    assert wire.fully_qualified("/", "pose") == "/pose"
    assert wire.check_namespace("uav1/") == "/uav1"
    for bad in ("/a//b", "/1x", "/a-b"):
        try:
            wire.check_namespace(bad)
        except wire.WireError:
            continue
        raise AssertionError(f"{bad!r} accepted")
