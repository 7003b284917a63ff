"""The missiond daemon (``missiond run``), one file per job.

``service`` wires the parts, runs the lifecycle and the one control tick and carries out the
state machine's effects; ``api`` is the verb table and the one dispatch; ``planning`` the
planner thread; ``flown`` the flown path and the return along it; ``senses`` what the failsafe
monitor (``failsafe``) is shown; ``statemachine`` decides, in the phases, events and effects
of ``events``; ``actions`` commands the vehicle;
``flight`` is the state they share; ``telemetry`` publishes; ``journal`` and ``restore``
survive restarts; ``lifecycle`` holds its life, tasks and vehicle factory; ``ratelimit`` and
``sdnotify`` guard the verbs and talk to systemd; ``remap`` (a new map mid-flight), ``reel``
(the ground robot moving the reel) and ``view`` (where to look from) decide what their
updates mean for the flight; ``warmup`` compiles the kernels ahead; ``ros2_node`` is the
ROS 2 face on the bus's session.
"""
