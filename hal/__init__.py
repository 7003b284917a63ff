"""Hardware abstraction: the `Vehicle` protocol, its value types, and the backends behind it.

Imports point one way: ``missiond -> hal -> planners``.

A room per job:
- the contract: ``vehicle`` (the protocol), ``types``, ``camera``, ``errors``, ``backends``
  (by name, from a URL);
- the Fotokite Pro: ``fotokite`` (the driver: settings, link and the ``Vehicle`` methods),
  ``fotokite_protocol`` (the serial lines as values), ``fotokite_state`` (what it keeps
  between lines);
- MAVLink: ``mavlink`` (the driver), ``mavlink_link`` (the UDP endpoint), ``mavlink_state``,
  ``mavlink_conventions``; ``mavsdk_backend`` (MAVSDK 4);
- shared by the drivers: ``_settings``, ``_streams``, ``_tasks``;
- ``sim/``: the simulated world and its vehicle.
"""
