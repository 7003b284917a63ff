"""Maps from the robot, end to end: the real daemon, the in-process simulated vehicle and
``map`` commands over real Zenoh on loopback.

A wall sent across the route still ahead is replanned around from where the vehicle is, the
new plan is flown and the simulated world, which was given the wall too, records no collision
(its truth log, every sample). A map without the shaft the tether is wrapped on (a robot's
OctoMap ``.bt``) makes the current contact impossible: the daemon holds, says why, and refuses
to resume (the simulated world lost the shaft with the map, and its tether went straight). On
the ground a map that breaks the plan drops it, and bad maps are refused in one line while the
daemon keeps answering. Telemetry and status carry the map's digest.
"""

from __future__ import annotations

import csv
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from missiond.mission import load_map, map_digest, parse_yaml_map
from missiond.wire.client import Client
from missiond.wire.contract import events_key, telemetry_key
from tests.conftest import DaemonProcess, Status, wait_status

ROOM = {"name": "room", "resolution": [0.33, 0.33, 0.297],
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [3.3, 3.3, 2.97]}}
# across the route (x 2.4, y 0.6 -> 2.7), one voxel deep (y 1.65-1.98), from x 1.98 to the far
# wall: the way round is through x < 1.65, and the reel (0, 0) still sees the goal past it
WALL = {"min": [1.98, 1.65, 0.0], "max": [3.3, 1.98, 2.97]}
SHAFT = {"min": [1.32, 1.32, 0.0], "max": [1.65, 1.65, 2.97]}
PLAN_WAIT_S = 60.0  # a cold numba cache compiles the planner kernels on the first plan


def map_yaml(*boxes: dict[str, list[float]], name: str = "room") -> str:
    return json.dumps({**ROOM, "name": name,
                       "obstacles": [{"box": b} for b in boxes]})  # JSON is YAML


def digest_of(text: str) -> str:
    return map_digest(parse_yaml_map(text, "test"))


class Log:
    """Everything published on one key, in arrival order."""

    def __init__(self, c: Client, key: str) -> None:
        self.items: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        c.subscribe(key, self._add)

    def _add(self, e: dict[str, Any]) -> None:
        with self._lock:
            self.items.append(e)

    def where(self, pred: Callable[[dict[str, Any]], bool]) -> list[dict[str, Any]]:
        with self._lock:
            return [e for e in self.items if pred(e)]


def daemon_on(daemon: Callable[..., DaemonProcess], tmp_path: Path, mission: str) -> DaemonProcess:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "mission.yaml").write_text(mission)
    (tmp_path / "m" / "room.yaml").write_text(map_yaml(name="room"))
    (tmp_path / "m" / "studio.yaml").write_text(map_yaml(SHAFT, name="studio"))
    truth = tmp_path / "truth.csv"
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text(json.dumps({
        "mission": str(tmp_path / "m" / "mission.yaml"),
        "missions_dir": str(tmp_path / "m"),
        "vehicle": {"settings": {"time_scale": 4.0, "truth_log_path": str(truth)}},
        "failsafe": {"on_complete": "hold"},
    }))
    return daemon(extra_args=["--config", str(cfg)])


def map_cmd(c: Client, args: dict[str, Any]) -> Status:
    """``map`` once past its rate limit (burst 3, then 1/s), as ``load_paced`` does."""
    for _ in range(10):
        r: Status = c.cmd("map", args, timeout_s=PLAN_WAIT_S + 10)
        if r["ok"] or "rate limited" not in r["error"]:
            return r
        time.sleep(r["retry_after_s"])  # the daemon's own advertised wait
    raise AssertionError(f"map {args} stayed rate limited")


def truth_rows(d: DaemonProcess) -> list[dict[str, str]]:
    path = d.log_path.parent.parent / "truth.csv"
    with path.open() as fh:
        return list(csv.DictReader(fh))


STRAIGHT = """
name: wall-e2e
map: room.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [2.4, 0.6, 1.2]
goals: [[2.4, 2.7, 1.2]]
acceptance_radius: 0.3
planner: {kind: raycast, samples: 400, seed: 0}
"""


