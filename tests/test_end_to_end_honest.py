"""Honest flight through the real daemon: the real ``missiond run`` process, the real
simulated world (collisions, reel capacity, a tether that wraps by its own geometry), driven
only over real Zenoh on loopback.

* a plan that needs more tether than the reel holds is refused on ``plan``, on ``start`` (a
  plan restored from the journal under a shorter reel) and on ``--autostart``, in one line
  naming both lengths; the daemon keeps serving;
* a collision (a sim with violent gusts) fails the mission: a ``collision`` event with the
  world's sentence, the ``fail`` failsafe action, state ``failed``, ``collision`` in health
  and failsafe; ``start`` and ``land`` are refused until a mission is loaded or planned;
* landing with the tether wrapped on the shaft (``land``, the end of the mission, SIGTERM,
  a failsafe landing) retraces to a straight tether first, then lands; ``land {"emergency":
  true}`` lands at once, and the vehicle then refuses to take off on the wrapped tether;
* the mission's acceptance radius reaches the executor.

The flights use a mission on the bundled studio map with the reel 0.6 m from the walls (the
body of a vehicle climbing from a corner reel is within gust reach of the map's edge) that
wraps the tether on one shaft edge.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from missiond.mission import data_dir
from missiond.wire.client import Client
from missiond.wire.contract import events_key
from tests.conftest import ROBOT, DaemonProcess, Status, wait_status

MAP = data_dir() / "studio-map.yaml"
REEL = [0.6, 0.6, 0.05]
TIME_SCALE = "6"
PLAN_WAIT_S = 60.0  # a cold numba cache compiles the planner kernels on the first plan


def mission_text(*, name: str = "honest", acceptance: float = 0.3,
                 goals: str = "[[2.4, 2.3, 1.2]]", max_length: float = 8.0) -> str:
    return f"""
