"""How much simulated time a wall-clock interval is worth when the world runs time-scaled.

``time_scale`` speeds up the world's own pace (a test flies a 60 s mission in 15 s). A host
stall (a loaded CI machine, a garbage collection) is not part of that pace: scaled, a 0.1 s
stall at ``time_scale`` 4 would hold the last command for 0.4 s of flight, four times what the
same stall costs a real vehicle, and the world would be harsher than physics in a way that
depends on the machine, not the controller. So beyond ``STALL_S`` of wall time per step the
world advances one for one, exactly as it does at ``time_scale`` 1 (where nothing changes).
"""

from __future__ import annotations

STALL_S = 0.05
"""Wall time per world step beyond which the host is stalled (five nominal 10 ms steps)."""


def world_advance_s(wall_elapsed_s: float, time_scale: float, stall_s: float = STALL_S) -> float:
    """Simulated seconds for ``wall_elapsed_s`` of wall time: scaled up to ``stall_s``, one
    for one beyond it (and simply scaled when the world runs at or below real time)."""
    if time_scale <= 1.0:
        return wall_elapsed_s * time_scale
    paced_s = min(wall_elapsed_s, stall_s)
    return paced_s * time_scale + (wall_elapsed_s - paced_s)
