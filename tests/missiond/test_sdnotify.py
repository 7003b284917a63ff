"""The notify protocol against a real unix datagram socket (path and abstract namespace)."""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from missiond.daemon.sdnotify import Notifier, watchdog_period_s


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[tuple[str, socket.socket]]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield path, sock
    sock.close()


def recv(sock: socket.socket) -> list[str]:
    return sock.recv(4096).decode().split("\n")


def test_ready_status_watchdog_and_stopping_arrive_as_datagrams(
    notify_socket: tuple[str, socket.socket],
) -> None:
    path, sock = notify_socket
    n = Notifier({"NOTIFY_SOCKET": path})
    assert n.enabled
    assert n.ready("idle, no mission")
    assert recv(sock) == ["READY=1", f"MAINPID={os.getpid()}", "STATUS=idle, no mission"]
    assert n.status("executing\nwaypoint 3/40")
    assert recv(sock) == ["STATUS=executing waypoint 3/40"]
    assert n.watchdog()
    assert recv(sock) == ["WATCHDOG=1"]
    assert n.stopping("landing on SIGTERM")
    assert recv(sock) == ["STOPPING=1", "STATUS=landing on SIGTERM"]
    n.close()


def test_abstract_namespace_socket_is_addressed_with_at_sign() -> None:
    name = f"missiond-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        n = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert n.watchdog()
        assert recv(sock) == ["WATCHDOG=1"]
    finally:
        sock.close()


def test_without_notify_socket_every_call_is_a_quiet_no_op() -> None:
    n = Notifier({})
    assert not n.enabled
    assert not n.ready("x") and not n.watchdog() and not n.stopping()


def test_a_vanished_socket_makes_sends_return_false_not_raise(tmp_path: Path) -> None:
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert not n.watchdog()
    assert not n.watchdog()


def test_field_without_equals_sign_is_misuse(notify_socket: tuple[str, socket.socket]) -> None:
    n = Notifier({"NOTIFY_SOCKET": notify_socket[0]})
    with pytest.raises(ValueError, match="NAME=value"):
        n.notify("READY")


def test_watchdog_period_is_half_of_watchdog_usec_for_this_process_only() -> None:
    assert watchdog_period_s({"WATCHDOG_USEC": "5000000"}) == pytest.approx(2.5)
    me = str(os.getpid())
    assert watchdog_period_s({"WATCHDOG_USEC": "400000", "WATCHDOG_PID": me}) == pytest.approx(0.2)
    assert watchdog_period_s({"WATCHDOG_USEC": "400000", "WATCHDOG_PID": "1"}) is None
    assert watchdog_period_s({}) is None
    assert watchdog_period_s({"WATCHDOG_USEC": "soon"}) is None


def test_daemon_sends_ready_status_watchdog_and_stopping_to_a_real_socket(
    tmp_path: Path, daemon,  # type: ignore[no-untyped-def]
) -> None:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(20.0)
    try:
        d = daemon(env={"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "400000"})
        got: list[list[str]] = []

        def until(pred) -> list[str]:  # type: ignore[no-untyped-def]
            while True:  # each recv has the socket's 20 s deadline
                fields = recv(sock)
                got.append(fields)
                if pred(fields):
                    return fields

        ready = until(lambda f: "READY=1" in f)
        assert f"MAINPID={d.proc.pid}" in ready
        assert any(f.startswith("STATUS=loaded") for f in ready)
        for _ in range(3):  # every 0.2 s (half of WATCHDOG_USEC) while the loop is healthy
            until(lambda f: f == ["WATCHDOG=1"])
        assert d.terminate(30.0) == 0
        stopping = until(lambda f: "STOPPING=1" in f)
        assert any(f.startswith("STATUS=stopping") for f in stopping)
    finally:
        sock.close()