name: {name}
map: {MAP}
tether: {{origin: {REEL}, max_length: {max_length}}}
vehicle: {{radius: 0.2}}
start: [0.6, 0.6, 0.9]
goals: {goals}
acceptance_radius: {acceptance}
planner: {{kind: contact, samples: 300, seed: 0}}
"""


class Events:
    """Every event the daemon publishes, in arrival order (thread-safe)."""

    def __init__(self, c: Client) -> None:
        self.items: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        c.subscribe(events_key(c.vid), self._add)

    def _add(self, e: dict[str, Any]) -> None:
        with self._cond:
            self.items.append(e)
            self._cond.notify_all()

    def wait(self, pred: Callable[[dict[str, Any]], bool], timeout_s: float,
             what: str) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for e in self.items:
                    if pred(e):
                        return e
                left = deadline - time.monotonic()
                if left <= 0:
                    pytest.fail(f"no {what} event within {timeout_s} s; last events: "
                                f"{json.dumps(self.items[-6:])}")
                self._cond.wait(left)

    def transitions(self) -> list[tuple[str, str, str]]:
        with self._cond:
            return [(e["from"], e["to"], e["reason"]) for e in self.items
                    if e["kind"] == "transition"]


def to(phase: str) -> Callable[[dict[str, Any]], bool]:
    return lambda e: e.get("kind") == "transition" and e.get("to") == phase


def in_state(*states: str) -> Callable[[Status], bool]:
    return lambda s: s["state"] in states


def config_daemon(daemon: Callable[..., DaemonProcess], tmp_path: Path, config: str = "",
                  *extra: str) -> DaemonProcess:
    cfg = tmp_path / f"missiond-{len(list(tmp_path.glob('missiond-*.yaml')))}.yaml"
    cfg.write_text(config)
    return daemon(extra_args=["--config", str(cfg), "--time-scale", TIME_SCALE, *extra])


def load_and_plan(c: Client, text: str) -> dict[str, Any]:
    r = c.cmd("load", {"yaml": text})
    assert r["ok"], r
    r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
    assert r["ok"] and r["state"] == "planned", r
    return r


def wait_log(d: DaemonProcess, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in d.log():
        if time.monotonic() > deadline:
            pytest.fail(f"{text!r} not in the daemon log within {timeout_s} s:\n{d.log()}")
        time.sleep(0.05)  # polling the log file, bounded by the deadline


def fly_until_wrapped(c: Client) -> Status:
    assert c.cmd("start")["ok"]
    return wait_status(c, lambda s: s["state"] == "executing" and len(s["contacts"]) >= 2,
                       90, "the tether wrapping the shaft (a contact on the stack)")


def landed_straight(c: Client, timeout_s: float = 120) -> Status:
    s = wait_status(c, in_state("landed"), timeout_s, "landed")
    assert len(s["contacts"]) == 1, s  # the reel only: the tether runs straight
    return s


# ------------------------------------------------------------------ reel capacity


FIT_WORDS = ("plan needs", "tether.max_length is 8.00 m", "the vehicle's reel holds 2.00 m")


def test_a_plan_longer_than_the_reel_is_refused_on_plan_and_the_daemon_keeps_serving(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = config_daemon(daemon, tmp_path, "vehicle:\n  reel_length_m: 2.0\n")
    with d.client() as c:
        events = Events(c)
        s = c.cmd("status")
        assert s["reel_length"] == 2.0, s
        assert c.cmd("load", {"yaml": mission_text()})["ok"]
        r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
        assert not r["ok"] and r["state"] == "loaded", r
        assert r["error"].startswith("plan: plan needs") and "\n" not in r["error"], r
        for words in FIT_WORDS:
            assert words in r["error"], r
        warn = events.wait(lambda e: e.get("kind") == "warning"
                           and "plan needs" in e.get("text", ""), 5, "plan refusal warning")
        assert "planning failed" in warn["text"]
        r = c.cmd("start")
        assert not r["ok"] and "no plan" in r["error"], r
        # a mission that fits the reel plans (a goal in view of the reel, 1.5 m away)
        r = c.cmd("load", {"yaml": mission_text(name="near", goals="[[0.7, 1.5, 1.2]]")})
        assert r["ok"], r
        r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
        assert r["ok"] and r["state"] == "planned", r
    assert d.alive()


def test_start_refuses_a_journaled_plan_that_a_shorter_reel_no_longer_holds(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    """Planned under the mission's 8 m (the sim's default reel), restarted with a 2 m reel."""
    d = config_daemon(daemon, tmp_path)
    with d.client() as c:
        load_and_plan(c, mission_text())
        planned = c.cmd("status")
        assert planned["reel_length"] == 8.0
    assert d.terminate() == 0
    cfg = tmp_path / "short-reel.yaml"
    cfg.write_text("vehicle:\n  settings: {reel_length_m: 2.0}\n")
    d.extra_args = ["--config", str(cfg), "--time-scale", TIME_SCALE]
    d.start()
    with d.client() as c:
        s = c.cmd("status")
        assert s["state"] == "planned" and s["reel_length"] == 2.0, s
        r = c.cmd("start")
        assert not r["ok"] and r["state"] == "planned", r
        assert r["error"].startswith("start: plan needs"), r
        for words in FIT_WORDS:
            assert words in r["error"], r
        assert c.cmd("status")["vehicle_phase"] == "on_ground"
    assert d.alive()


def test_autostart_refuses_a_plan_longer_than_the_reel(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    mission = tmp_path / "honest.yaml"
    mission.write_text(mission_text())
    d = config_daemon(daemon, tmp_path, "vehicle:\n  reel_length_m: 2.0\n",
                      "--mission", str(mission), "--autostart")
    wait_log(d, "planning: job 1 refused: plan needs", PLAN_WAIT_S + 10)
    with d.client() as c:
        s = c.cmd("status")
        assert s["state"] == "loaded" and not s["has_plan"] and s["planning"] is None, s
    log = d.log()
    assert "the vehicle's reel holds 2.00 m" in log
    assert "taking_off" not in log
    assert d.alive()


def test_a_goto_plan_longer_than_the_reel_is_refused_and_the_vehicle_holds(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = config_daemon(daemon, tmp_path, "vehicle:\n  reel_length_m: 2.2\n")
    with d.client() as c:
        load_and_plan(c, mission_text(name="near", goals="[[0.7, 1.5, 1.2]]"))
        assert c.cmd("start")["ok"]
        wait_status(c, in_state("executing"), 60, "executing")
        # behind the shaft: 2.8 m of tether around its edge
        r = c.cmd("goto", {"target": [2.4, 2.3, 1.2], "wait_s": PLAN_WAIT_S},
                  timeout_s=PLAN_WAIT_S + 10)
        assert not r["ok"] and r["error"].startswith("goto: plan needs"), r
        assert "the vehicle's reel holds 2.20 m" in r["error"] and r["state"] == "paused", r
        r = c.cmd("resume")
        assert r["ok"] and r["state"] == "executing", r
        assert c.cmd("land")["ok"]
        landed_straight(c)


# ------------------------------------------------------------------ landing on a wrapped tether


def test_land_with_the_tether_wrapped_retraces_to_a_straight_tether_then_lands(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = config_daemon(daemon, tmp_path)
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text())
        wrapped = fly_until_wrapped(c)
        t0 = time.monotonic()
        r = c.cmd("land")
        assert r["ok"] and r["state"] == "returning", r
        assert "tether is wrapped (1 contact)" in r["reason"], r
        assert "retracing to a straight tether first, then landing" in r["reason"], r
        s = landed_straight(c)
        landed_s = time.monotonic() - t0
    got = [(a, b) for a, b, _ in events.transitions()]
    assert got[-3:] == [("executing", "returning"), ("returning", "landing"),
                        ("landing", "landed")], got
    reasons = {b: why for _, b, why in events.transitions()}
    assert reasons["landing"].startswith("return complete"), reasons
    assert any(e.get("kind") == "info" and "retrace plan ready" in e.get("text", "")
               for e in events.items), events.items
    print(json.dumps({"contacts_when_land": len(wrapped["contacts"]) - 1,
                      "land_to_landed_s": round(landed_s, 2), "contacts_landed": s["contacts"]}))


def test_land_emergency_lands_at_once_with_the_tether_wrapped(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = config_daemon(daemon, tmp_path, "vehicle:\n  land_timeout_s: 10\n")
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text())
        fly_until_wrapped(c)
        r = c.cmd("land", {"emergency": "yes"})
        assert not r["ok"] and "land: emergency: expected true or false" in r["error"], r
        r = c.cmd("land", {"emergency": True})
        assert r["ok"] and r["state"] == "landing", r
        assert r["reason"] == "land command (emergency: at once)", r
        # reeling in around the contact: whatever the simulated world makes of it (down with
        # the tether wrapped, or dragged into the shaft), there is no retrace
        s = wait_status(c, lambda s: s["state"] != "landing", 40, "the end of the landing")
        got = [(a, b) for a, b, _ in events.transitions()]
        assert ("executing", "landing") in got and ("executing", "returning") not in got, got
        assert s["state"] in ("landed", "failed", "failsafe"), s
        if s["state"] == "landed":  # the tether is still wrapped: the vehicle refuses to fly
            r = c.cmd("start")
            s = wait_status(c, in_state("failsafe"), 30, "the refused take-off")
            assert "tether not straight" in s["reason"] or "tether wrapped" in s["reason"], s
        print(json.dumps({"after_emergency_land": s["state"], "reason": s["reason"]}))
    assert d.alive()


@pytest.mark.slow
def test_the_mission_ending_with_the_tether_wrapped_retraces_then_lands(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = config_daemon(daemon, tmp_path)  # failsafe.on_complete: land (the default)
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text())
        assert c.cmd("start")["ok"]
        e = events.wait(to("returning"), 120, "returning at the end of the mission")
        assert e["from"] == "executing" and e["reason"].startswith("last waypoint reached; the "
                                                                   "tether is wrapped"), e
        landed_straight(c)
    reasons = {b: why for _, b, why in events.transitions()}
    assert reasons["landing"].startswith("return complete"), reasons


@pytest.mark.slow
def test_sigterm_with_the_tether_wrapped_retraces_lands_and_exits(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = config_daemon(daemon, tmp_path)
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text())
        fly_until_wrapped(c)
        assert d.proc is not None
        t0 = time.monotonic()
        d.proc.terminate()
        e = events.wait(to("returning"), 10, "returning on SIGTERM")
        assert "SIGTERM: landing before exit" in e["reason"], e
        assert "retracing to a straight tether first" in e["reason"], e
        events.wait(to("landed"), 60, "landed before exit")
    # the one SIGTERM above does it: a second one (terminate()) could land after the daemon
    # has put its signal handlers away to exit, and kill it
    assert d.proc.wait(60.0) == 0
    exit_s = time.monotonic() - t0
    log = d.log()
    assert "executing -> returning" in log and "returning -> landing: return complete" in log
    assert "landing -> landed" in log and "stopped: landed" in log
    print(json.dumps({"sigterm_to_exit_s": round(exit_s, 2)}))





@pytest.mark.slow
def test_a_failsafe_landing_with_the_tether_wrapped_retraces_first(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    import subprocess
    import sys

    d = config_daemon(daemon, tmp_path, """
