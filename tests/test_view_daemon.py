"""``view`` end to end: the real daemon, its simulated vehicle and camera, real Zenoh.

The UAV hovers with a pillar between it and a point; ``view`` of that point chooses a
viewpoint round the pillar at the standoff, flies there and turns the camera to it. The line
of sight is checked independently of the daemon's voxel walk: exact segment-vs-box geometry
on the mission's boxes, from the viewpoint the daemon reports and from the simulated world's
true positions (its truth log) once the vehicle holds there. Bad arguments are answered in
one line, and a command that takes the vehicle elsewhere ends the view.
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

from missiond.wire.client import Client
from missiond.wire.contract import events_key
from tests.conftest import DaemonProcess, Status, wait_status
from tests.test_map_daemon import Log

PLAN_WAIT_S = 60.0  # a cold numba cache compiles the planner kernels on the first plan
PILLAR = {"min": [1.32, 1.32, 0.0], "max": [1.98, 1.98, 2.97]}
ROOM = {"name": "pillar-room", "resolution": [0.33, 0.33, 0.297],
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [3.3, 3.3, 2.97]},
        "obstacles": [{"box": PILLAR}]}
MISSION = """
name: view-e2e
map: room.yaml
tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}
vehicle: {radius: 0.2}
start: [2.4, 0.6, 1.2]
goals: [[2.9, 1.2, 1.2]]
acceptance_radius: 0.15
planner: {kind: raycast, samples: 400, seed: 0}
"""
# behind the pillar from the start of the route ((2.4, 0.6) -> (2.9, 1.2))
TARGET = (0.7, 2.6, 0.8)


def seg_crosses_box(a: tuple[float, ...], b: tuple[float, ...], box: dict[str, list[float]]
                    ) -> bool:
    """Does the segment a-b run through the open box for a positive length? (slab method)"""
    t0, t1 = 0.0, 1.0
    for ax in range(3):
        lo, hi = box["min"][ax], box["max"][ax]
        d = b[ax] - a[ax]
        if d == 0.0:
            if not lo < a[ax] < hi:
                return False
            continue
        u, v = (lo - a[ax]) / d, (hi - a[ax]) / d
        t0, t1 = max(t0, min(u, v)), min(t1, max(u, v))
    return t1 - t0 > 1e-9


def start_daemon(daemon: Callable[..., DaemonProcess], tmp_path: Path) -> DaemonProcess:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "mission.yaml").write_text(MISSION)
    (tmp_path / "m" / "room.yaml").write_text(json.dumps(ROOM))  # JSON is YAML
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text(json.dumps({
        "mission": str(tmp_path / "m" / "mission.yaml"),
        "missions_dir": str(tmp_path / "m"),
        "vehicle": {"settings": {"time_scale": 4.0,
                                 "truth_log_path": str(tmp_path / "truth.csv")}},
        # on_complete land: a viewpoint reached must hold all the same
        "failsafe": {"on_complete": "land"},
    }))
    return daemon(extra_args=["--config", str(cfg)])


def cmd(c: Client, verb: str, args: dict[str, Any] | None = None) -> Status:
    """A command once past its rate limit, waiting the daemon's advertised retry time."""
    for _ in range(10):
        r: Status = c.cmd(verb, args or {}, timeout_s=PLAN_WAIT_S + 10)
        if r["ok"] or "rate limited" not in r.get("error", ""):
            return r
        time.sleep(r["retry_after_s"])
    raise AssertionError(f"{verb} stayed rate limited")