def test_a_wall_across_the_route_ahead_is_replanned_around_and_flown_without_collision(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, STRAIGHT)
    wall = map_yaml(WALL, name="wall")
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        telemetry = Log(c, telemetry_key(d.vehicle_id))
        s = c.cmd("status")
        assert s["map_digest"] == digest_of(map_yaml(name="room")), s

        # on the ground: a map that breaks the plan drops it, bad maps change nothing
        assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
        r = map_cmd(c, {"yaml": wall})
        assert r["ok"] and r["verdict"] == "replan" and r["state"] == "loaded", r
        assert "no longer clear" in r["reason"] and r["map_digest"] == digest_of(wall), r
        for args, words in (
            ({}, "exactly one of"),
            ({"yaml": wall, "path": "room.yaml"}, "exactly one of"),
            ({"npz_b64": 7}, "npz_b64: expected a base64 .npz string"),
            ({"path": "/etc/passwd"}, "outside the allowed directories"),
            ({"yaml": map_yaml().replace('"min": [0.0, 0.0, 0.0]', '"min": [1.0, 1.0, 0.0]')},
             "tether origin (0.05, 0.05, 0.05) m lies outside the new map's bounds"),
        ):
            r = map_cmd(c, args)
            assert not r["ok"] and words in r["error"] and "\n" not in r["error"], (args, r)
        assert c.cmd("status")["map_digest"] == digest_of(wall)
        r = map_cmd(c, {"path": "room.yaml"})  # by file, relative to missions_dir
        assert r["ok"] and r["verdict"] == "clear" and r["state"] == "loaded", r
        assert c.cmd("start")["error"] == "start: cannot start: no plan; send plan first"
        assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]

        # in flight: the wall arrives while the vehicle flies the leg it cuts
        assert c.cmd("start")["ok"]
        wait_status(c, lambda s: s["state"] == "executing" and s["position"] is not None
                    and 0.8 < s["position"][1] < 1.2 and s["position"][0] > 2.0, 60.0,
                    "flying up the leg at x 2.4, before the wall")
        t_map = time.monotonic()
        r = map_cmd(c, {"yaml": wall, "wait_s": 10})
        answered_s = time.monotonic() - t_map
        assert r["ok"] and r["verdict"] == "replan" and r["planning"] is None, r
        assert r["state"] == "executing" and "replanned after the map update" in r["reason"], r
        end = wait_status(c, lambda s: s["state"] == "paused"
                          and "last waypoint reached" in s["reason"], 90.0, "the goal reached")
        assert end["map_digest"] == digest_of(wall) and "collision" not in end["health"], end
        assert end["plan"]["purpose"] == "replan"
        goal = (2.4, 2.7, 1.2)
        assert sum((a - b) ** 2 for a, b in zip(end["position"], goal, strict=True)) < 0.5 ** 2

    assert d.alive()
    d.kill()  # the hover ends here: landing on SIGTERM is not what this test is about
    replanned = events.where(lambda e: e["kind"] == "replanned")
    assert [e["cause"] for e in replanned] == ["map"], replanned
    moves = [(e["from"], e["to"]) for e in events.where(lambda e: e["kind"] == "transition")]
    assert ("executing", "paused") in moves and moves.count(("paused", "executing")) == 1, moves
    digests = {e.get("map_digest") for e in telemetry.where(lambda e: True)}
    assert digest_of(wall) in digests and digest_of(map_yaml(name="room")) in digests
    # the world had the wall: no sample in collision, the body never in the wall
    rows = truth_rows(d)
    assert rows and all(r["collision"] == "0" for r in rows)
    radius = 0.2
    inside = [r for r in rows
              if WALL["min"][0] - radius < float(r["true_x"])
              and WALL["min"][1] - radius < float(r["true_y"]) < WALL["max"][1] + radius]
    assert not inside, inside[:3]
    assert any(float(r["true_y"]) > WALL["max"][1] + radius for r in rows)  # it got past
    print(json.dumps({"map_reply_s": round(answered_s, 3)}))


WRAPPED = """
name: wrap-e2e
map: studio.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [1.0, 2.0, 1.2]
goals: [[2.4, 2.3, 1.2]]
acceptance_radius: 0.3
planner: {kind: contact, samples: 300, seed: 0}
"""


def write_room_bt(path: Path) -> Path:
    """The studio room without the shaft as an OctoMap tree (0.33 m cells, all known free),
    written by octomap-python itself."""
    import octomap

    tree = octomap.OcTree(0.33)
    for i, j, k in np.ndindex(10, 10, 9):
        tree.updateNode((np.array([i, j, k], dtype=np.float64) + 0.5) * 0.33, False)
    assert tree.writeBinary(str(path).encode())
    return path


def test_a_map_without_the_obstacle_the_tether_wraps_holds_and_reports(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, WRAPPED)
    room_bt = write_room_bt(tmp_path / "m" / "room.bt")
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
        assert c.cmd("start")["ok"]
        wait_status(c, lambda s: s["state"] == "executing" and len(s["contacts"]) >= 2, 60.0,
                    "executing with the tether wrapped on the shaft")
        r = map_cmd(c, {"path": "room.bt"})  # a robot's OctoMap: the shaft is not in it
        assert r["ok"] and r["verdict"] == "hold" and r["state"] == "paused", r
        assert "contact 1" in r["detail"] and "lies on no obstacle of map 'room'" in r["detail"]
        s = c.cmd("status")
        assert s["state"] == "paused" and "holding" in s["reason"], s
        assert s["map_digest"] == map_digest(load_map(str(room_bt)))
        r = c.cmd("resume")
        assert not r["ok"] and "cannot resume: contact 1" in r["error"], r
        # the simulated world lost the shaft with the map (its tether went straight): reeling
        # in as it is is safe there
        r = c.cmd("land", {"emergency": True})
        assert r["ok"], r
        wait_status(c, lambda s: s["state"] == "landed", 60.0, "landed")
    warned = events.where(lambda e: e["kind"] == "warning" and "lies on no obstacle" in e["text"])
    assert warned and "holding" in warned[0]["text"], events.items[-5:]
    assert d.alive()