failsafe:
  policy:
    actions:
      ground_robot_link_lost: {action: land, delay_s: 0}
""")
    bot = subprocess.Popen([sys.executable, "-c", ROBOT, d.endpoint, "groundrobot/uav/alive"],
                           stdout=subprocess.PIPE, text=True)
    try:
        assert bot.stdout is not None and bot.stdout.readline().strip() == "ready"
        wait_log(d, "ground link: token groundrobot/uav/alive present", 10)
        with d.client() as c:
            events = Events(c)
            load_and_plan(c, mission_text())
            fly_until_wrapped(c)
            bot.kill()
            bot.wait(10)
            act = events.wait(lambda e: e.get("kind") == "failsafe"
                              and e.get("fault") == "ground_robot_link_lost"
                              and e.get("decision") == "act", 10, "the land decision")
            assert act["action"] == "land", act
            held = events.wait(to("failsafe"), 5, "holding for the retrace")
            assert "planning the retrace to a straight tether (1 contact) before landing" in (
                held["reason"]), held
            events.wait(to("returning"), 10, "the retrace")
            landed_straight(c)
    finally:
        if bot.poll() is None:
            bot.kill()
            bot.wait(10)
    reasons = {b: why for _, b, why in events.transitions()}
    assert reasons["landing"].startswith("return complete"), reasons


# ------------------------------------------------------------------ collision


def test_a_collision_fails_the_mission_until_a_new_plan_and_the_daemon_stays_up(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    # violent gusts (8 m/s) blow the simulated vehicle into a wall or the shaft within seconds
    d = config_daemon(daemon, tmp_path, "vehicle:\n  settings: {gust_std_m_s: 0.5}\n")
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text())
        assert c.cmd("start")["ok"]
        s = wait_status(c, in_state("failed"), 60, "the collision")
        assert "collision" in s["health"] and s["failsafe"] == ["collision"], s
        assert "the mission failed" in s["reason"] and "collision at t=" in s["reason"], s
        hit = events.wait(lambda e: e.get("kind") == "collision", 5, "collision")
        assert hit["detail"].startswith("collision at t="), hit
        assert "left the map" in hit["detail"] or "touches obstacle box" in hit["detail"], hit
        fs = events.wait(lambda e: e.get("kind") == "failsafe" and e.get("fault") == "collision"
                         and e.get("decision") == "act", 5, "collision failsafe")
        assert fs["action"] == "fail" and fs["detail"] == hit["detail"], fs
        # terminal: nothing is flown, nothing landed, the daemon answers
        for verb, words in (("start", "cannot start: the mission failed (collision); load or "
                             "plan a mission first"),
                            ("land", "cannot land: the mission failed (collision)"),
                            ("resume", "cannot resume while failed"),
                            ("override", "nothing to override while failed")):
            r = c.cmd(verb, {"fault": "collision"} if verb == "override" else None)
            assert not r["ok"] and words in r["error"] and r["state"] == "failed", (verb, r)
        got = [b for _, b, _ in events.transitions()]
        assert "landing" not in got[got.index("failed"):], got
        failed_from = next(a for a, b, _ in events.transitions() if b == "failed")
        assert failed_from in ("taking_off", "executing"), events.transitions()
        time.sleep(1.0)  # the terminal state holds (no timer lands it later)
        assert c.cmd("status")["state"] == "failed"
        # a new plan: the simulated vehicle is set up anew and start is legal again
        r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
        assert r["ok"] and r["state"] == "planned", r
        s = c.cmd("status")
        assert s["failsafe"] == [] and "collision" not in s["health"], s
        assert c.cmd("load", {"yaml": mission_text(name="again")})["ok"]
    assert d.alive()
    print(json.dumps({"collision": hit["detail"], "failed_from": failed_from}))


# ------------------------------------------------------------------ the executor's parameters


def test_the_missions_acceptance_radius_is_the_executors(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    """With a 6 m acceptance radius (more than the studio's diagonal) every waypoint is
    reached where the take-off ends: the mission completes on the first control tick."""
    d = config_daemon(daemon, tmp_path)
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text(name="wide", acceptance=6.0))
        s = c.cmd("status")
        assert s["mission"]["acceptance_radius"] == 6.0, s["mission"]
        assert c.cmd("start")["ok"]
        flying = events.wait(to("executing"), 60, "executing")
        done = events.wait(lambda e: to("landing")(e) and e["from"] == "executing", 10,
                           "the mission's end")
        assert done["reason"] == "last waypoint reached", done
        assert done["t"] - flying["t"] < 1.0, (flying, done)
        s = wait_status(c, in_state("landed"), 60, "landed")
        assert s["waypoint_index"] == s["waypoint_count"] - 1, s  # the last one, reached


def test_frozen_sensors_are_reported_stuck_and_land_although_the_executor_stops_moving(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    """The executor holds quietly once readings freeze (it stops commanding motion), so the
    monitor's frozen-while-moving check alone would never fire: the executor's own stuck
    verdict reaches the failsafe monitor."""
    d = config_daemon(daemon, tmp_path, """
vehicle:
  settings:
    faults: [{kind: stuck, start_s: 12.0, duration_s: 1000}]
failsafe:
  on_complete: hold
  policy:
    actions:
      stuck_sensors: {action: land, delay_s: 0.5}
""")
    with d.client() as c:
        events = Events(c)
        load_and_plan(c, mission_text())  # the load sets the simulated world up: its clock
        assert c.cmd("start")["ok"]
        det = events.wait(lambda e: e.get("kind") == "failsafe"
                          and e.get("fault") == "stuck_sensors", 30, "stuck sensors")
        assert det["decision"] in ("detected", "act"), det
        act = events.wait(lambda e: e.get("kind") == "failsafe" and e.get("decision") == "act"
                          and e.get("fault") == "stuck_sensors", 10, "the land decision")
        assert act["action"] == "land", act
        events.wait(to("landing"), 5, "landing")
