"""The wire's default names (the rest of ``missiond.wire`` uses them), apart from the
Zenoh session code so a command's parser can show them without importing zenoh or asyncio."""

from __future__ import annotations

DEFAULT_VEHICLE_ID = "uav"
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"  # where the daemon listens and clients connect
# the ground robot's liveliness token the daemon watches; "{id}" stands for the vehicle id
DEFAULT_GROUND_TOKEN = "groundrobot/{id}/alive"
