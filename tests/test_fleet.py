"""A fleet: the dashboard's fleet model, client-mode config, and three real daemons in Zenoh
client mode behind one router on loopback.

The router is ``missiond router`` (the zenoh package's router session); the daemons dial it
and listen nowhere (two by ``--mode client --connect``, one by its config file's ``zenoh:``
section). Commands go through the router to one daemon by id (``missiond.wire.client.Client`` and
``missiond cmd --id``), and the dashboard's fleet model and link, on a real session, list all
three and follow one that goes away.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

from missiond.config import ConfigError, parse_config, with_overrides
from missiond.ui.fleet import NEXT_KEY, FleetLink, FleetModel
from missiond.ui.frame import render
from missiond.wire.contract import vehicle_of_alive_key
from missiond.wire.defaults import DEFAULT_ENDPOINT
from tests.conftest import REPO, DaemonProcess, free_endpoint, missiond_argv
from tests.hal.drivers import until
from tests.test_end_to_end import SHORT_MISSION

FLEET = ("uav1", "uav2", "uav3")


def mission_yaml(name: str) -> str:
    """The end-to-end tests' short studio mission, named ``name``."""
    return SHORT_MISSION.replace("name: e2e-short", f"name: {name}")


# ----------------------------------------------------------------- pure parts


def test_a_client_mode_daemon_listens_nowhere_unless_told() -> None:
    client = parse_config("zenoh: {mode: client, connect: [tcp/10.0.0.1:7447]}\n", "f.yaml")
    assert client.zenoh.mode == "client" and client.zenoh.listen == ()
    assert client.zenoh.connect == ("tcp/10.0.0.1:7447",)
    told = parse_config("zenoh: {mode: client, listen: [tcp/127.0.0.1:7450]}\n", "f.yaml")
    assert told.zenoh.listen == ("tcp/127.0.0.1:7450",)
    peer = parse_config("{}\n", "f.yaml")
    assert peer.zenoh.listen == (DEFAULT_ENDPOINT,)
    # --mode resets listen to the mode's default; --listen still wins
    assert with_overrides(peer, mode="client").zenoh.listen == ()
    assert with_overrides(peer, mode="client", listen=["tcp/127.0.0.1:7451"]).zenoh.listen == (
        "tcp/127.0.0.1:7451",)
    assert with_overrides(client, mode="peer").zenoh.listen == (DEFAULT_ENDPOINT,)
    with pytest.raises(ConfigError, match="--mode: 'hub'"):
        with_overrides(peer, mode="hub")


def test_the_fleet_is_read_off_the_alive_keys() -> None:
    assert vehicle_of_alive_key("missiond/uav2/alive") == "uav2"
    for key in ("missiond/uav2/telemetry", "groundrobot/uav2/alive", "missiond//alive",
                "missiond/a/b/alive"):
        assert vehicle_of_alive_key(key) is None


def test_tab_walks_the_fleet_and_a_prompt_never_follows_it() -> None:
    model = FleetModel(endpoint="tcp/127.0.0.1:7447", ground_template="groundrobot/{id}/alive")
    for vid in ("uav3", "uav1", "uav2"):
        assert model.add(vid) is not None
    assert model.add("uav1") is None
    assert model.shown == "uav3"  # the first found
    assert model.vehicles["uav2"].ground_key == "groundrobot/uav2/alive"
    model.on_key(NEXT_KEY)
    assert model.shown == "uav1"  # then id order, round
    assert model.on_key("l") is None and model.vehicles["uav1"].pending_verb == "land"
    model.on_key(NEXT_KEY)
    assert model.shown == "uav2" and model.vehicles["uav1"].pending_verb is None
    assert model.vehicles["uav1"].message == "land: cancelled"
    assert model.on_key("y") is None  # nothing asked on uav2
    model.on_key("p")
    assert model.on_key("y") == ("uav2", "pause")
    model.vehicles["uav1"].on_daemon_alive(True, 1.0)
    model.vehicles["uav1"].on_telemetry({"state": "executing"}, 1.0)
    model.vehicles["uav3"].on_daemon_alive(False, 1.0)
    assert [(e.vehicle_id, e.alive, e.state) for e in model.entries()] == [
        ("uav1", True, "executing"), ("uav2", None, None), ("uav3", False, None)]
    text = screen(model.snapshot(1.1))
    assert "uav1 executing" in text and "uav3 lost" in text and "tab" in text


