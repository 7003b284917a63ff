"""Held aloft while the reel drives, flying through the Fotokite ground-station peer
(``missiond simulate fotokite --reel-connect --truth-log``): the real daemon on the real
Fotokite driver, the peer's scripted ground robot over real Zenoh on loopback, the world's
truth log the judge.

The peer's world runs ``--time-scale`` times faster than the wall clock while its robot
stamps the reel's samples in Unix time; ``missiond run --backend fotokite --time-scale X``
tells the daemon the station's pace (1, a real one). The reel drives 3 m west under a vehicle
hovering on a straight tether a little off a wall; the vehicle's true position stays within
the acceptance radius of where it hovered the whole drive, with no collision.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.conftest import DaemonProcess, fotokite_peer_daemon, wait_status

# 7.26 x 5.28 x 2.97 m; a wall along the east side (x 6.27 to 7.26)
ROOM = {"name": "yard", "resolution": [0.33, 0.33, 0.297],
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [7.26, 5.28, 2.97]}}
WALL = {"min": [6.27, 0.0, 0.0], "max": [7.26, 5.28, 2.97]}
REEL = (5.0, 0.5, 0.05)
WEST = (2.0, 0.5, 0.05)  # the reel drives 3 m west, away from the wall
GOAL = (5.8, 3.3, 1.5)   # 0.47 m west of the wall: the vehicle (radius 0.2) clears it by 0.27
RADIUS_M = 0.3
PLAN_WAIT_S = 60.0
# simulated seconds after the take-off: the reel stands, then drives 3 m in DRIVE_S
STILL_S, DRIVE_S = 32.0, 12.0

MISSION = f"""
name: reel-hold-peer
map: yard.yaml
tether: {{origin: {list(REEL)}, max_length: 9.0}}
vehicle: {{radius: 0.2}}
start: [5.0, 3.0, 1.2]
goals: [{list(GOAL)}]
acceptance_radius: {RADIUS_M}
planner: {{kind: raycast, samples: 400, seed: 0}}
reel_path:
  - {{t: {STILL_S}, position: {list(REEL)}}}
  - {{t: {STILL_S + DRIVE_S}, position: {list(WEST)}}}
"""


def point(r: dict[str, str], prefix: str) -> tuple[float, float, float]:
    return (float(r[f"{prefix}x"]), float(r[f"{prefix}y"]), float(r[f"{prefix}z"]))


def hold_while_the_reel_drives(daemon: Callable[..., DaemonProcess], tmp_path: Path,
                               time_scale: float) -> dict[str, Any]:
    """Fly to the goal through the peer at ``time_scale`` (the daemon told it), hold there
    while the reel drives 3 m west; the truth while it drove (the worst distance from where
    the vehicle truly hovered, the most it went east towards the wall, collisions) and the
    daemon's state after."""
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "yard.yaml").write_text(json.dumps(
        {**ROOM, "obstacles": [{"box": WALL}]}))
    (tmp_path / "m" / "mission.yaml").write_text(MISSION)
    truth = tmp_path / "truth.csv"
    d = daemon(start=False)
    with fotokite_peer_daemon(d, tmp_path / "m" / "mission.yaml", time_scale, truth):
        with d.client() as c:
            assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
            assert c.cmd("start")["ok"]
            hover = wait_status(c, lambda s: s["state"] == "paused"
                                and "last waypoint reached" in s["reason"], 90.0, "the hover")
            assert math.dist(hover["tether_origin"], REEL) < 1e-6, hover  # not yet driving
            end = wait_status(c, lambda s: s["tether_origin"] is not None
                            and math.dist(s["tether_origin"], WEST) < 0.02,
                            120.0 / time_scale + 30.0, "the reel at its end")
            time.sleep(2.0 / time_scale)  # the vehicle settles after the robot stopped
            final = c.cmd("status")
        d.kill()  # the hover ends here: landing on SIGTERM is not under test
    with truth.open() as fh:
        rows = list(csv.DictReader(fh))
    # where the vehicle truly hovered: the last sample before the reel moved
    before = [r for r in rows if math.dist(point(r, "reel_"), REEL) <= 0.01]
    moving = [r for r in rows if math.dist(point(r, "reel_"), REEL) > 0.01]
    assert before and len(moving) > 50, (len(before), len(moving))
    held = point(before[-1], "true_")
    worst = max(math.dist(point(r, "true_"), held) for r in moving)
    east = max(float(r["true_x"]) for r in moving) - held[0]
    out = {"worst_m": round(worst, 3), "toward_wall_m": round(east, 3),
           "collisions": sum(r["collision"] != "0" for r in rows),
           "state": final["state"], "reason": final["reason"]}
    print(json.dumps(out))
    assert end["reel"]["refused"] == 0, end["reel"]
    return out


@pytest.mark.slow
def test_held_through_the_fotokite_peer_while_the_reel_drives_3_m_the_vehicle_stays_put(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    """At time scale 4 (the demo's). Before the daemon could be told the station's pace it
    fed the reel's velocity forward 4x too fast (per wall-clock second to a world 4x faster)
    and the driver paid out a quarter of the tether asked: the vehicle went 0.3 m east,
    against the reel, into the wall 2.8 s of world time into the drive (a collision in the
    truth log) while the daemon reported holding."""
    got = hold_while_the_reel_drives(daemon, tmp_path, 4.0)
    assert got["collisions"] == 0, got
    assert got["worst_m"] < RADIUS_M, got
    assert got["state"] == "paused", got

