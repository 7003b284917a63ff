"""The ROS 2 types missiond speaks, from rosbags' Jazzy typestore: CDR (de)serialisation and the
RIHS01 type hashes (the SHA-256 of the type description, as rosidl computes it).

The Jazzy store lacks the service types, so ``std_srvs/srv/Trigger`` and missiond's own
``missiond_msgs/srv/GoTo`` are registered here the way rosidl describes a service: request,
response and event message (``service_msgs/ServiceEventInfo info``, ``request[<=1]``,
``response[<=1]``) and a service-level type with ``request_message``, ``response_message`` and
``event_message``, whose hash is the one in the service's keys and tokens.
"""

from __future__ import annotations

from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Nodetype, Typestore

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
PATH = "nav_msgs/msg/Path"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
TRIGGER = "std_srvs/srv/Trigger"
GOTO = "missiond_msgs/srv/GoTo"

# the .srv texts (docs/ros2.md shows GoTo's as the interface package to build on the robot)
SERVICE_DEFINITIONS = {
    TRIGGER: ("", "bool success\nstring message\n"),
    GOTO: ("geometry_msgs/PoseStamped goal\n", "bool success\nstring message\n"),
}

_EVENT_FIELDS = (
    "service_msgs/msg/ServiceEventInfo info\n"
    "{srv}_Request[<=1] request\n"
    "{srv}_Response[<=1] response\n"
)
_SERVICE_FIELDS = (
    "{srv}_Request request_message\n{srv}_Response response_message\n{srv}_Event event_message\n"
)


def _service_names(obj: Any) -> Any:
    """rosbags files ``pkg/srv/X`` parsed from msg text as ``pkg/srv/msg/X``; put them back."""
    if isinstance(obj, str):
        return obj.replace("/srv/msg/", "/srv/")
    if isinstance(obj, tuple):
        return tuple(_service_names(x) for x in obj)
    if isinstance(obj, list):
        return [_service_names(x) for x in obj]
    if isinstance(obj, dict):
        return {_service_names(k): _service_names(v) for k, v in obj.items()}
    return obj


def _char_is_uint8(store: Typestore, typename: str) -> None:
    """In ROS 2 .msg files ``char`` is uint8 (rosidl describes it as FIELD_TYPE_UINT8); the
    store keeps ``char``, which would change the hash of ``service_msgs/ServiceEventInfo``
    (``char[16] client_gid``) and so of every service."""
    consts, fields = store.fielddefs[typename]
    fixed = []
    for name, desc in fields:
        if desc[0] == Nodetype.ARRAY and desc[1][0] == (Nodetype.BASE, ("char", 0)):
            desc = (Nodetype.ARRAY, ((Nodetype.BASE, ("uint8", 0)), desc[1][1]))
        fixed.append((name, desc))
    store.fielddefs[typename] = (consts, fixed)


def make_typestore() -> Typestore:
    """Jazzy's types plus the services above."""
    store = get_typestore(Stores.ROS2_JAZZY)
    _char_is_uint8(store, "service_msgs/msg/ServiceEventInfo")
    defs: dict[str, Any] = {}
    for srv, (request, response) in SERVICE_DEFINITIONS.items():
        parts = (("_Request", request), ("_Response", response),
                 ("_Event", _EVENT_FIELDS.format(srv=srv)), ("", _SERVICE_FIELDS.format(srv=srv)))
        for suffix, text in parts:
            defs.update(_service_names(get_types_from_msg(text, srv + suffix)))
    store.register(defs)
    return store


STORE = make_typestore()
MSG = STORE.types  # the message classes by ROS type name


def type_hash(ros_type: str) -> str:
    """``RIHS01_<sha256 hex>`` of a message or (service-level) service type."""
    return STORE.hash_rihs01(ros_type)


def serialize(message: Any, ros_type: str) -> bytes:
    """CDR (little endian, with the 4-byte encapsulation header) as rmw_zenoh sends it."""
    return bytes(STORE.serialize_cdr(message, ros_type))


def deserialize(data: bytes, ros_type: str) -> Any:
    return STORE.deserialize_cdr(data, ros_type)


def message_definition(ros_type: str) -> str:
    """The concatenated .msg text (``MSG:`` sections) of a type, as bags and decoders take it."""
    return STORE.generate_msgdef(ros_type, ros_version=2)[0]
