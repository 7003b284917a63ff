"""What the operator sees: the terminal dashboard, the plots, progress bars for long runs.

The dashboard is in layers, so the screen can be tested without a terminal or a network:
``model`` (what has been heard), ``frame`` (a pure snapshot -> renderable), ``link`` (the
Zenoh feed, on ``missiond.wire.client.Client``) and ``dashboard`` (the app: frame loop and keys).
"""
