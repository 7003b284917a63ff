"""Hardware abstraction: the `Vehicle` protocol, its value types, and the backends behind it.

Imports point one way: ``missiond -> hal -> planners``.
"""
