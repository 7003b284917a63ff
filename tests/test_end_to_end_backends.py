"""End to end through the real drivers: the ``missiond run`` process with ``--backend fotokite``
against the simulated ground station (TCP) and with ``--backend mavsdk`` against the simulated
PX4 vehicle (UDP), flying the bundled studio mission; then the wire faults, each ending in the
configured failsafe (hold) within the stated time while the daemon stays up.

The peers run in this process on ephemeral ports (their thread's errors re-raised at teardown),
so the tests can cut the link under the daemon's feet. Stated times: the Fotokite driver
declares link loss after ``FOTOKITE_TIMEOUT_S`` without ``!Pos``, the MAVLink drivers after
``HEARTBEAT_TIMEOUT_S`` without a heartbeat; the daemon's status shows the failsafe within
``FAILSAFE_MARGIN_S`` more (its control tick and the status round trip).
"""

from __future__ import annotations

import json
import select
import subprocess
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest

from hal.peers.fotokite_peer import FotokitePeer, PeerConfig
from hal.peers.mavlink_peer import MavlinkPeer, MavlinkPeerConfig
from hal.peers.model import FlightModel
from missiond.mission import data_dir, default_mission_path, load_mission
from missiond.wire.client import Client
from tests.conftest import DaemonProcess, missiond_argv, wait_status

TIME_SCALE = 2.0  # the simulated world runs twice as fast as the wall clock
FOTOKITE_TIMEOUT_S = 0.5
HEARTBEAT_TIMEOUT_S = 1.0
FAILSAFE_MARGIN_S = 1.0
PLAN_WAIT_S = 60.0  # a cold numba cache compiles the planner kernels on the first plan
# a straight-tether hop on the studio map: plans in a moment, flies for several seconds
NEAR_MISSION = f"""
name: e2e-near
map: {data_dir() / "studio-map.yaml"}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
vehicle: {{radius: 0.2}}
start: [0.6, 0.5, 0.9]
goals: [[0.6, 2.8, 1.6], [0.4, 0.6, 1.0]]
acceptance_radius: 0.3
planner: {{kind: raycast, samples: 300, seed: 0}}
"""

def _model() -> FlightModel:
    m = load_mission(default_mission_path())
    return FlightModel.create(m.obstacles, tether_origin_m=m.tether_origin_m,
                              reel_length_m=m.max_tether_length_m)


@pytest.fixture
def fotokite_peer() -> Iterator[FotokitePeer]:
    p = FotokitePeer(_model(), PeerConfig(time_scale=TIME_SCALE))
    p.listen_tcp()
    p.start()
    try:
        yield p
    finally:
        p.stop()


@pytest.fixture
def mavlink_peer() -> Iterator[MavlinkPeer]:
    p = MavlinkPeer(_model(), MavlinkPeerConfig(heartbeat_rate_hz=4.0, time_scale=TIME_SCALE))
    p.listen()
    p.start()
    try:
        yield p
    finally:
        p.stop()


def _config(tmp_path: Path, name: str, settings: dict[str, Any]) -> Path:
    path = tmp_path / f"missiond-{name}.yaml"
    path.write_text("vehicle:\n  settings: " + json.dumps(settings) + "\n")
    return path


def _start_daemon(daemon: Callable[..., DaemonProcess], tmp_path: Path, backend: str,
                  url: str, settings: dict[str, Any]) -> DaemonProcess:
    return daemon(extra_args=["--backend", backend, "--vehicle-url", url,
                              "--config", str(_config(tmp_path, backend, settings))])


def _both(*jobs: Callable[[], None]) -> None:
    """Run the jobs at once (they wait on real time, not on the CPU); re-raise the first
    failure in this thread."""
    with ThreadPoolExecutor(len(jobs)) as pool:
        for future in [pool.submit(job) for job in jobs]:
            future.result()


def _fly_the_studio_mission(d: DaemonProcess) -> None:
    with d.client() as c:
        s = c.cmd("status")
        assert s["mission"]["name"] == load_mission(default_mission_path()).name
        r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
        assert r["ok"] and r["state"] == "planned", r
        assert c.cmd("start")["ok"]
        wait_status(c, lambda s: s["state"] == "executing", 60, "airborne")
        # the relaxation mission wraps a shaft edge: the stack grows beyond the reel on the way
        wait_status(c, lambda s: len(s["contacts"]) >= 2, 120, "a contact on the stack")
        s = wait_status(c, lambda s: s["state"] in ("landing", "landed", "failsafe"), 180,
                        "the last waypoint")
        assert s["state"] != "failsafe", s
        s = wait_status(c, lambda s: s["state"] == "landed", 90, "landed")
        assert s["waypoint_index"] == s["waypoint_count"] - 1, s
        assert s["failsafe"] == []
    assert d.alive()


def test_the_daemon_flies_the_studio_mission_through_the_fotokite_ground_station_and_mavsdk(
    daemon: Callable[..., DaemonProcess], tmp_path: Path, fotokite_peer: FotokitePeer,
    mavlink_peer: MavlinkPeer,
) -> None:
    """Two daemons at once: ``vehicle.backend: fotokite`` against the simulated ground station,
    ``vehicle.backend: mavsdk`` against the simulated PX4 vehicle."""
    fotokite = _start_daemon(daemon, tmp_path, "fotokite", fotokite_peer.url, {})
    mavsdk = _start_daemon(daemon, tmp_path, "mavsdk", mavlink_peer.url, {})
    _both(lambda: _fly_the_studio_mission(fotokite), lambda: _fly_the_studio_mission(mavsdk))
    assert fotokite_peer.malformed_commands == 0
    verbs = {cmd.verb for cmd in fotokite_peer.received}
    assert {"RemoteControl", "StartTakeoff", "Pos", "MotorStop"} <= verbs
    assert mavlink_peer.setpoints_received > 100  # MAVSDK streamed offboard setpoints
    assert (6 << 16) in mavlink_peer.modes_seen  # OFFBOARD, as MAVSDK needs to see it


