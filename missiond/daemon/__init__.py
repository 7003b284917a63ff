"""The missiond daemon (``missiond run``): ``service`` wires the parts and runs the control tick;
``api`` answers the command verbs; ``planning`` runs the planner thread; ``flown`` keeps the
flown path; ``senses`` feeds the failsafe monitor (``failsafe``); ``statemachine`` decides;
``telemetry`` publishes; ``journal`` survives restarts; ``ratelimit`` and ``sdnotify`` guard
the verbs and talk to systemd."""
