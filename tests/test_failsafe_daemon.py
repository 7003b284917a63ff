"""Ground-robot link loss seen by the real daemon over real Zenoh, with its detection time.

The ground robot is a separate process holding its liveliness token ``groundrobot/uav/alive``
on a session to the daemon (link lease 2 s, as the daemon's default ``zenoh.lease_ms``). A
robot that is *killed* closes its socket and the token goes at once; a robot that *freezes*
(SIGSTOP: socket open, no traffic) is noticed when its link lease runs out. Both end with the
daemon in ``failsafe`` (its ``failsafe.ground_link_lost``: hold), announced on its events.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from missiond.bus import events_key
from tests.conftest import DaemonProcess

LEASE_S = 2.0
ROBOT = """
import json, sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"peer"')
c.insert_json5("listen/endpoints", "[]")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("scouting/gossip/enabled", "false")
c.insert_json5("transport/link/tx/lease", "2000")
s = zenoh.open(c)
tok = s.liveliness().declare_token(sys.argv[2])
print("ready", flush=True)
while True:
    time.sleep(1)
"""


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


def wait_state(c: Any, state: str, timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        s = c.cmd("status", timeout_s=5.0)
        if s["state"] == state:
            return s
        if time.monotonic() > deadline:
            raise TimeoutError(f"state {s['state']} ({s.get('reason')}), wanted {state}")
        time.sleep(0.05)  # status polling interval, bounded by the deadline


def to_failsafe(ev: dict[str, Any]) -> bool:
    return ev.get("kind") == "transition" and ev.get("to") == "failsafe" and (
        "ground_link_lost" in ev.get("reason", ""))


def test_ground_robot_frozen_or_killed_is_detected_within_its_lease(daemon, robot) -> None:
    d = daemon()
    events = Events()
    with d.client() as c:
        c.subscribe(events_key(d.vehicle_id), events)
        bot = robot(d.endpoint)
        wait_log(d, "ground link: token groundrobot/uav/alive present", 10.0)
        assert c.cmd("plan", {"wait_s": 30}, timeout_s=40.0)["ok"]
        assert c.cmd("start")["ok"]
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
        deadline = time.monotonic() + 15.0
        while c.cmd("status")["failsafe"]:
            assert time.monotonic() < deadline, "ground link did not come back"
            time.sleep(0.1)  # status polling interval, bounded by the deadline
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
