"""The daemon's Zenoh bus with real peer sessions on loopback (scouting off, free ports)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from collections.abc import Iterator
from typing import Any

from missiond.config import ZenohConfig
from missiond.wire.client import Client
from missiond.wire.contract import COMMAND_QUEUE, error, ok, telemetry_key
from missiond.wire.daemon_bus import Command, DaemonBus
from tests.conftest import free_endpoint


async def _wait_until(pred, timeout_s: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    # polls state that Zenoh threads update; the deadline bounds it
    async with asyncio.timeout(timeout_s):
        while not pred():  # noqa: ASYNC110
            await asyncio.sleep(0.01)


@contextlib.contextmanager
def bus_and_client(vid: str, **bus_args: Any) -> Iterator[tuple[DaemonBus, Client]]:
    """An open ``DaemonBus`` listening on a free port and a ``Client`` connected to it; call
    from the event loop. The client closes first, then the bus."""
    ep = free_endpoint()
    bus = DaemonBus(ZenohConfig(listen=(ep,)), vid, **bus_args)
    bus.open()
    try:
        client = Client(vid, connect=[ep])
        try:
            yield bus, client
        finally:
            client.close()
    finally:
        bus.close()


def test_commands_are_answered_from_the_event_loop_with_json() -> None:
    async def main() -> None:
        loop_thread = threading.get_ident()
        seen: list[tuple[str, int]] = []
        bus: DaemonBus

        def on_command(cmd: Command) -> None:
            seen.append((cmd.verb, threading.get_ident()))
            try:
                bus.reply(cmd, ok(verb=cmd.verb, args=cmd.args()))
            except ValueError as exc:
                bus.reply(cmd, error(str(exc)))

        with bus_and_client("t1", on_command=on_command) as (bus, client):
            assert await asyncio.to_thread(client.wait_for_daemon, 5.0)
            r = await asyncio.to_thread(client.cmd, "goto", {"target": [1, 2, 3]})
            assert r == {"ok": True, "verb": "goto", "args": {"target": [1, 2, 3]}}
            r = await asyncio.to_thread(client.raw, "load", b"not json", timeout_s=5.0)
            assert r["ok"] is False and "not JSON" in r["error"]
            r = await asyncio.to_thread(client.raw, "load", b"[1]", timeout_s=5.0)
            assert r["ok"] is False and "JSON object" in r["error"]
        assert all(tid == loop_thread for _, tid in seen)

    asyncio.run(main())


def test_full_command_queue_answers_busy_instead_of_dropping() -> None:
    async def main() -> None:
        held: list[Command] = []
        with bus_and_client("t2", on_command=held.append) as (bus, client):
            assert await asyncio.to_thread(client.wait_for_daemon, 5.0)
            n = COMMAND_QUEUE + 20
            session = client.session
            handlers = [session.get("missiond/t2/cmd/status", timeout=10.0) for _ in range(n)]
            await _wait_until(lambda: len(held) + bus.busy_replies >= n, 10.0)
            assert len(held) == COMMAND_QUEUE and bus.busy_replies == 20
            for cmd in held:
                bus.reply(cmd, ok())

            def collect() -> list[dict]:  # type: ignore[type-arg]
                return [json.loads(r.ok.payload.to_bytes()) for h in handlers for r in h if r.ok]

            bodies = await asyncio.to_thread(collect)
            assert len(bodies) == n
            assert sum(1 for b in bodies if b.get("error", "").startswith("busy")) == 20

    asyncio.run(main())


def test_telemetry_and_events_reach_a_subscriber() -> None:
    async def main() -> None:
        got: asyncio.Queue[dict] = asyncio.Queue()  # type: ignore[type-arg]
        loop = asyncio.get_running_loop()
        with bus_and_client("t3", on_command=lambda c: None) as (bus, client):
            assert await asyncio.to_thread(client.wait_for_daemon, 5.0)
            client.subscribe(telemetry_key("t3"),
                             lambda d: loop.call_soon_threadsafe(got.put_nowait, d))
            pub = bus._tel_pub
            async with asyncio.timeout(5.0):  # wait for the subscription to be matched
                while not pub.matching_status.matching:  # noqa: ASYNC110
                    await asyncio.sleep(0.01)
            bus.publish_telemetry({"t": 1.0, "state": "idle"})
            async with asyncio.timeout(5.0):
                assert await got.get() == {"t": 1.0, "state": "idle"}

    asyncio.run(main())


def test_ground_robot_token_appearing_and_vanishing_is_reported_on_the_loop() -> None:
    async def main() -> None:
        changes: list[bool] = []
        with bus_and_client("t4", on_command=lambda c: None,
                            ground_token_key="groundrobot/t4/alive",
                            on_ground_link=changes.append) as (_bus, client):
            assert await asyncio.to_thread(client.wait_for_daemon, 5.0)
            tok = client.session.liveliness().declare_token("groundrobot/t4/alive")
            await _wait_until(lambda: changes == [True])
            tok.undeclare()
            await _wait_until(lambda: changes == [True, False])

    asyncio.run(main())


def test_command_payloads_are_decoded_off_the_event_loop(monkeypatch: Any) -> None:
    """A 1 MiB or deeply nested payload is decoded on the Zenoh thread that received it, so
    the control loop's thread never spends the decoding time."""
    from missiond.wire import daemon_bus

    decoded_on: list[int] = []
    real_decode = daemon_bus.decode

    def spy(data: bytes) -> Any:
        decoded_on.append(threading.get_ident())
        return real_decode(data)

    monkeypatch.setattr(daemon_bus, "decode", spy)

    async def main() -> None:
        loop_thread = threading.get_ident()
        bus: DaemonBus

        def on_command(cmd: Command) -> None:
            try:
                bus.reply(cmd, ok(n=len(cmd.args())))
            except ValueError as exc:
                bus.reply(cmd, error(str(exc)))

        with bus_and_client("t9", on_command=on_command) as (bus, client):
            assert await asyncio.to_thread(client.wait_for_daemon, 5.0)
            big = json.dumps({"yaml": "x" * 900_000}).encode()
            r = await asyncio.to_thread(client.raw, "load", big, timeout_s=5.0)
            assert r == {"ok": True, "n": 1}
            deep = b'{"a": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
            r = await asyncio.to_thread(client.raw, "load", deep, timeout_s=5.0)
            assert not r["ok"] and "nested too deep" in r["error"], r
        assert len(decoded_on) == 2
        assert loop_thread not in decoded_on

    asyncio.run(main())