@pytest.mark.slow
def test_view_of_a_point_behind_a_pillar_flies_round_it_and_looks_at_it(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = start_daemon(daemon, tmp_path)
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        r = cmd(c, "view", {"target": list(TARGET)})
        assert not r["ok"] and r["error"] == ("view: cannot view while loaded; needs "
                                              "executing or paused"), r
        assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
        assert c.cmd("start")["ok"]
        # at the route's start: from there the pillar hides the target
        wait_status(c, lambda s: s["state"] == "executing" and s["position"] is not None
                    and s["position"][2] > 0.9 and s["position"][0] > 2.2, 60.0,
                    "airborne, at the start of the mission's route")
        assert c.cmd("pause")["ok"]  # on_complete land: the mission's end would land
        for args, words in (
            ({}, "view: missing target"),
            ({"target": "car"}, "view: target: expected [x, y, z] in metres"),
            ({"target": list(TARGET), "standoff_m": -1}, "view: standoff_m: expected metres"),
            ({"target": list(TARGET), "max_contacts": -1}, "view: max_contacts: expected"),
            ({"target": list(TARGET), "zoom": 2}, "view: unknown argument 'zoom'"),
            ({"target": [1.65, 1.65, 1.0]}, "view: no viewpoint"),  # inside the pillar
        ):
            r = cmd(c, "view", args)
            assert not r["ok"] and words in r["error"] and "\n" not in r["error"], (args, r)
        hover = c.cmd("status")["position"]
        assert seg_crosses_box(tuple(hover), TARGET, PILLAR), hover  # the pillar is between

        r = cmd(c, "view", {"target": list(TARGET), "standoff_m": 1.5, "wait_s": 30})
        assert r["ok"] and r["planning"] is False and r["contacts"] == 0, r
        vp = tuple(r["viewpoint"])
        assert math.dist(vp, TARGET) == pytest.approx(1.5, abs=1e-6)
        assert not seg_crosses_box(vp, TARGET, PILLAR), vp  # exact, on the map's box
        assert not seg_crosses_box((0.05, 0.05, 0.05), vp, PILLAR)  # a straight tether
        s = wait_status(c, lambda s: s["state"] == "paused" and s["view"] is not None
                        and s["view"]["line_of_sight"] is True
                        and s["view"]["camera_error_deg"] is not None
                        and s["view"]["camera_error_deg"] < 5.0
                        and "last waypoint reached" in s["reason"], 90.0,
                        "holding at the viewpoint, camera on the target")
        view = s["view"]
        assert view["target"] == pytest.approx(list(TARGET)) and view["of"] == "point"
        assert view["viewpoint"] == pytest.approx(list(vp))
        assert math.dist(s["position"], vp) < 0.5, (s["position"], vp)
        t_seen = time.monotonic()
        # it holds there, looking (on_complete land is the mission's, not the viewpoint's)
        time.sleep(1.0)
        s = c.cmd("status")
        assert s["state"] == "paused" and s["view"]["line_of_sight"] is True, s
        assert s["view"]["camera_error_deg"] < 5.0
        # a goto ends the view
        r = cmd(c, "goto", {"target": [2.4, 0.9, 1.2], "wait_s": 30})
        assert r["ok"], r
        assert c.cmd("status")["view"] is None
    held_s = time.monotonic() - t_seen
    d.kill()
    chosen = events.where(lambda e: e["kind"] == "view" and e.get("action") == "chosen")
    assert len(chosen) == 1 and chosen[0]["viewpoint"] == pytest.approx(list(vp)), chosen
    ended = events.where(lambda e: e["kind"] == "view" and e.get("action") == "ended")
    assert ended and "goto" in ended[-1]["detail"], ended
    # the simulated world's truth: no collision, and at the viewpoint the true position sees
    # the target past the pillar (exact box geometry)
    with (tmp_path / "truth.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows and all(row["collision"] == "0" for row in rows)
    near = [(float(r["true_x"]), float(r["true_y"]), float(r["true_z"])) for r in rows]
    near = [p for p in near if math.dist(p, vp) < 0.3]
    assert len(near) > 10, len(near)
    blocked = [p for p in near if seg_crosses_box(p, TARGET, PILLAR)]
    assert not blocked, blocked[:3]
    print(json.dumps({"viewpoint": [round(v, 3) for v in vp], "held_s": round(held_s, 2),
                      "samples_at_viewpoint": len(near)}))
