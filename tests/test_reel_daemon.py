"""The reel moves, end to end: the real daemon, the in-process simulated vehicle whose ground
robot drives the reel along a scripted ``reel_path`` and puts where it is on
``missiond/<id>/reel`` from a Zenoh peer of its own, over real Zenoh on loopback.

The simulated world is the judge: its vehicle keeps its tether coordinates about the top
contact, so with a straight tether it rides along with a reel that drives unless the daemon
steers it back; its tether wraps and unwraps at the reel end as at the vehicle's. Driving the
reel 3 m under a vehicle hovering on a straight tether, and under one whose tether wraps a
pillar's edge, keeps the vehicle within the acceptance radius of where it hovers (the world's
true position, every sample), the tether never through an obstacle (the world's true reel,
wraps and vehicle against the exact boxes) and no collision; the daemon re-checks the plan
from the moving origin (the checks and replans are counted). Driving the reel so that the
tether from it would be cut by the pillar holds and publishes ``reel_motion_unsafe``.
Samples from a robot that are malformed, out of the map, stale or from the future are
refused in one line and change nothing.
"""

from __future__ import annotations

import csv
import json
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from missiond.wire.client import Client
from missiond.wire.contract import events_key, reel_key
from tests.conftest import DaemonProcess, Status, fotokite_peer_daemon, wait_status
from tests.truth import polyline_penetration_m

# 7.26 x 5.28 x 2.97 m, a pillar in the middle; the reel starts south of it
ROOM = {"name": "yard", "resolution": [0.33, 0.33, 0.297],
        "bounds": {"min": [0.0, 0.0, 0.0], "max": [7.26, 5.28, 2.97]}}
PILLAR = {"min": [3.3, 1.98, 0.0], "max": [3.96, 2.97, 2.97]}
BOXES = [(tuple(PILLAR["min"]), tuple(PILLAR["max"]))]
REEL = (3.1, 0.5, 0.05)
WEST = (0.1, 0.5, 0.05)    # 3 m west: the tether from it clears the pillar's west face
EAST = (4.6, 0.5, 0.05)    # 1.5 m east: from there the pillar cuts the tether to its edge
PLAN_WAIT_S = 60.0
# the reel stands until the vehicle hovers at its goal, then drives for DRIVE_S (simulated
# seconds from the take-off; the daemon runs the world 4x faster than real time)
STILL_S, DRIVE_S = 30.0, 15.0
RADIUS_M = 0.3  # the missions' acceptance radius


def mission(start: tuple[float, ...], goal: tuple[float, ...], kind: str) -> str:
    return f"""
name: reel-e2e
map: yard.yaml
tether: {{origin: {list(REEL)}, max_length: 9.0}}
vehicle: {{radius: 0.2}}
start: {list(start)}
goals: [{list(goal)}]
acceptance_radius: {RADIUS_M}
planner: {{kind: {kind}, samples: 400, seed: 0}}
"""


# hovering north-west of the reel: the tether runs straight, west of the pillar
STRAIGHT = mission((2.0, 3.6, 1.2), (1.5, 3.9, 1.5), "raycast")
# north of the pillar, then east of it: the tether wraps the pillar's north-west edge
WRAPPED = mission((2.5, 4.0, 1.2), (5.6, 3.6, 1.2), "contact")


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


def daemon_on(daemon: Callable[..., DaemonProcess], tmp_path: Path, text: str,
              to: tuple[float, float, float] | None) -> DaemonProcess:
    """The daemon on ``text`` in the yard; its robot drives the reel to ``to`` (None: no
    scripted robot)."""
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "mission.yaml").write_text(text)
    (tmp_path / "m" / "yard.yaml").write_text(json.dumps(
        {**ROOM, "obstacles": [{"box": PILLAR}]}))
    truth = tmp_path / "truth.csv"
    settings: dict[str, Any] = {"time_scale": 4.0, "truth_log_path": str(truth)}
    if to is not None:
        settings["reel_path"] = [{"t": STILL_S, "position": list(REEL)},
                                 {"t": STILL_S + DRIVE_S, "position": list(to)}]
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text(json.dumps({
        "mission": str(tmp_path / "m" / "mission.yaml"),
        "missions_dir": str(tmp_path / "m"),
        "vehicle": {"settings": settings},
        "failsafe": {"on_complete": "hold"},
    }))
    return daemon(extra_args=["--config", str(cfg)])


