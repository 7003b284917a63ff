"""Ground-robot link loss seen by the real daemon over real Zenoh, with its detection time.

The ground robot is a separate process holding its liveliness token ``groundrobot/uav/alive``
on a session to the daemon (link lease 2 s, as the daemon's default ``zenoh.lease_ms``). A
robot that is *killed* closes its socket and the token goes at once; a robot that *freezes*
(SIGSTOP: socket open, no traffic) is noticed when its link lease runs out. Both end with the
daemon in ``failsafe`` (its ``failsafe.ground_link_lost``: hold), announced on its events.

The failsafe monitor in the daemon process, end to end: a sensor dropout injected into the
simulated world (``vehicle.settings.faults``) holds at once and lands after its configured
delay; a lost ground robot leads to the tether-aware return along the flown path, then a
landing above the reel. Each test prints its measured times (``-s``).
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from missiond.wire.client import Client
from missiond.wire.contract import events_key
from tests.conftest import ROBOT, DaemonProcess, wait_status

LEASE_S = 2.0



@pytest.fixture
def robot() -> Iterator[Callable[[str], subprocess.Popen[str]]]:
    procs: list[subprocess.Popen[str]] = []

    def start(endpoint: str) -> subprocess.Popen[str]:
        p = subprocess.Popen([sys.executable, "-c", ROBOT, endpoint, "groundrobot/uav/alive"],
                             stdout=subprocess.PIPE, text=True)
        procs.append(p)
        assert p.stdout is not None and p.stdout.readline().strip() == "ready"
        return p

    yield start
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGCONT)
            p.kill()
            p.wait(10)


class Events:
    def __init__(self) -> None:
        self.items: list[tuple[float, dict[str, Any]]] = []
        self.cond = threading.Condition()

    def __call__(self, ev: dict[str, Any]) -> None:
        with self.cond:
            self.items.append((time.monotonic(), ev))
            self.cond.notify_all()

    def wait(self, pred: Callable[[dict[str, Any]], bool], after: float,
             timeout_s: float) -> float:
        """Arrival time of the first event after ``after`` matching ``pred``."""
        deadline = time.monotonic() + timeout_s
        with self.cond:
            while True:
                for t, ev in self.items:
                    if t >= after and pred(ev):
                        return t
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no matching event within {timeout_s} s; got "
                                       f"{[e for _, e in self.items][-5:]}")
                self.cond.wait(left)


def wait_log(d: DaemonProcess, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in d.log():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{text!r} not in the daemon log within {timeout_s} s")
        time.sleep(0.05)  # polling the log file, bounded by the deadline


def wait_state(c: Client, state: str, timeout_s: float) -> dict[str, Any]:
    return wait_status(c, lambda s: s["state"] == state, timeout_s, f"state {state}")


def configured_daemon(daemon: Callable[..., DaemonProcess], tmp_path: Path,
                      config: str) -> DaemonProcess:
    """A daemon started on ``config`` (missiond.yaml text)."""
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text(config)
    return daemon(extra_args=["--config", str(cfg)])


def plan_and_start_with_robot(d: DaemonProcess, c: Client, robot: Callable[[str], Any],
                              events: Events) -> subprocess.Popen[str]:
    """Follow the daemon's events, connect the ground robot and see its token arrive, then
    plan and start the mission; the robot's process is returned."""
    c.subscribe(events_key(d.vehicle_id), events)
    bot = robot(d.endpoint)
    wait_log(d, "ground link: token groundrobot/uav/alive present", 10.0)
    assert c.cmd("plan", {"wait_s": 30}, timeout_s=40.0)["ok"]
    assert c.cmd("start")["ok"]
    return bot


def to_failsafe(ev: dict[str, Any]) -> bool:
    return ev.get("kind") == "transition" and ev.get("to") == "failsafe" and (
        "ground_link_lost" in ev.get("reason", ""))


def test_ground_robot_frozen_or_killed_is_detected_within_its_lease(
    daemon, robot, tmp_path,
) -> None:
    # hold (the shorthand key): the thawed robot may take longer than the default 5 s delay
    # before its return to reconnect, and this test is about detection
    d = configured_daemon(daemon, tmp_path, "failsafe:\n  ground_link_lost: hold\n")
    events = Events()
    with d.client() as c:
        bot = plan_and_start_with_robot(d, c, robot, events)
        wait_state(c, "executing", 30.0)

        # frozen: the socket stays open, only the lease notices
        t0 = time.monotonic()
        bot.send_signal(signal.SIGSTOP)
        frozen_s = events.wait(to_failsafe, t0, LEASE_S + 3.0) - t0
        s = wait_state(c, "failsafe", 2.0)
        assert s["failsafe"] == ["ground_link_lost"]
        assert LEASE_S * 0.5 <= frozen_s <= LEASE_S + 1.5, frozen_s

        # it thaws, reconnects and declares its token again: the cause clears, resume works
        bot.send_signal(signal.SIGCONT)
        wait_status(c, lambda s: not s["failsafe"], 15.0, "the ground link back")
        r = c.cmd("resume")
        assert r["ok"] and r["state"] == "executing", r

        # killed: the operating system closes the socket, the token goes at once
        t1 = time.monotonic()
        bot.kill()
        bot.wait(10)
        killed_s = events.wait(to_failsafe, t1, 5.0) - t1
        assert killed_s <= 0.5, killed_s
        assert c.cmd("land")["ok"]
        wait_state(c, "landed", 60.0)
    assert d.alive()
    record = {"frozen_detection_s": round(frozen_s, 3), "killed_detection_s": round(killed_s, 3),
              "lease_s": LEASE_S}
    print(json.dumps(record))