def test_one_daemon_by_id_is_shown_as_before() -> None:
    model = FleetModel(endpoint="tcp/127.0.0.1:7447", listed=False)
    model.add("kite")
    model.on_key(NEXT_KEY)
    assert model.shown == "kite"
    snap = model.snapshot(0.0)
    assert snap.fleet == () and snap.vehicle_id == "kite"
    assert "fleet" not in screen(snap) and "tab" not in screen(snap)


def test_a_fleet_with_nobody_found_yet_says_what_it_waits_for() -> None:
    text = screen(FleetModel(endpoint="tcp/127.0.0.1:7447").snapshot(0.0))
    assert "missiond/*/telemetry" in text


# -------------------------------------------------------- router and daemons


def test_the_router_stops_at_once_on_sigterm_and_refuses_a_bad_endpoint(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    from missiond.cli import main

    assert main(["router", "--listen", "localhost"]) == 2
    assert "not a Zenoh endpoint" in capsys.readouterr().err
    for _ in range(3):  # the stop signal must reach the waiting thread whichever thread it hits
        router = Router(tmp_path)
        router.proc.terminate()
        assert router.proc.wait(5.0) == 0, router.log()
        assert "SIGTERM: closing the router" in router.log()


class Router:
    """``missiond router`` on a free loopback endpoint, up once it says so."""

    def __init__(self, workdir: Path) -> None:
        self.endpoint = free_endpoint()
        self.log_path = workdir / "router.log"
        with self.log_path.open("wb") as log:
            self.proc = subprocess.Popen(
                [*missiond_argv(), "router", "--listen", self.endpoint],
                stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
        deadline = time.monotonic() + 30.0
        while "router listening" not in self.log():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"missiond router did not come up:\n{self.log()}")
            time.sleep(0.05)  # polling the log while the router starts

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


class FleetDaemon(DaemonProcess):
    """A daemon in client mode dialling the router: its ``endpoint`` is the router's, so
    ``start``, ``client`` and the conftest waits reach it through the router."""

    def __init__(self, workdir: Path, vehicle_id: str, router: str, *,
                 by_config_file: bool) -> None:
        super().__init__(workdir, vehicle_id=vehicle_id)
        self.endpoint = router
        self.config_path: Path | None = None
        if by_config_file:
            self.config_path = workdir / "missiond.yaml"
            self.config_path.write_text(
                f"id: {vehicle_id}\nzenoh:\n  mode: client\n  connect: [{router}]\n")

    @property
    def argv(self) -> list[str]:
        how = (["--config", str(self.config_path)] if self.config_path is not None else
               ["--id", self.vehicle_id, "--mode", "client", "--connect", self.endpoint])
        return [*missiond_argv(), "run", *how, "--state-dir", str(self.state_dir)]


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[tuple[Router, dict[str, FleetDaemon]]]:
    router = Router(tmp_path)
    daemons: dict[str, FleetDaemon] = {}
    try:
        for k, vid in enumerate(FLEET):
            work = tmp_path / vid
            work.mkdir()
            daemons[vid] = FleetDaemon(work, vid, router.endpoint,
                                       by_config_file=k == len(FLEET) - 1)
        with ThreadPoolExecutor(len(FLEET)) as pool:  # the three start-ups overlap
            list(pool.map(lambda d: d.start(timeout_s=90.0), daemons.values()))
        yield router, daemons
    except BaseException:
        for d in daemons.values():
            print(f"==== {d.vehicle_id} ====\n{d.log()}")
        print(f"==== router ====\n{router.log()}")
        raise
    finally:
        for d in daemons.values():
            if d.alive():
                try:
                    d.terminate(15.0)
                except subprocess.TimeoutExpired:
                    d.kill()
        router.stop()


def test_three_client_daemons_behind_a_router_answer_for_themselves_and_the_dashboard_lists_them(
    fleet: tuple[Router, dict[str, FleetDaemon]], capsys: pytest.CaptureFixture[str],
) -> None:
    router, daemons = fleet
    for d in daemons.values():
        # client mode: the session dials the router and listens nowhere
        assert "zenoh: client session" in d.log() and "listen -," in d.log(), d.log()
        assert f"connect {router.endpoint}" in d.log()

    # one session at the router reaches each daemon by id, and each answers for itself
    with daemons["uav1"].client() as c:
        for vid in FLEET:
            r = c.raw("load", json.dumps({"yaml": mission_yaml(f"fleet-{vid}")}),
                      vehicle_id=vid)
            assert r["ok"], r
        for vid in FLEET:
            s = c.raw("status", vehicle_id=vid)
            assert s["ok"] and s["id"] == vid, s
            assert s["mission"]["name"] == f"fleet-{vid}", s["mission"]

    # missiond cmd --id addresses one daemon through the router
    from missiond.cli import main

    capsys.readouterr()
    assert main(["cmd", "--id", "uav2", "--connect", router.endpoint, "--compact",
                 "status"]) == 0
    reply = json.loads(capsys.readouterr().out)
    assert reply["id"] == "uav2" and reply["mission"]["name"] == "fleet-uav2"

    async def dashboard() -> None:
        model = FleetModel(endpoint=router.endpoint, ground_template="")
        link = FleetLink([router.endpoint])
        link.open(asyncio.get_running_loop(), model)
        try:
            def all_heard() -> bool:
                link.drain_telemetry(time.monotonic())
                return sorted(model.vehicles) == list(FLEET) and all(
                    m.telemetry is not None for m in model.vehicles.values())

            await until(all_heard, 15.0, "telemetry from all three daemons")
            for vid, m in model.vehicles.items():
                assert m.telemetry is not None and m.telemetry["id"] == vid
                assert m.daemon_alive is True
            entries = model.entries()
            assert [e.vehicle_id for e in entries] == list(FLEET)
            assert all(e.alive and e.state == "loaded" for e in entries), entries
            assert model.shown in FLEET
            text = screen(model.snapshot(time.monotonic()))
            assert "fleet" in text and all(f"{vid} loaded" in text for vid in FLEET), text
            assert "tab" in text
            # Tab walks the fleet in id order and comes back round
            seen = []
            for _ in FLEET:
                model.on_key(NEXT_KEY)
                seen.append(model.shown)
            assert sorted(seen) == list(FLEET)
            # a command from the dashboard goes to the daemon shown, through the router
            while model.shown != "uav3":
                model.on_key(NEXT_KEY)
            assert model.on_key("p") is None
            assert model.on_key("y") == ("uav3", "pause")
            reply = await asyncio.wait_for(
                asyncio.to_thread(link.command, "uav3", "status"), 10.0)
            assert reply["id"] == "uav3"
            # a daemon that goes away stays listed, as lost
            daemons["uav3"].kill()
            await until(lambda: model.vehicles["uav3"].daemon_alive is False, 10.0,
                        "uav3's token gone")
            assert "uav3 lost" in screen(model.snapshot(time.monotonic()))
            assert [e.alive for e in model.entries()] == [True, True, False]
        finally:
            await asyncio.to_thread(link.close)

    asyncio.run(dashboard())


def screen(snap: Any) -> str:
    console = Console(width=100, height=24, record=True, force_terminal=False,
                      color_system=None)
    console.print(render(snap))
    return console.export_text()