def truth_rows(d: DaemonProcess) -> list[dict[str, str]]:
    with (d.log_path.parent.parent / "truth.csv").open() as fh:
        return list(csv.DictReader(fh))


def point(r: dict[str, str], prefix: str) -> tuple[float, float, float]:
    return (float(r[f"{prefix}x"]), float(r[f"{prefix}y"]), float(r[f"{prefix}z"]))


def chain(r: dict[str, str]) -> list[tuple[float, ...]]:
    wraps = [tuple(float(v) for v in w.split()) for w in r["true_contacts"].split("|") if w]
    return [point(r, "reel_"), *wraps, point(r, "true_")]


def fly_and_drive(c: Client, end: tuple[float, float, float]) -> Status:
    """Plan, start, hover at the goal before the reel drives; the status once it has."""
    assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
    assert c.cmd("start")["ok"]
    hover = wait_status(c, lambda s: s["state"] == "paused"
                        and "last waypoint reached" in s["reason"], 60.0, "hovering at the goal")
    assert math.dist(hover["tether_origin"], REEL) < 1e-6, hover  # the reel has not moved
    wait_status(c, lambda s: s["tether_origin"] is not None
                and math.dist(s["tether_origin"], end) < 0.02, 60.0, "the reel at its end")
    return hover


def check_truth(d: DaemonProcess, hover: tuple[float, float, float]) -> list[dict[str, str]]:
    """The world's truth while the reel drove: the vehicle within the acceptance radius of
    where it hovered, the tether clear of the pillar, no collision. The rows it judged."""
    rows = truth_rows(d)
    assert rows and all(r["collision"] == "0" for r in rows)
    moving = [r for r in rows if math.dist(point(r, "reel_"), REEL) > 0.01]
    assert len(moving) > 100, len(moving)  # 10 Hz samples over the 15 s drive and after
    worst = max(math.dist(point(r, "true_"), hover) for r in moving)
    print(json.dumps({"worst_error_m": round(worst, 3)}))
    assert worst < RADIUS_M, worst
    pen = max(polyline_penetration_m(chain(r), BOXES) for r in rows)
    assert pen < 1e-3, pen
    return moving


@pytest.mark.slow
def test_a_reel_driving_3_m_under_a_straight_tether_keeps_the_vehicle_where_it_hovers(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, STRAIGHT, WEST)
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        hover = fly_and_drive(c, WEST)
        assert len(hover["contacts"]) == 1, hover
        s = c.cmd("status")
        assert s["state"] == "paused" and len(s["contacts"]) == 1, s
        assert math.dist(s["contacts"][0], WEST) < 0.05, s  # the executor's stack follows
        assert s["reel"]["accepted"] > 50 and s["reel"]["refused"] == 0, s["reel"]
        assert s["reel"]["checks"] >= 5, s["reel"]  # re-checked while it drove
    d.kill()
    check_truth(d, tuple(hover["position"]))
    replans = events.where(lambda e: e["kind"] == "replanned")
    assert replans == [], replans  # the hover clears the room from every origin on the way
    assert not events.where(lambda e: e["kind"] == "reel_motion_unsafe")
    print(json.dumps({"reel_checks": s["reel"]["checks"], "replans": len(replans)}))


@pytest.mark.slow
def test_a_reel_driving_3_m_under_a_tether_wrapped_on_a_pillar_keeps_the_vehicle_and_the_wrap(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, WRAPPED, WEST)
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        hover = fly_and_drive(c, WEST)
        assert len(hover["contacts"]) == 2, hover  # the reel and the pillar's edge
        s = c.cmd("status")
        assert s["state"] == "paused" and len(s["contacts"]) == 2, s
        assert s["static_length"] > math.dist(WEST, s["contacts"][1]) - 0.05, s
        assert s["reel"]["checks"] >= 5, s["reel"]
    d.kill()
    moving = check_truth(d, tuple(hover["position"]))
    assert all(r["true_contacts"].count("|") == 0 and r["true_contacts"] for r in moving)
    replans = events.where(lambda e: e["kind"] == "replanned")
    assert all(e["cause"] == "reel" for e in replans), replans
    assert not events.where(lambda e: e["kind"] == "reel_motion_unsafe")
    print(json.dumps({"reel_checks": s["reel"]["checks"], "replans": len(replans)}))