def _take_off_on_the_near_mission(c: Client) -> None:
    assert c.cmd("load", {"yaml": NEAR_MISSION})["ok"]
    r = c.cmd("plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
    assert r["ok"] and r["state"] == "planned", r
    assert c.cmd("start")["ok"]
    wait_status(c, lambda s: s["state"] == "executing", 60, "airborne")


def _time_to_failsafe(c: Client, stated_s: float, cause: str) -> float:
    t0 = time.monotonic()
    s = wait_status(c, lambda s: s["state"] == "failsafe" and cause in s["failsafe"],
                    stated_s + 5.0, f"failsafe {cause}")
    took = time.monotonic() - t0
    print(f"failsafe {cause} after {took:.2f} s (stated {stated_s} s)")  # shown with -s
    assert "holding" in s["reason"], s
    assert took <= stated_s + FAILSAFE_MARGIN_S, (took, s)
    return took


def _recover_and_resume(c: Client) -> None:
    wait_status(c, lambda s: s["failsafe"] == [], 10, "failsafe cleared")
    r = c.cmd("resume")
    assert r["ok"] and r["state"] == "executing", r


def _serial_faults(d: DaemonProcess, peer: FotokitePeer) -> None:
    with d.client() as c:
        _take_off_on_the_near_mission(c)

        # garbage on the line: counted and skipped by the driver, no failsafe
        for chunk in (b"\x00\xff\xfe\r\n", b"!Pos 1.0,abc,2\r\n", b"x" * 700 + b"\r\n",
                      bytes(range(256))):
            peer.inject(chunk)
        time.sleep(1.0)  # the window in which a failsafe must not happen
        s = c.cmd("status")
        assert s["state"] == "executing" and s["failsafe"] == [], s

        # the ground station goes silent
        peer.set_silent(True)
        _time_to_failsafe(c, FOTOKITE_TIMEOUT_S, "vehicle_link_lost")
        peer.set_silent(False)
        _recover_and_resume(c)

        # a line cut in half, then silence
        peer.drop_mid_line()
        _time_to_failsafe(c, FOTOKITE_TIMEOUT_S, "vehicle_link_lost")
        peer.set_silent(False)
        _recover_and_resume(c)

        assert c.cmd("land")["ok"]
        wait_status(c, lambda s: s["state"] == "landed", 90, "landed")
    assert d.alive()


def _heartbeat_fault(d: DaemonProcess, peer: MavlinkPeer) -> None:
    with d.client() as c:
        _take_off_on_the_near_mission(c)
        peer.stop_heartbeat()
        _time_to_failsafe(c, HEARTBEAT_TIMEOUT_S, "vehicle_link_lost")
        peer.stop_heartbeat(False)
        _recover_and_resume(c)
        assert c.cmd("land")["ok"]
        wait_status(c, lambda s: s["state"] == "landed", 90, "landed")
    assert d.alive()


def test_a_silent_garbled_or_torn_serial_line_and_a_stopped_heartbeat_end_in_the_hold_failsafe(
    daemon: Callable[..., DaemonProcess], tmp_path: Path, fotokite_peer: FotokitePeer,
    mavlink_peer: MavlinkPeer,
) -> None:
    """The serial faults against a ``fotokite`` daemon and a stopped heartbeat against a
    ``mavsdk`` daemon, at once; each daemon stays up and resumes after the link heals."""
    fotokite = _start_daemon(daemon, tmp_path, "fotokite", fotokite_peer.url,
                             {"telemetry_timeout_s": FOTOKITE_TIMEOUT_S})
    mavsdk = _start_daemon(daemon, tmp_path, "mavsdk", mavlink_peer.url,
                           {"heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S})
    _both(lambda: _serial_faults(fotokite, fotokite_peer),
          lambda: _heartbeat_fault(mavsdk, mavlink_peer))


def test_missiond_simulate_prints_the_url_to_connect_and_stops_on_sigterm() -> None:
    cases = [
        (["fotokite", "--listen", "tcp://127.0.0.1:0"], "tcp://127.0.0.1:"),
        (["fotokite", "--pty"], "/dev/"),
        (["mavlink", "--listen", "udp://127.0.0.1:0"], "udpout://127.0.0.1:"),
    ]
    procs = [subprocess.Popen([*missiond_argv(), "simulate", *argv], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE) for argv, _ in cases]
    try:
        for proc, (argv, prefix) in zip(procs, cases, strict=True):
            assert proc.stdout is not None
            ready, _, _ = select.select([proc.stdout], [], [], 60.0)
            assert ready, f"missiond simulate {' '.join(argv)} printed nothing within 60 s"
            line = proc.stdout.readline().decode().strip()
            assert line.startswith(prefix), (argv, line)
    finally:
        for proc in procs:
            proc.terminate()
        codes = [proc.wait(15) for proc in procs]
    assert codes == [0, 0, 0]
