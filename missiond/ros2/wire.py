"""The rmw_zenoh wire format (ROS 2 Jazzy, rmw_zenoh_cpp 0.2.x): names, key expressions,
liveliness tokens, QoS strings and the sample attachment. Pure functions, no Zenoh session.

As defined by ros2/rmw_zenoh's ``docs/design.md`` and ``rmw_zenoh_cpp/src/detail/``
(``liveliness_utils.cpp``: ``TopicInfo``, ``Entity``, ``qos_to_keyexpr``, ``mangle_name``;
``attachment_helpers.cpp``; ``qos.cpp``), read at ros2/rmw_zenoh commit
bfc065f8c80cc3bc4d1963dc44ac5a472460903a and at ce92cb21be8bab2fd247a2f4180b008edcf246d1
(March 2025, after the port to zenoh-cpp 1.x); the Jazzy release's exact bytes (the attachment
without field names, ``VOLATILE`` as the default durability the QoS string is relative to) are
checked against captures of rmw_zenoh_cpp 0.2.13 (see ``docs/ros2.md``).

Data key expression (``TopicInfo``)::

    <domain_id>/<fully qualified name without leading or trailing '/'>/<DDS type name>/<type hash>
    0/uav/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_10f3...

Liveliness token (``Entity``; every name with '/' mangled to '%', an empty enclave is '%')::

    @ros2_lv/<domain>/<zid>/<node id>/<entity id>/<NN|MP|MS|SS|SC>/<enclave>/<namespace>/<node>
        [/<topic name>/<DDS type name>/<type hash>/<QoS>]
"""

from __future__ import annotations

import hashlib
import re
import struct
import time
from dataclasses import dataclass

ADMIN_SPACE = "@ros2_lv"
NODE = "NN"
PUBLISHER = "MP"
SUBSCRIPTION = "MS"
SERVICE = "SS"
CLIENT = "SC"
SLASH_REPLACEMENT = "%"
GID_SIZE = 16  # RMW_GID_STORAGE_SIZE in Jazzy

# rmw QoS enum values (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2


class WireError(ValueError):
    """A name, token or attachment that does not fit the rmw_zenoh format."""