@pytest.mark.slow
def test_a_reel_driven_until_the_pillar_would_cut_the_tether_holds_and_reports_unsafe(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, WRAPPED, EAST)
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        fly_and_drive(c, EAST)
        unsafe = events.where(lambda e: e["kind"] == "reel_motion_unsafe")
        assert unsafe and "a straight tether would be cut" in unsafe[0]["reason"], unsafe
        assert "from the reel at" in unsafe[0]["reason"], unsafe
        warned = events.where(lambda e: e["kind"] == "warning" and "cut" in e["text"])
        assert warned and "holding" in warned[0]["text"], warned
        # the estimated tether now runs through the pillar (the real one wrapped its other
        # edge at the reel end): the contact-slip failsafe may hold as well; either way the
        # plan is blocked
        s = c.cmd("status")
        assert s["state"] in ("paused", "failsafe"), s
        r = c.cmd("resume")
        assert not r["ok"] and "a straight tether would be cut" in r["error"], r
    d.kill()
    rows = truth_rows(d)
    assert all(r["collision"] == "0" for r in rows)
    assert max(polyline_penetration_m(chain(r), BOXES) for r in rows) < 1e-3


def test_reel_samples_that_are_malformed_outside_the_map_stale_or_early_are_refused(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, STRAIGHT, None)
    with d.client() as c:
        pub = c.session.declare_publisher(reel_key(d.vehicle_id))
        now = time.time()
        bad = [b"not json", b"[1, 2]", json.dumps({"position": [1, 2], "t": now}).encode(),
               json.dumps({"position": [1, 2, "x"], "t": now}).encode(),
               b'{"position": [1, 2, NaN], "t": 1}',
               json.dumps({"position": [1.0, 1.0, 0.05], "t": now, "frame": "map"}).encode(),
               json.dumps({"position": [99.0, 1.0, 0.05], "t": now}).encode(),
               json.dumps({"position": [1.0, 1.0, 0.05], "t": now - 60}).encode(),
               json.dumps({"position": [1.0, 1.0, 0.05], "t": now + 60}).encode(),
               b"{" * 400 + b"}" * 400]
        for payload in bad:
            pub.put(payload)
            time.sleep(0.05)  # one sample per hand-off (the slot keeps the newest only)
        s = wait_status(c, lambda s: s["reel"]["refused"] >= len(bad), 10.0, "every refusal")
        assert s["reel"]["accepted"] == 0 and s["tether_origin"] == list(REEL), s
        assert "\n" not in s["reel"]["last_refusal"], s["reel"]
        pub.put(json.dumps({"position": [1.0, 1.0, 0.05], "t": time.time()}))
        s = wait_status(c, lambda s: s["reel"]["accepted"] == 1, 10.0, "a good sample")
        assert s["tether_origin"] == [1.0, 1.0, 0.05], s
        pub.undeclare()
    log = d.log()
    for words in ("reel: payload is not JSON", ):
        assert words in log, words


