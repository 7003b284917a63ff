"""The one exception root of missiond.

It lives in the lowest layer so that ``planners``, ``hal`` and ``missiond`` share it while
imports keep pointing one way (``missiond -> hal -> planners``). Planning *outcomes* are
values (``planners.plan.PlanStatus``); exceptions are for misuse and bad input.
"""

from __future__ import annotations


class MissiondError(Exception):
    """Root of every error missiond raises on purpose."""


class InputError(MissiondError, ValueError):
    """Bad user input (a map, mission, plan or command); the message names the field and value."""