def failsafe_event(fault: str, decision: str) -> Callable[[dict[str, Any]], bool]:
    return lambda ev: (ev.get("kind") == "failsafe" and ev.get("fault") == fault
                       and ev.get("decision") == decision)


def to_phase(phase: str) -> Callable[[dict[str, Any]], bool]:
    return lambda ev: ev.get("kind") == "transition" and ev.get("to") == phase


# the simulated world's sensors drop out for good at this world time (s); at time scale 2 that
# is 10 s of wall time after the daemon connected: start-up, planning and take-off are done
# (on_complete: hold keeps the vehicle airborne should the mission be flown by then)
DROPOUT_AT_S = 20.0
STALE_DELAY_S = 1.0


def test_stale_sensors_in_the_sim_hold_at_once_and_land_after_the_configured_delay(
    daemon, tmp_path,
) -> None:
    # the straight-tether studio mission: blind, a landing reels the tether straight in (with
    # the tether wrapped it would drag the UAV into the shaft, which the honest world calls a
    # collision, whenever the dropout struck after the wrap)
    from missiond.mission import data_dir

    d = configured_daemon(daemon, tmp_path, f"""
mission: {data_dir() / "studio-raycast.yaml"}
vehicle:
  settings:
    time_scale: 2.0
    faults: [{{kind: dropout, start_s: {DROPOUT_AT_S}, duration_s: 1000}}]
failsafe:
  on_complete: hold
  policy:
    actions:
      stale_sensors: {{action: land, delay_s: {STALE_DELAY_S}}}
""")
    events = Events()
    with d.client() as c:
        c.subscribe(events_key(d.vehicle_id), events)
        t0 = time.monotonic()
        assert c.cmd("plan", {"wait_s": 30}, timeout_s=40.0)["ok"]
        assert c.cmd("start")["ok"]
        wait_state(c, "executing", 30.0)
        assert time.monotonic() - t0 < DROPOUT_AT_S / 2 - 1.0, "flying only after the dropout"
        detected = events.wait(failsafe_event("stale_sensors", "detected"), t0, 30.0)
        held = events.wait(to_phase("failsafe"), t0, 1.0)
        # the operator may override only what is active
        r = c.cmd("override", {"fault": "low_battery", "action": "continue"})
        assert not r["ok"] and "'low_battery' is not active (active: stale_sensors)" in (
            r["error"]), r
        acted = events.wait(failsafe_event("stale_sensors", "act"), detected, 5.0)
        landing = events.wait(to_phase("landing"), detected, 5.0)
        landed = events.wait(to_phase("landed"), landing, 60.0)
        s = c.cmd("status")
        assert s["state"] == "landed", s
        ev = {e.get("decision"): e for _, e in events.items if e.get("kind") == "failsafe"}
    # the detection: a reading older than stale_after_s (0.5 s), seen within one tick (50 ms)
    age_s = float(re.search(r"is ([0-9.]+) s old", ev["detected"]["detail"]).group(1))
    assert 0.5 <= age_s <= 0.5 + 0.15, ev["detected"]  # printed to 10 ms
    assert held - detected < 0.5
    assert STALE_DELAY_S - 0.1 <= acted - detected <= STALE_DELAY_S + 0.3, acted - detected
    assert landing - acted < 0.5
    record = {"detection_age_s": age_s, "detected_to_land_s": round(acted - detected, 3),
              "land_to_landed_s": round(landed - landing, 3)}
    print(json.dumps(record))


def test_ground_robot_lost_returns_along_the_flown_path_and_lands_above_the_reel(
    daemon, robot, tmp_path,
) -> None:
    d = configured_daemon(daemon, tmp_path, """
vehicle:
  settings: {time_scale: 4.0}
failsafe:
  policy:
    actions:
      ground_robot_link_lost: {action: return, delay_s: 1.0, fallback: land}
""")
    events = Events()
    with d.client() as c:
        bot = plan_and_start_with_robot(d, c, robot, events)
        # fly until the tether has wrapped the shaft: a contact to unwind
        wait_status(c, lambda s: s["state"] == "executing" and len(s["contacts"]) >= 2, 40.0,
                    "executing with a contact on the stack")
        t0 = time.monotonic()
        bot.kill()
        bot.wait(10)
        detected = events.wait(failsafe_event("ground_robot_link_lost", "detected"), t0, 5.0)
        acted = events.wait(failsafe_event("ground_robot_link_lost", "act"), detected, 5.0)
        returning = events.wait(to_phase("returning"), acted, 30.0)
        landing = events.wait(to_phase("landing"), returning, 90.0)
        landed = events.wait(to_phase("landed"), landing, 60.0)
        reasons = {e["to"]: e["reason"] for _, e in events.items if e.get("kind") == "transition"}
        s = c.cmd("status")
    assert "return plan ready" in reasons["returning"], reasons
    assert reasons["landing"].startswith("return complete"), reasons
    assert s["state"] == "landed" and len(s["contacts"]) == 1, s  # the tether unwound
    flown = json.loads((d.state_dir / "flown.json").read_text())
    assert len(flown["waypoints_m"]) >= 2
    assert 0.9 <= acted - detected <= 1.4, acted - detected
    record = {"killed_to_detected_s": round(detected - t0, 3),
              "detected_to_return_s": round(acted - detected, 3),
              "return_planned_s": round(returning - acted, 3),
              "return_flight_s": round(landing - returning, 3),
              "landed_s": round(landed - t0, 3)}
    print(json.dumps(record))