@pytest.mark.slow
def test_missiond_simulate_drives_the_mission_reel_path_and_the_daemon_follows_over_zenoh(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    """The Fotokite ground-station peer (``missiond simulate fotokite``) with a mission
    ``reel_path`` is the scripted robot too: its Zenoh peer puts the moving reel, and the
    daemon flying through the real Fotokite driver takes it as the tether's origin."""
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "yard.yaml").write_text(json.dumps(
        {**ROOM, "obstacles": [{"box": PILLAR}]}))
    still_s, end = 28.0, (2.1, 0.5, 0.05)
    text = STRAIGHT + (f"reel_path: [{{t: {still_s}, position: {list(REEL)}}}, "
                       f"{{t: {still_s + 8.0}, position: {list(end)}}}]\n")
    (tmp_path / "m" / "mission.yaml").write_text(text)
    d = daemon(start=False)
    with fotokite_peer_daemon(d, tmp_path / "m" / "mission.yaml", 3.0, tmp_path / "truth.csv"):
        with d.client() as c:
            assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
            assert c.cmd("start")["ok"]
            hover = wait_status(c, lambda s: s["state"] == "paused"
                                and "last waypoint reached" in s["reason"], 60.0, "the hover")
            assert math.dist(hover["tether_origin"], REEL) < 1e-6, hover
            worst = 0.0
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline:
                s = c.cmd("status")
                worst = max(worst, math.dist(s["position"], hover["position"]))
                if math.dist(s["tether_origin"], end) < 0.02:
                    break
                time.sleep(0.1)  # status polling interval
            else:
                pytest.fail(f"the reel never reached {end}: {s['tether_origin']}")
            assert s["state"] == "paused" and math.dist(s["contacts"][0], end) < 0.05, s
            assert s["reel"]["refused"] == 0 and s["reel"]["checks"] >= 3, s["reel"]
            assert worst < RADIUS_M, worst  # the daemon's estimate held the hover
        d.kill()  # the hover ends here: landing on SIGTERM is not under test
    with (tmp_path / "truth.csv").open() as fh:  # and truly: the world's truth log
        rows = list(csv.DictReader(fh))
    assert rows and all(r["collision"] == "0" for r in rows)
    still = [r for r in rows if math.dist(point(r, "reel_"), REEL) <= 0.01]
    moving = [r for r in rows if math.dist(point(r, "reel_"), REEL) > 0.01]
    assert still and moving, (len(still), len(moving))
    held = point(still[-1], "true_")
    true_worst = max(math.dist(point(r, "true_"), held) for r in moving)
    assert true_worst < RADIUS_M, true_worst


# paused at the start, north-west of the pillar; the goal further north. From the reel driven
# east to SOUTH_EAST the straight tether to the start still clears the pillar, the one to the
# goal does not: the plan ahead no longer holds
REPLANNED = mission((1.5, 3.0, 1.2), (1.5, 4.5, 1.2), "contact")
SOUTH_EAST = (5.5, 0.3, 0.05)


@pytest.mark.slow
def test_a_reel_driven_so_that_the_plan_ahead_is_cut_replans_from_here_and_flies_round(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon_on(daemon, tmp_path, REPLANNED, SOUTH_EAST)
    with d.client() as c:
        events = Log(c, events_key(d.vehicle_id))
        assert c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)["ok"]
        assert c.cmd("start")["ok"]
        wait_status(c, lambda s: s["state"] == "executing" and s["waypoint_index"] >= 1, 60.0,
                    "at the start")
        assert c.cmd("pause")["ok"]
        s = wait_status(c, lambda s: math.dist(s["tether_origin"], SOUTH_EAST) < 0.02
                        and s["planning"] is None, 90.0, "the reel at its end, replanned")
        assert math.dist(s["tether_origin"], REEL) > 2.0, s  # it drove (the hold stood)
        replans = events.where(lambda e: e["kind"] == "replanned")
        assert replans and all(e["cause"] == "reel" for e in replans), events.items[-8:]
        assert "replanned after the reel moved" in replans[0]["detail"], replans[0]
        assert s["state"] == "paused" and s["plan"]["purpose"] == "replan", s
        assert c.cmd("resume")["ok"]
        end = wait_status(c, lambda s: s["state"] == "paused"
                          and "last waypoint reached" in s["reason"], 90.0, "the goal")
        assert math.dist(end["position"], (1.5, 4.5, 1.2)) < 0.5, end
        assert len(end["contacts"]) == 2, end  # round the pillar's edge from the new origin
    d.kill()
    rows = truth_rows(d)
    assert rows and all(r["collision"] == "0" for r in rows)
    assert max(polyline_penetration_m(chain(r), BOXES) for r in rows) < 1e-3
    assert not events.where(lambda e: e["kind"] == "reel_motion_unsafe")
    print(json.dumps({"replans": len(replans)}))
