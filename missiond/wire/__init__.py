"""The Zenoh side of missiond, the one wire contract, a file per job: ``defaults`` (the default
endpoint, id and ground token; imports no zenoh, for parsers), ``contract`` (key expressions,
the JSON codec, the bounds), ``session`` (session config, the writer thread, the hand-offs to
the loop), ``daemon_bus`` (the daemon's side), ``client`` (``missiond cmd``, the dashboard,
tests and bench) and ``robot`` (the simulated world's scripted ground robot).

Keys (``<id>`` is the vehicle id, ``uav`` by default; see ``docs/protocol.md``)::

    missiond/<id>/telemetry     JSON samples at telemetry.rate_hz
    missiond/<id>/events        JSON: state transitions (kind "transition") and warnings
    missiond/<id>/cmd/<verb>    queryables: JSON in (the query payload), JSON out
    missiond/<id>/alive         the daemon's liveliness token (missiond/*/alive: the fleet)
    groundrobot/<id>/alive      the ground robot's token the daemon watches (configurable)
    missiond/<id>/reel          JSON puts from the ground robot: where the reel is

Threading: Zenoh's Python API has no asyncio. Its callbacks (queries, liveliness changes) run
on Zenoh threads and only hand off to the event loop with ``loop.call_soon_threadsafe``; they
never block and never call back into Zenoh, except that a query arriving while the command
queue is full is answered ``busy`` right there (so nothing is dropped silently). Everything the
daemon sends (telemetry, events, replies) goes through one writer thread, so a congested link
can stall that thread but never the control loop. Telemetry waits there in a bounded queue
that drops the *oldest* sample (a late sample is worth less than a fresh one); events and
replies are never dropped.
"""
