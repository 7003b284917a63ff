"""Errors raised by vehicle backends; leaves also inherit the builtin they resemble."""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Coroutine, Mapping
from typing import Any, ParamSpec, TypeVar

from hal.types import FlightPhase
from planners.errors import MissiondError

P = ParamSpec("P")
R = TypeVar("R")


class VehicleError(MissiondError):
    """A vehicle command failed; carries the call (``"take_off"``), what it was asked
    (``arguments``: ``{"timeout_s": 30.0}``; None when raised outside a vehicle command) and the
    vehicle's own reason."""

    def __init__(self, message: str, *, call: str = "", reason: str = "",
                 arguments: Mapping[str, object] | None = None) -> None:
        super().__init__(message)
        self.call = call
        self.reason = reason
        self.arguments = dict(arguments) if arguments is not None else None


class VehicleTimeout(VehicleError, TimeoutError):
    """The vehicle did not answer or stream within the stated time."""


class VehicleRejected(VehicleError):
    """The vehicle refused a command (e.g. take-off while not armed); ``reason`` is its text."""


class LinkLost(VehicleError, ConnectionError):
    """The link to the vehicle is gone (heartbeat or telemetry timeout, closed port)."""


def require_link(call: str, endpoint: object, *, connected: bool, lost: str | None) -> None:
    """``LinkLost`` naming ``call`` unless the link to ``endpoint`` is open (``connected``) and
    not lost (``lost``: why it was, or None)."""
    if not connected:
        raise LinkLost(f"{call}: {endpoint} is not connected", call=call, reason="not connected")
    if lost is not None:
        raise LinkLost(f"{call}: link to {endpoint} lost: {lost}", call=call, reason=lost)


# the phases in which a vehicle takes a setpoint or rates: in the air, not taking off or landing
AIRBORNE = (FlightPhase.FLYING, FlightPhase.HOLDING)


def require_airborne(call: str, phase: FlightPhase) -> None:
    """``VehicleRejected`` naming ``call`` and ``phase`` unless ``phase`` is in ``AIRBORNE``."""
    if phase not in AIRBORNE:
        raise VehicleRejected(f"cannot {call} while {phase.value}", call=call, reason=phase.value)


def carries_arguments(
    command: Callable[P, Coroutine[Any, Any, R]],
) -> Callable[P, Coroutine[Any, Any, R]]:
    """Decorate a backend's vehicle command: a ``VehicleError`` it raises carries the
    arguments the command was called with (and its name, when the raise site gave none). The
    innermost decorated command wins (``steer`` failing in ``command`` names ``command`` and
    its setpoint). Costs nothing until an error."""
    signature = inspect.signature(command)

    @functools.wraps(command)
    async def asked(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return await command(*args, **kwargs)
        except VehicleError as exc:
            if exc.arguments is None:
                bound = signature.bind(*args, **kwargs)
                bound.apply_defaults()
                exc.arguments = {k: v for k, v in bound.arguments.items() if k != "self"}
                exc.call = exc.call or command.__name__
            raise

    return asked
