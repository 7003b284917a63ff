"""Errors raised by vehicle backends; leaves also inherit the builtin they resemble."""

from __future__ import annotations

from planners.errors import MissiondError


class VehicleError(MissiondError):
    """A vehicle command failed; carries the call and the vehicle's own reason."""

    def __init__(self, message: str, *, call: str = "", reason: str = "") -> None:
        super().__init__(message)
        self.call = call
        self.reason = reason


class VehicleTimeout(VehicleError, TimeoutError):
    """The vehicle did not answer or stream within the stated time."""


class VehicleRejected(VehicleError):
    """The vehicle refused a command (e.g. take-off while not armed); ``reason`` is its text."""


class LinkLost(VehicleError, ConnectionError):
    """The link to the vehicle is gone (heartbeat or telemetry timeout, closed port)."""