@dataclass(frozen=True, slots=True)
class Qos:
    """The QoS fields rmw_zenoh puts into a token (durations are left at their defaults:
    infinite deadline, lifespan and liveliness lease)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10

    def keyexpr(self) -> str:
        """``qos_to_keyexpr``: each field only where it differs from rmw_zenoh's default
        profile (reliable, volatile, keep-last, depth 42), ``:`` between policies, ``,``
        between a policy's parts: ``<rel>:<dur>:<hist>,<depth>:<deadline s>,<ns>:<lifespan
        s>,<ns>:<liveliness>,<lease s>,<ns>``."""
        default = RMW_ZENOH_DEFAULT_QOS

        def part(value: int, default_value: int) -> str:
            return "" if value == default_value else str(value)

        return (
            f"{part(self.reliability, default.reliability)}:"
            f"{part(self.durability, default.durability)}:"
            f"{part(self.history, default.history)},{part(self.depth, default.depth)}:"
            ",:,:,,"
        )


RMW_ZENOH_DEFAULT_QOS = Qos(reliability=RELIABLE, durability=VOLATILE, history=KEEP_LAST,
                            depth=42)
# rclcpp's default publisher profile (KeepLast(10), reliable, volatile): "::,10:,:,:,,"
TOPIC_QOS = Qos(depth=10)
# latched: a late subscriber gets the last sample from the publisher's cache
LATCHED_QOS = Qos(durability=TRANSIENT_LOCAL, depth=1)
# rclcpp's service profile as rmw_zenoh 0.2.13 announces it: "::,1000:,:,:,,"
SERVICE_QOS = Qos(depth=1000)


def mangle(name: str) -> str:
    """``mangle_name``: every '/' becomes '%' (a name stays one key expression chunk)."""
    return name.replace("/", SLASH_REPLACEMENT)


def demangle(chunk: str) -> str:
    return chunk.replace(SLASH_REPLACEMENT, "/")


def fully_qualified(namespace: str, name: str) -> str:
    """``/ns`` + ``pose`` -> ``/ns/pose`` (a name with a leading '/' is already absolute)."""
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}" if ns else f"/{name}"


# one part of a ROS name (rcl's rule, ASCII only: str.isalnum would let 'é' into a key)
_NAME_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _parts_ok(parts: list[str]) -> bool:
    return all(_NAME_PART.fullmatch(p) for p in parts)


def check_namespace(namespace: str) -> str:
    """A ROS namespace: '/' or '/a/b' (letters, digits, '_'; no trailing '/')."""
    ns = namespace if namespace.startswith("/") else "/" + namespace
    if ns != "/":
        ns = ns.rstrip("/")
        if not _parts_ok(ns[1:].split("/")):
            raise WireError(
                f"namespace {namespace!r}: each part must be [A-Za-z_][A-Za-z0-9_]*")
    return ns


def check_topic_name(name: str) -> str:
    """A topic name, absolute (``/robot/reel_pose``) or relative to the namespace
    (``reel_pose``): parts [A-Za-z_][A-Za-z0-9_]*, no empty part, no trailing '/' (rcl's
    ``~`` and ``{}`` substitutions are not supported)."""
    if not _parts_ok(name.removeprefix("/").split("/")):
        raise WireError(f"topic name {name!r}: each part must be [A-Za-z_][A-Za-z0-9_]*")
    return name


def check_node_name(name: str) -> str:
    if not _NAME_PART.fullmatch(name):
        raise WireError(f"node name {name!r}: must be [A-Za-z_][A-Za-z0-9_]*")
    return name


def dds_type_name(ros_type: str) -> str:
    """``std_msgs/msg/String`` -> ``std_msgs::msg::dds_::String_`` (the name rmw_zenoh puts in
    keys and tokens; a service's is its ``..._Response_`` name without ``Response_``)."""
    try:
        package, kind, name = ros_type.split("/")
    except ValueError:
        raise WireError(f"type {ros_type!r}: expected <package>/<msg|srv>/<Name>") from None
    return f"{package}::{kind}::dds_::{name}_"


def data_key(domain_id: int, name: str, ros_type: str, type_hash: str) -> str:
    """The key expression samples, queries and replies travel on (``TopicInfo``)."""
    return f"{domain_id}/{name.strip('/')}/{dds_type_name(ros_type)}/{type_hash}"


@dataclass(frozen=True, slots=True)
class NodeInfo:
    domain_id: int
    zid: str  # the session's id as Zenoh prints it (32 hex digits)
    node_id: int
    namespace: str
    name: str
    enclave: str = "/"

    def token(self) -> str:
        return entity_token(self, self.node_id, NODE)


def entity_token(node: NodeInfo, entity_id: int, kind: str, name: str = "", ros_type: str = "",
                 type_hash: str = "", qos: Qos | None = None) -> str:
    """The liveliness key expression of a node (``kind`` NN) or one of its entities."""
    parts = [ADMIN_SPACE, str(node.domain_id), node.zid, str(node.node_id), str(entity_id), kind,
             mangle(node.enclave), mangle(node.namespace), mangle(node.name)]
    if kind != NODE:
        if qos is None:
            raise WireError(f"{kind} token for {name!r} needs a QoS")
        parts += [mangle(name), dds_type_name(ros_type), type_hash, qos.keyexpr()]
    return "/".join(parts)


def entity_gid(token: str) -> bytes:
    """The 16-byte GID of an entity, derived from its token so it is stable and unique.

    rmw_zenoh uses XXH3-128 of the token; no maintained pure-Python XXH3 is a dependency here,
    so this is the first 16 bytes of its SHA-256. Receivers treat the GID as opaque (a
    subscriber's ``publisher_gid``, a reply's matching key), so only uniqueness matters."""
    return hashlib.sha256(token.encode()).digest()[:GID_SIZE]


# ------------------------------------------------------------------ attachment

_I64_PAIR = struct.Struct("<qq")


def encode_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """rmw_zenoh's attachment (``AttachmentData::serialize_to_zbytes``, zenoh-ext serializer):
    int64 LE sequence number, int64 LE source timestamp (ns since the Unix epoch), then the
    GID as a sequence: its length as LEB128 (one byte, 16) and its 16 bytes."""
    if len(gid) != GID_SIZE:
        raise WireError(f"gid must be {GID_SIZE} bytes, got {len(gid)}")
    return _I64_PAIR.pack(sequence_number, source_timestamp_ns) + bytes([GID_SIZE]) + gid


def decode_attachment(data: bytes) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp ns, gid) from an attachment; WireError if malformed."""
    if len(data) != _I64_PAIR.size + 1 + GID_SIZE or data[_I64_PAIR.size] != GID_SIZE:
        raise WireError(f"attachment of {len(data)} bytes is not seq, timestamp, 16-byte gid")
    seq, stamp = _I64_PAIR.unpack_from(data)
    return seq, stamp, bytes(data[_I64_PAIR.size + 1:])


def now_ns() -> int:
    return time.time_ns()
