"""The dashboard's model and renderer (pure) and its Zenoh link against a real fake daemon."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import AsyncIterator, Iterator
from typing import Any

import pytest
import zenoh
from rich.console import Console

from missiond.ui.frame import describe_event, render, sparkline
from missiond.ui.link import ZenohLink, event_from_payload
from missiond.ui.model import DashboardModel, Snapshot
from missiond.wire.session import session_config
from tests.conftest import free_endpoint
from tests.hal.drivers import until


def telemetry(**over: Any) -> dict[str, Any]:
    t: dict[str, Any] = {
        "t": 12.3,
        "state": "executing",
        "reason": "start command",
        "waypoint_index": 11,
        "waypoint_count": 41,
        "position": [1.2, 2.3, 1.1],
        "setpoint": {"r": 3.12, "elevation": 0.56, "azimuth": 0.78},
        "reading": {"r": 3.10, "elevation": 0.55, "azimuth": 0.79},
        "contacts": [[0.05, 0.05, 0.05], [1.30, 1.66, 1.20]],
        "static_length": 2.13,
        "cross_track": 0.12,
        "health": {"sensors": "ok", "vehicle_link": True},
    }
    t.update(over)
    return t


def screen(snap: Snapshot, width: int = 80, height: int = 24) -> str:
    console = Console(width=width, height=height, record=True, force_terminal=False,
                      color_system=None)
    console.print(render(snap))
    return console.export_text()


def model_with(tel: dict[str, Any] | None, now: float = 100.0) -> DashboardModel:
    m = DashboardModel()
    m.on_daemon_alive(True, now)
    if tel is not None:
        m.on_telemetry(tel, now)
        m.on_frame(now)
    return m


# ------------------------------------------------------------------ renderer


def test_frame_fits_an_80_by_24_terminal() -> None:
    text = screen(model_with(telemetry()).snapshot(100.1))
    lines = text.rstrip("\n").split("\n")
    assert len(lines) == 24
    assert max(len(line) for line in lines) <= 80


def test_frame_shows_state_waypoint_contacts_and_tether() -> None:
    text = screen(model_with(telemetry()).snapshot(100.1))
    assert "EXECUTING" in text
    assert "start command" in text
    assert "waypoint 12 / 41" in text
    assert "depth 1" in text
    assert "static 2.13 m" in text
    assert "CP1" in text and "(1.30, 1.66, 1.20)" in text
    assert "3.12" in text and "3.10" in text      # r setpoint vs reading
    assert "32.09" in text                         # elevation in degrees
    assert "cross-track 0.12 m" in text
    assert "sensors ok" in text


def test_a_view_shows_its_target_viewpoint_sight_and_camera_error() -> None:
    view = {"target": [0.7, 2.6, 0.8], "of": "point", "standoff_m": 1.5,
            "viewpoint": [0.52, 1.39, 1.67], "line_of_sight": True, "camera_error_deg": 1.234}
    text = screen(model_with(telemetry(view=view)).snapshot(100.1))
    lines = text.rstrip("\n").split("\n")
    assert len(lines) == 24 and max(len(line) for line in lines) <= 80
    row = next(line for line in lines if line.startswith(" view "))
    assert "(0.70, 2.60, 0.80) from (0.52, 1.39, 1.67)" in row
    assert "in sight" in row and "camera 1.2°" in row
    blocked = {**view, "of": "robot", "line_of_sight": False, "camera_error_deg": None}
    row = next(line for line in screen(model_with(telemetry(view=blocked)).snapshot(100.1))
               .split("\n") if line.startswith(" view "))
    assert "robot (0.70" in row and "blocked" in row and "camera -" in row
    # not viewing: no view row
    assert not any(line.startswith(" view ") for line in
                   screen(model_with(telemetry(view=None)).snapshot(100.1)).split("\n"))


def test_deep_contact_stack_keeps_the_reel_and_the_top_visible() -> None:
    stack = [[0.05, 0.05, 0.05]] + [[1.0 + k, 1.0, 1.0] for k in range(6)]
    text = screen(model_with(telemetry(contacts=stack)).snapshot(100.1))
    assert "depth 6" in text
    assert "reel" in text and "CP6" in text and "more" in text


def test_daemon_lost_is_shown_with_the_last_known_state() -> None:
    m = model_with(telemetry())
    m.on_daemon_alive(False, 101.0)
    text = screen(m.snapshot(104.0))
    assert "daemon lost" in text
    assert "last seen executing" in text
    assert "STALE" in text
    m.on_daemon_alive(True, 105.0)
    m.on_telemetry(telemetry(state="paused"), 105.0)
    text = screen(m.snapshot(105.1))
    assert "daemon lost" not in text.split("events")[0]
    assert "PAUSED" in text
    assert "daemon back" in text


def test_failsafe_planning_and_a_silent_daemon_stand_out() -> None:
    m = model_with(telemetry(state="failsafe", failsafe=["stale_sensors"], planning="goto",
                             vehicle_phase="holding"))
    text = screen(m.snapshot(100.1))
    assert "FAILSAFE" in text and "failsafe: stale_sensors" in text
    assert "planning (goto)" in text
    assert "vehicle holding" in text
    text = screen(m.snapshot(110.0))
    assert "daemon silent for 10 s" in text
    assert "STALE 10.0 s" in text


def test_no_telemetry_yet_says_what_it_waits_for() -> None:
    m = DashboardModel(vehicle_id="kite")
    text = screen(m.snapshot(0.0))
    assert "waiting for telemetry" in text
    assert "missiond/kite/telemetry" in text
    assert "waypoint - / -" in text


def test_malformed_telemetry_renders_dashes_instead_of_crashing() -> None:
    bad = {"state": 3, "waypoint_index": "x", "waypoint_count": None, "setpoint": [1, 2],
           "reading": {"r": "far"}, "contacts": [[1, 2], "x", [1, 2, float("nan")]],
           "static_length": True, "cross_track": float("inf"), "health": 7}
    text = screen(model_with(bad).snapshot(100.1))
    assert "waypoint - / -" in text
    assert "depth -" in text


def test_events_show_transitions_newest_last() -> None:
    m = model_with(telemetry())
    for k in range(30):
        m.on_event({"kind": "transition", "from": "a", "to": f"s{k}", "reason": f"r{k}"},
                   1_000.0 + k)
    text = screen(m.snapshot(100.1))
    assert "s29: r29" in text
    assert "s0:" not in text


def test_describe_event_handles_transitions_and_warnings() -> None:
    assert describe_event(
        {"kind": "transition", "from": "paused", "to": "executing", "reason": "resume"}
    ).plain == "paused -> executing: resume"
    assert describe_event({"kind": "warning", "message": "reading stale"}).plain == (
        "warning: reading stale")


def test_an_event_that_is_not_a_json_object_is_shown_as_its_text() -> None:
    assert event_from_payload(b'{"kind": "warning"}') == {"kind": "warning"}
    assert event_from_payload(b"not json") == {"kind": "event", "message": "not json"}
    assert event_from_payload(b"[1, 2]") == {"kind": "event", "message": "[1, 2]"}


def test_sparkline_scales_to_the_largest_value() -> None:
    assert sparkline([0.0, 0.5, 1.0], 10) == "▁▅█"
    assert sparkline([0.0, 0.0], 10) == "▁▁"
    assert len(sparkline([float(v) for v in range(100)], 40)) == 40
    assert sparkline([], 10) == ""


def test_keys_ask_for_confirmation_before_sending() -> None:
    m = model_with(telemetry())
    assert m.on_key("l") is None
    assert "land? y/n" in screen(m.snapshot(100.1))
    assert m.on_key("y") == "land"
    m.on_reply("land", {"ok": True, "state": "landing"})
    assert "land: ok (state landing)" in screen(m.snapshot(100.1))
    assert m.on_key("p") is None
    assert m.on_key("n") is None
    assert "pause: cancelled" in screen(m.snapshot(100.1))
    m.on_key("r")
    m.on_key("y")
    m.on_reply("resume", {"ok": False, "error": "illegal in executing"})
    assert "resume: refused: illegal in executing" in screen(m.snapshot(100.1))


# --------------------------------------------------------- zenoh, real peers


class FakeDaemon:
    """What the dashboard needs of missiond: telemetry, events, a token and a queryable, on
    keys written out as ``docs/protocol.md`` has them (so they pin the wire, not missiond.wire)."""

    def __init__(self, endpoint: str, vid: str = "uav") -> None:
        self.session = zenoh.open(session_config(listen=[endpoint]))
        self.vid = vid
        self.commands: list[str] = []
        self.tel = self.session.declare_publisher(f"missiond/{vid}/telemetry")
        self.evt = self.session.declare_publisher(f"missiond/{vid}/events")
        self.token = self.session.liveliness().declare_token(f"missiond/{vid}/alive")

        def on_query(q: zenoh.Query) -> None:
            verb = str(q.key_expr).rsplit("/", 1)[-1]
            self.commands.append(verb)
            q.reply(q.key_expr, json.dumps({"ok": True, "state": "paused"}))

        self.qbl = self.session.declare_queryable(f"missiond/{vid}/cmd/*", on_query)

    def close(self) -> None:
        for d in (self.qbl, self.token, self.evt, self.tel):
            with contextlib.suppress(zenoh.ZError):  # a test may have undeclared it already
                d.undeclare()
        self.session.close()


@contextlib.asynccontextmanager
async def opened_link(model: DashboardModel, endpoint: str,
                      ground_key: str) -> AsyncIterator[ZenohLink]:
    """A ``ZenohLink`` open on the running loop, feeding ``model``; closed on the way out."""
    link = ZenohLink("uav", [endpoint], ground_key)
    link.open(asyncio.get_running_loop(), on_event=model.on_event,
              on_daemon_alive=model.on_daemon_alive, on_ground_alive=model.on_ground_alive)
    try:
        yield link
    finally:
        await asyncio.to_thread(link.close)


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def fake_daemon(endpoint: str) -> Iterator[FakeDaemon]:
    d = FakeDaemon(endpoint)
    try:
        yield d
    finally:
        d.close()


def test_link_receives_telemetry_events_liveliness_and_answers_commands(
    fake_daemon: FakeDaemon, endpoint: str
) -> None:
    async def main() -> None:
        m = DashboardModel()
        async with opened_link(m, endpoint, "groundrobot/uav/alive") as link:
            await until(lambda: m.daemon_alive is True, 5.0, "daemon liveliness")
            # a put sent before the subscription has propagated is lost: keep publishing
            got: list[dict[str, Any]] = []

            def heard() -> bool:
                fake_daemon.tel.put(json.dumps(telemetry(waypoint_index=3)))
                fake_daemon.evt.put(json.dumps({"kind": "transition", "from": "planned",
                                                "to": "executing", "reason": "start"}))
                got.extend(link.drain_telemetry())
                return bool(got) and any(e.get("to") == "executing" for _, e in m.events)

            await until(heard, 5.0, "telemetry and an event")
            assert got[-1]["waypoint_index"] == 3
            ground = fake_daemon.session.liveliness().declare_token("groundrobot/uav/alive")
            await until(lambda: m.ground_alive is True, 5.0, "ground robot token")
            ground.undeclare()
            await until(lambda: m.ground_alive is False, 5.0, "ground robot token loss")
            reply = await asyncio.wait_for(asyncio.to_thread(link.command, "pause"), 5.0)
            assert reply == {"ok": True, "state": "paused"}
            assert fake_daemon.commands == ["pause"]
            fake_daemon.token.undeclare()
            await until(lambda: m.daemon_alive is False, 5.0, "daemon loss")

    asyncio.run(main())


def test_command_without_a_daemon_times_out(endpoint: str) -> None:
    async def main() -> None:
        m = DashboardModel()
        async with opened_link(m, endpoint, "") as link:
            t0 = time.monotonic()
            with pytest.raises(TimeoutError):
                await asyncio.to_thread(link.command, "pause", 0.5)
            assert time.monotonic() - t0 < 3.0
            assert m.daemon_alive is None

    asyncio.run(main())


def test_dashboard_without_a_terminal_says_what_to_use_instead(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from missiond.cli import main

    assert main(["dashboard", "--connect", "tcp/127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "stdout is not a terminal" in err and "missiond cmd status" in err


def test_kernels_compiling_is_shown_until_ready() -> None:
    m = model_with(telemetry(state="loaded",
                             kernels={"state": "compiling", "done": 2, "total": 6}))
    assert "compiling planner kernels (2/6)" in screen(m.snapshot(100.1))
    m.on_telemetry(telemetry(state="loaded",
                             kernels={"state": "loading", "done": 5, "total": 6}), 100.2)
    assert "loading planner kernels (5/6)" in screen(m.snapshot(100.3))
    m.on_telemetry(telemetry(state="loaded", kernels={"state": "ready", "done": 6, "total": 6}),
                   100.4)
    assert "planner kernels" not in screen(m.snapshot(100.5))
