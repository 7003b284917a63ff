"""WATCHDOG=1 comes from the control loop only while it is healthy: an in-process daemon (real
Zenoh on a free loopback port, a real notify datagram socket) whose vehicle starts failing
stops petting the watchdog, so systemd would restart it."""

from __future__ import annotations

import asyncio
import socket
import time
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest

from hal.types import FlightPhase, TetherReading, TetherSetpoint
from missiond.config import DaemonConfig, ZenohConfig
from missiond.daemon.sdnotify import Notifier
from missiond.daemon.service import Daemon
from tests.conftest import free_endpoint


class FlakyVehicle:
    """On the ground, streaming fresh readings until ``broken`` is set; then ``latest`` raises."""

    def __init__(self) -> None:
        self.broken = False

    async def connect(self, *, timeout_s: float) -> None:
        pass

    async def take_off(self, *, timeout_s: float) -> None:
        pass

    async def command(self, setpoint: TetherSetpoint) -> None:
        pass

    async def readings(self) -> AsyncIterator[TetherReading]:  # pragma: no cover - unused
        while True:
            yield TetherReading(time.monotonic(), 0.1, 1.0, 0.0)
            await asyncio.sleep(0.1)

    def latest(self) -> TetherReading | None:
        if self.broken:
            raise RuntimeError("driver crashed")
        return TetherReading(time.monotonic(), 0.1, 1.0, 0.0)

    def phase(self) -> FlightPhase:
        return FlightPhase.ON_GROUND

    async def hold(self) -> None:
        pass

    async def land(self, *, timeout_s: float) -> None:
        pass

    async def close(self) -> None:
        pass


def test_watchdog_pings_stop_when_the_control_loop_keeps_failing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.setblocking(False)
    monkeypatch.setenv("WATCHDOG_USEC", "200000")  # ping every 0.1 s
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    vehicle = FlakyVehicle()
    cfg = DaemonConfig(zenoh=ZenohConfig(listen=(free_endpoint(),)),
                       state_dir=str(tmp_path / "state"))

    def factory(*args: Any, **kwargs: Any) -> FlakyVehicle:
        return vehicle

    daemon = Daemon(cfg, vehicle_factory=factory,  # type: ignore[arg-type]
                    notifier=Notifier({"NOTIFY_SOCKET": path}))

    def drain() -> list[str]:
        out = []
        while True:
            try:
                out.append(sock.recv(4096).decode())
            except BlockingIOError:
                return out

    async def main() -> tuple[list[str], list[str]]:
        task = asyncio.get_running_loop().create_task(daemon.run())
        async with asyncio.timeout(30):
            # polls a non-blocking socket; the deadline bounds it
            while not any("READY=1" in m for m in drain_into(seen)):  # noqa: ASYNC110
                await asyncio.sleep(0.05)
        await asyncio.sleep(1.0)  # the healthy window being observed
        healthy = drain()
        vehicle.broken = True
        await asyncio.sleep(0.6)  # > 5 failing ticks at 20 Hz: the loop is now unhealthy
        drain()
        await asyncio.sleep(1.0)  # the unhealthy window being observed
        unhealthy = drain()
        daemon.request_stop("test over")
        async with asyncio.timeout(30):
            await task
        return healthy, unhealthy

    seen: list[str] = []

    def drain_into(acc: list[str]) -> list[str]:
        acc.extend(drain())
        return acc

    try:
        healthy, unhealthy = asyncio.run(main())
    finally:
        sock.close()
    assert healthy.count("WATCHDOG=1") >= 5
    assert "WATCHDOG=1" not in unhealthy
    assert daemon.stats.errors > 5
