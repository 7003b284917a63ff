"""End to end: the real ``missiond run`` process with the simulated vehicle, driven only
through real Zenoh sessions on loopback (free ports, scouting off).

Every wait has a deadline and waits on a reply or a matching status, never on a bare sleep.
The flight uses a short mission on the bundled studio map: from (1.0, 2.0, 1.2) m past the
cardboard shaft to (2.4, 2.3, 1.2) m, which wraps the tether around one shaft edge (one contact).
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from missiond.mission import data_dir
from missiond.wire.client import Client
from missiond.wire.contract import events_key, telemetry_key
from tests.conftest import DaemonProcess, Status, load_paced, missiond_argv, wait_status

MAP = data_dir() / "studio-map.yaml"
SHORT_MISSION = f"""
name: e2e-short
map: {MAP}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
vehicle: {{radius: 0.2}}
start: [1.0, 2.0, 1.2]
goals: [[2.4, 2.3, 1.2]]
acceptance_radius: 0.3
planner: {{kind: contact, samples: 300, seed: 0}}
"""
PLAN_WAIT_S = 60.0  # a cold numba cache compiles the planner kernels on the first plan

def in_state(*states: str) -> Callable[[Status], bool]:
    return lambda s: s["state"] in states


def load_and_plan(c: Client) -> Status:
    r = c.cmd("load", {"yaml": SHORT_MISSION})
    assert r["ok"], r
    assert r["state"] == "loaded" and r["mission"] == "e2e-short"
    r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
    assert r["ok"], r
    assert r["state"] == "planned" and r["waypoint_count"] > 2
    return r


class EventLog:
    def __init__(self, c: Client) -> None:
        self.items: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        c.subscribe(events_key(c.vid), self._add)

    def _add(self, e: dict[str, Any]) -> None:
        with self._lock:
            self.items.append(e)

    def transitions(self) -> list[tuple[str, str]]:
        with self._lock:
            return [(e["from"], e["to"]) for e in self.items if e["kind"] == "transition"]


def test_flight_load_start_pause_resume_goto_land(daemon: Callable[..., DaemonProcess]) -> None:
    d = daemon()
    with d.client() as c:
        events = EventLog(c)
        load_and_plan(c)
        r = c.cmd("start")
        assert r["ok"] and r["state"] == "taking_off", r
        s = wait_status(c, lambda s: s["state"] == "executing" and s["waypoint_index"] >= 2,
                        60, "executing past waypoint 2")
        assert s["setpoint"] is not None and s["reading"] is not None

        r = c.cmd("start")
        assert not r["ok"] and "already flying" in r["error"], r

        r = c.cmd("pause")
        assert r["ok"] and r["state"] == "paused", r
        held = c.cmd("status")
        r = c.cmd("pause")
        assert not r["ok"] and "already paused" in r["error"]
        r = c.cmd("resume")
        assert r["ok"] and r["state"] == "executing", r
        assert held["waypoint_index"] < held["waypoint_count"]

        # a new target from the ground robot: replanned from here with the current stack
        r = c.cmd("goto", {"target": [2.4, 2.6, 1.5], "wait_s": PLAN_WAIT_S},
                  timeout_s=PLAN_WAIT_S + 10)
        assert r["ok"], r
        assert r["state"] == "executing" and r["target"] == [2.4, 2.6, 1.5]
        s = c.cmd("status")
        assert s["plan"]["purpose"] == "goto"

        for bad, words in (
            ({"target": [20.0, 1.0, 1.0]}, "outside the map"),
            ({"target": [1.5, 1.5, 1.0]}, "in an obstacle"),
            ({"target": [1.0, 1.0]}, "expected [x, y, z]"),
            ({"target": "home"}, "expected [x, y, z]"),
            ({"target": [1.0, True, 1.0]}, "expected [x, y, z]"),
            ({}, "missing target"),
        ):
            r = c.cmd("goto", bad)
            assert not r["ok"] and words in r["error"], (bad, r)

        r = c.cmd("land")
        assert r["ok"] and r["state"] == "landing", r
        wait_status(c, in_state("landed"), 60, "landed")

        # start again: the mission's own plan, not the goto plan
        r = c.cmd("start")
        assert r["ok"] and r["state"] == "taking_off", r
        s = c.cmd("status")
        assert s["plan"]["purpose"] == "mission" and s["waypoint_index"] == 0
        assert c.cmd("land")["ok"]
        wait_status(c, in_state("landed"), 60, "landed again")

        want = [("loaded", "loaded"), ("loaded", "planned"), ("planned", "taking_off"),
                ("taking_off", "executing"), ("executing", "paused"), ("paused", "executing"),
                ("executing", "paused"), ("paused", "executing"), ("executing", "landing"),
                ("landing", "landed"), ("landed", "taking_off")]
        # the second take-off may or may not finish before the land command arrives
        endings = ([("taking_off", "landing"), ("landing", "landed")],
                   [("taking_off", "executing"), ("executing", "landing"), ("landing", "landed")])

        def flown() -> bool:
            got = events.transitions()
            return any(got[-(len(want) + len(e)):] == want + e for e in endings)

        deadline = time.monotonic() + 5
        while not flown() and time.monotonic() < deadline:
            time.sleep(0.05)  # events arrive asynchronously; bounded by the deadline
        assert flown(), events.transitions()
    assert d.alive()


@pytest.mark.parametrize("rate_hz", [20.0, 50.0])
def test_telemetry_arrives_at_the_configured_rate_with_its_fields(
    daemon: Callable[..., DaemonProcess], rate_hz: float,
) -> None:
    d = daemon(extra_args=["--rate", str(rate_hz)])
    with d.client() as c:
        stamps: list[float] = []
        samples: list[dict[str, Any]] = []
        lock = threading.Lock()

        def on(sample: dict[str, Any]) -> None:
            with lock:
                stamps.append(time.monotonic())
                samples.append(sample)

        c.subscribe(telemetry_key(c.vid), on)
        deadline = time.monotonic() + 10
        while len(stamps) < 5 and time.monotonic() < deadline:
            time.sleep(0.05)  # wait for the first samples, bounded
        assert stamps, "no telemetry within 10 s"
        with lock:
            start_n, start_t = len(stamps), stamps[-1]
        time.sleep(3.0)  # the measurement window itself, not synchronisation
        with lock:
            n = len(stamps) - start_n
            dt = stamps[-1] - start_t
            last = samples[-1]
    rate = n / dt
    assert 0.85 * rate_hz <= rate <= 1.15 * rate_hz, f"{n} samples in {dt:.2f} s = {rate:.1f} Hz"
    for key in ("t", "state", "waypoint_index", "waypoint_count", "position", "setpoint",
                "reading", "contacts", "static_length", "cross_track", "health"):
        assert key in last, key
    assert set(last["reading"]) == {"r", "elevation", "azimuth"}
    assert last["contacts"][0] == [0.05, 0.05, 0.05]  # reel first


def test_bad_commands_get_ok_false_and_a_malformed_burst_leaves_it_responsive(
    daemon: Callable[..., DaemonProcess],
) -> None:
    d = daemon()
    with d.client() as c:
        cases: list[tuple[str, bytes | str | None, str]] = [
            ("fly", None, "unknown verb 'fly'"),
            ("status", b"\xff\xfe", "not JSON"),
            ("load", "[1, 2]", "JSON object"),
            ("load", "{}", "exactly one of"),
            ("load", json.dumps({"path": 3}), "expected a file name"),
            ("load", json.dumps({"path": "/no/such/mission.yaml"}),
             "outside the allowed directories"),
            ("load", json.dumps({"path": "no/such/mission.yaml"}), "no such mission file"),
            ("load", json.dumps({"yaml": "name: x\nmap: 3\n"}), "map"),
            ("load", json.dumps({"path": "a", "yaml": "b"}), "exactly one of"),
            ("pause", json.dumps({"now": True}), "unknown argument 'now'"),
            ("plan", json.dumps({"wait_s": "soon"}), "wait_s"),
            ("start", None, "no plan"),
            ("pause", None, "cannot pause"),
            ("resume", None, "cannot resume"),
            ("land", None, "not flying"),
            ("goto", json.dumps({"target": [1, 2, 1]}), "cannot goto"),
        ]
        for verb, payload, words in cases:
            r = c.raw(verb, payload, timeout_s=5.0)
            assert r["ok"] is False and words in r["error"], (verb, payload, r)
            assert r["state"] == "loaded"

        # 1000 malformed queries at once: every one answered (ok:false), daemon unharmed
        garbage = [b"{", b"\x00\x01", b"[]", b"null", b"{\"target\": [1e999]}", b"x" * 5000]
        handlers = []
        for i in range(1000):
            verb = ("goto", "load", "nonsense", "status")[i % 4]
            handlers.append(c.session.get(f"missiond/{d.vehicle_id}/cmd/{verb}",
                                          payload=garbage[i % len(garbage)], timeout=30.0))
        answered = 0
        for h in handlers:
            for reply in h:
                if reply.ok is not None:
                    body = json.loads(reply.ok.payload.to_bytes())
                    if (verb := str(reply.ok.key_expr).rsplit("/", 1)[-1]) != "status":
                        assert body["ok"] is False, (verb, body)
                    answered += 1
        assert answered == 1000
        assert d.alive()
        s = c.cmd("status", timeout_s=5.0)
        assert s["ok"] and s["state"] == "loaded"


def test_killed_daemon_restarts_from_its_journal_with_the_same_contact_stack(
    daemon: Callable[..., DaemonProcess],
) -> None:
    d = daemon()
    with d.client() as c:
        load_and_plan(c)
        assert c.cmd("start")["ok"]
        s = wait_status(c, lambda s: s["state"] == "executing" and len(s["contacts"]) >= 2,
                        90, "the tether wrapping the shaft (a contact on the stack)")
        # a few waypoints on: the executor pushes when its estimate sweeps the edge, the real
        # tether follows within a reading or two; the journal should hold a contact both have
        wait_status(c, lambda t: t["waypoint_index"] >= s["waypoint_index"] + 2
                    and len(t["contacts"]) >= 2, 30, "the contact formed for real")
        assert c.cmd("pause")["ok"]
        before = c.cmd("status")
        # the journal is written on every change; wait for this one to be on disk
        wait_status(c, lambda s: s["journal_seq"] >= before["journal_seq"], 5, "journal")
    d.kill()
    assert not d.alive()
    d.start()
    with d.client() as c:
        after = c.cmd("status")
        assert after["state"] == "paused", after
        assert "restored from journal" in after["reason"]
        assert after["contacts"] == before["contacts"]
        assert after["waypoint_index"] == before["waypoint_index"]
        assert after["waypoint_count"] == before["waypoint_count"]
        assert after["mission"]["name"] == "e2e-short"
        # holds until told, then continues on command
        r = c.cmd("resume")
        assert r["ok"] and r["state"] == "executing", r
        r = c.cmd("land")
        assert r["ok"], r
        wait_status(c, in_state("landed"), 60, "landed after restart")


def test_sigterm_lands_and_exits_cleanly(daemon: Callable[..., DaemonProcess]) -> None:
    d = daemon()
    with d.client() as c:
        load_and_plan(c)
        assert c.cmd("start")["ok"]
        wait_status(c, in_state("executing"), 60, "executing")
        assert d.proc is not None
        d.proc.send_signal(signal.SIGTERM)
        # still answering while it lands before exiting
        s = wait_status(c, in_state("landing"), 10, "landing on SIGTERM")
        assert "SIGTERM" in s["reason"]
    assert d.proc.wait(90.0) == 0  # that one SIGTERM: a second could race the exit
    log = d.log()
    assert "executing -> landing" in log and "landing -> landed" in log


def test_ground_robot_token_loss_holds_and_resume_needs_it_back(
    daemon: Callable[..., DaemonProcess],
) -> None:
    d = daemon()
    with d.client() as c, d.client() as ground:
        token = ground.session.liveliness().declare_token(f"groundrobot/{d.vehicle_id}/alive")
        load_and_plan(c)
        assert c.cmd("start")["ok"]
        wait_status(c, in_state("executing"), 60, "executing")
        token.undeclare()
        s = wait_status(c, in_state("failsafe"), 10, "failsafe on ground-robot token loss")
        assert s["failsafe"] == ["ground_link_lost"] and "ground_link_lost" in s["reason"]
        r = c.cmd("resume")
        assert not r["ok"] and "failsafe still active (ground_link_lost)" in r["error"]
        token = ground.session.liveliness().declare_token(f"groundrobot/{d.vehicle_id}/alive")
        wait_status(c, lambda s: s["failsafe"] == [], 10, "the cause to clear")
        r = c.cmd("resume")
        assert r["ok"] and r["state"] == "executing", r
        assert c.cmd("land")["ok"]
        wait_status(c, in_state("landed"), 60, "landed")
        token.undeclare()


def test_autostart_plans_and_flies_the_start_up_mission(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    mission = tmp_path / "short.yaml"
    mission.write_text(SHORT_MISSION)
    d = daemon(extra_args=["--mission", str(mission), "--autostart"])
    with d.client() as c:
        s = wait_status(c, in_state("executing"), PLAN_WAIT_S + 30, "autostarted flight")
        assert s["mission"]["name"] == "e2e-short" and s["plan"]["purpose"] == "mission"


def test_cmd_client_prints_the_reply_and_exits_by_ok(daemon: Callable[..., DaemonProcess]) -> None:
    d = daemon()
    base = [*missiond_argv(), "cmd", "--connect", d.endpoint, "--compact"]
    r = subprocess.run([*base, "status"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["state"] == "loaded"
    r = subprocess.run([*base, "goto", "20", "1", "1"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 1
    assert "outside the map" in json.loads(r.stdout)["error"]
    r = subprocess.run([*base, "--id", "nobody", "--timeout", "1", "status"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3 and "no reply" in r.stderr


def test_sigterm_with_on_sigterm_hold_exits_holding_and_the_restart_resumes_paused(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text("failsafe:\n  on_sigterm: hold\n")
    d = daemon(extra_args=["--config", str(cfg)])
    with d.client() as c:
        load_and_plan(c)
        assert c.cmd("start")["ok"]
        wait_status(c, in_state("executing"), 60, "executing")
    assert d.terminate(30.0) == 0
    assert "exiting while executing" in d.log()
    d.start()
    with d.client() as c:
        s = c.cmd("status")
        assert s["state"] == "paused" and "was executing" in s["reason"], s
        assert c.cmd("land")["ok"]
        wait_status(c, in_state("landed"), 60, "landed")


def test_endpoint_in_use_is_a_clear_error_and_leaves_the_journal_alone(
    daemon: Callable[..., DaemonProcess],
) -> None:
    from missiond.daemon.journal import Journal, MissionRecord, Progress

    d = daemon(start=False)
    j = Journal(d.state_dir)
    j.write_mission(MissionRecord("e2e-short", "<load yaml>", SHORT_MISSION, str(MAP.parent)))
    j.write_progress(Progress(phase="executing", waypoint_index=3, waypoint_count=16,
                              contact_points=((0.05, 0.05, 0.05),), has_mission=True))
    before = (d.state_dir / Journal.PROGRESS).read_bytes()
    host, port = d.endpoint.removeprefix("tcp/").split(":")
    with socket.socket() as busy:
        busy.bind((host, int(port)))
        busy.listen()
        r = subprocess.run(d.argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    assert "cannot open the peer session" in r.stderr and "Address already in use" in r.stderr
    assert (d.state_dir / Journal.PROGRESS).read_bytes() == before


def test_a_burst_of_commands_is_rate_limited_but_land_and_status_never_are(
    daemon: Callable[..., DaemonProcess],
) -> None:
    from missiond.daemon.ratelimit import DEFAULT_LIMITS

    d = daemon()
    with d.client() as c:
        burst = int(DEFAULT_LIMITS["resume"].burst)
        n = burst + 10
        handlers = [c.session.get(f"missiond/{d.vehicle_id}/cmd/resume", timeout=10.0)
                    for _ in range(n)]
        bodies = [json.loads(r.ok.payload.to_bytes()) for h in handlers for r in h
                  if r.ok is not None]
        assert len(bodies) == n and not any(b["ok"] for b in bodies)
        limited = [b for b in bodies if "rate limited" in b["error"]]
        refused = [b for b in bodies if "cannot resume while loaded" in b["error"]]
        # the bucket's burst get through to the state machine (which refuses them: loaded),
        # the rest are refused before they take effect, each with a retry time
        assert len(refused) >= burst and len(limited) >= 5, bodies
        assert len(refused) + len(limited) == n
        for b in limited:
            assert b["error"].startswith("resume: rate limited: 'resume' allows 2/s"), b
            assert 0 < b["retry_after_s"] <= 10, b
        # land is never limited, nor is status (the dashboard polls it)
        for _ in range(30):
            r = c.cmd("land")
            assert not r["ok"] and "not flying" in r["error"], r
        assert all(c.cmd("status")["ok"] for _ in range(150))
        # after the retry time, resume reaches the state machine again
        time.sleep(max(b["retry_after_s"] for b in limited))  # the advertised wait itself
        r = c.cmd("resume")
        assert "cannot resume while loaded" in r["error"], r


def test_load_outside_the_mission_directories_is_refused_without_echoing_the_file(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    secret = tmp_path / "secret.yaml"
    secret.write_text("password-hunter2-do-not-echo\n")
    d = daemon()
    with d.client() as c:
        for path in (str(secret), "/etc/passwd", "../../../../../../etc/passwd",
                     "configs/../../" + secret.name):
            r = load_paced(c, {"path": path})
            assert not r["ok"] and "outside the allowed directories" in r["error"], (path, r)
        # a mission text naming a map outside them is refused the same way
        r = load_paced(c, {"yaml": SHORT_MISSION.replace(str(MAP), str(secret))})
        assert not r["ok"] and "map: " in r["error"] and "outside the allowed" in r["error"], r
        # inside them, a file that is not a mission: named, its content not shown
        r = load_paced(c, {"path": "README.md"})
        assert not r["ok"] and "README.md" in r["error"], r
        r = load_paced(c, {"path": ".gitignore"})
        assert not r["ok"] and "got a value not shown" in r["error"], r
        assert ".venv" not in r["error"], r
        # the bundled missions load by absolute path
        r = load_paced(c, {"path": str(MAP.parent / "studio-relaxation.yaml")})
        assert r["ok"] and r["state"] == "loaded", r


def test_goto_from_a_position_estimate_outside_the_map_replans_from_the_nearest_free_point(
    daemon: Callable[..., DaemonProcess],
) -> None:
    """The soak's INVALID_START: near the reel corner the estimate lay up to 0.8 m past a
    wall. Here a journal puts the restarted (simulated) vehicle 0.15 m outside the map (its
    centre; the honest world calls the whole body beyond a bound a collision, so not 0.4 m)."""
    from missiond.daemon.journal import Journal, MissionRecord, Progress

    d = daemon(start=False)
    j = Journal(d.state_dir)
    j.write_mission(MissionRecord("e2e-short", "<load yaml>", SHORT_MISSION, str(MAP.parent)))
    j.write_progress(Progress(phase="paused", contact_points=((0.05, 0.05, 0.05),),
                              position_m=(-0.15, 1.5, 1.0), has_mission=True))
    d.start()
    with d.client() as c:
        events = EventLog(c)
        s = c.cmd("status")
        assert s["state"] == "paused" and s["position"][0] < 0, s
        r = c.cmd("goto", {"target": [2.4, 2.6, 1.5], "wait_s": PLAN_WAIT_S},
                  timeout_s=PLAN_WAIT_S + 10)
        assert r["ok"] and r["state"] == "executing", r
        assert "nearest free point" in c.cmd("status")["reason"]
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not any(
                "nearest free point" in e.get("reason", "") for e in events.items):
            time.sleep(0.05)  # events arrive asynchronously; bounded by the deadline
        ev = [e for e in events.items if "nearest free point" in e.get("reason", "")]
        assert ev and ev[0]["to"] == "executing" and "lies outside it" in ev[0]["reason"], ev
        assert c.cmd("land")["ok"]
        wait_status(c, in_state("landed"), 60, "landed")
