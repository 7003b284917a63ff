"""Shared fixtures: free ports and a real ``missiond run`` daemon process.

``daemon`` (function-scoped factory) starts the real daemon as a subprocess on a free loopback
port with a temporary state directory and the simulated vehicle::

    def test_x(daemon):
        d = daemon(extra_args=["--time-scale", "10"])   # DaemonProcess, already answering
        with d.client() as c:                             # a missiond.wire Client on d.endpoint
            assert c.cmd("status")["ok"]
        d.kill(); d.start()                               # SIGKILL, then restart on the journal

Every wait has a deadline; the daemon's log is printed when a test fails and is kept in
``d.log_path``. ``wait_status(client, pred, timeout_s, what)`` polls the daemon's ``status``
until ``pred`` holds (the end-to-end tests' one way to wait for a state).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from missiond.cli import KERNEL_CACHE_LOCATORS, _default_cache_dir

if TYPE_CHECKING:
    from missiond.wire.client import Client

REPO = Path(__file__).resolve().parent.parent

# Kernels compiled in the test processes are cached as the CLI caches them
# (``planners.kernel_cache``): numba's own stamp is the kernel's file alone, so an edit to a
# function it inlines from another file (``planners.bits.voxel``) would load stale code.
os.environ.setdefault("NUMBA_CACHE_DIR", _default_cache_dir())
os.environ.setdefault("NUMBA_CACHE_LOCATOR_CLASSES", KERNEL_CACHE_LOCATORS)


@contextlib.contextmanager
def small_map_forms(small: bool) -> Iterator[None]:
    """Every map and roadmap small (the numpy forms, ``planners.jit``) or none (the
    kernels): the checks that both forms give one answer run each input through each."""
    from planners import jit

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(jit, "SMALL_MAP_VOXELS", 1 << 62 if small else -1)
        mp.setattr(jit, "SMALL_ROADMAP_NODES", 1 << 62 if small else -1)
        yield

Status = dict[str, Any]
# the status fields a timed-out wait reports
STATUS_BRIEF_KEYS = ("state", "reason", "waypoint_index", "waypoint_count", "planning",
                     "failsafe", "health")


# A ground robot: a Zenoh peer on the daemon's endpoint (argv[1]) holding the liveliness token
# argv[2] with a 2 s link lease; kill it to lose the robot.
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


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind to port 0, read, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


def missiond_argv() -> list[str]:
    """How to start the CLI: the venv's console script next to this interpreter, else -m."""
    exe = Path(sys.executable).parent / "missiond"
    if exe.exists():
        return [str(exe)]
    return [sys.executable, "-m", "missiond.cli"]


class DaemonProcess:
    """A ``missiond run`` subprocess; ``start`` waits until it answers ``status``."""

    def __init__(self, workdir: Path, *, vehicle_id: str = "uav",
                 extra_args: list[str] | None = None, env: dict[str, str] | None = None) -> None:
        self.vehicle_id = vehicle_id
        self.endpoint = free_endpoint()
        self.state_dir = workdir / "state"
        self.log_path = workdir / "daemon.log"
        self.extra_args = list(extra_args or [])
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self.cwd = REPO  # the daemon's working directory (systemd's default is /)

    @property
    def argv(self) -> list[str]:
        return [*missiond_argv(), "run", "--id", self.vehicle_id, "--listen", self.endpoint,
                "--state-dir", str(self.state_dir), *self.extra_args]

    def start(self, timeout_s: float = 30.0) -> DaemonProcess:
        if self.proc is not None and self.proc.poll() is None:
            raise RuntimeError("daemon already running")
        self.starts += 1
        log = self.log_path.open("ab")
        log.write(f"---- start #{self.starts}: {' '.join(self.argv)}\n".encode())
        log.flush()
        self.proc = subprocess.Popen(self.argv, stdout=log, stderr=subprocess.STDOUT,
                                     env=self.env, cwd=self.cwd)
        log.close()
        self.wait_ready(timeout_s)
        return self

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        from missiond.wire.client import Client

        deadline = time.monotonic() + timeout_s
        with Client(self.vehicle_id, connect=[self.endpoint]) as c:
            while time.monotonic() < deadline:
                if self.proc is not None and self.proc.poll() is not None:
                    raise RuntimeError(f"missiond exited with {self.proc.returncode}:\n"
                                       f"{self.log()}")
                try:
                    if c.cmd("status", timeout_s=1.0).get("ok"):
                        return
                except TimeoutError:
                    pass
                time.sleep(0.1)  # retry interval while the daemon starts, not synchronisation
        raise TimeoutError(f"missiond did not answer status within {timeout_s} s:\n{self.log()}")

    def client(self, **kwargs: Any) -> Any:
        """A ``missiond.wire.client.Client`` connected to this daemon (use as a context manager)."""
        from missiond.wire.client import Client

        return Client(self.vehicle_id, connect=[self.endpoint], **kwargs)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL and reap (no clean-up runs in the daemon)."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)

    def terminate(self, timeout_s: float = 30.0) -> int:
        """SIGTERM and wait for a clean exit; returns the exit status."""
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout_s)

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""


def load_paced(c: Client, args: dict[str, Any]) -> Status:
    """``load`` once it is past the rate limit (each load costs a token before the file is
    read: burst 3, then 1/s), waiting the daemon's advertised retry time."""
    for _ in range(10):
        r: Status = c.cmd("load", args)
        if r["ok"] or "rate limited" not in r["error"]:
            return r
        time.sleep(r["retry_after_s"])  # the daemon's own advertised wait
    raise AssertionError(f"load {args} stayed rate limited")


def wait_status(c: Client, pred: Callable[[Status], bool], timeout_s: float,
                what: str) -> Status:
    """Poll ``status`` on ``c`` until ``pred`` holds and return that status; fail the test with
    the last status at the deadline. Every reply must be ok."""
    deadline = time.monotonic() + timeout_s
    last: Status = {}
    while time.monotonic() < deadline:
        last = c.cmd("status", timeout_s=5.0)
        assert last["ok"], last
        if pred(last):
            return last
        time.sleep(0.05)  # polling interval between status replies
    brief = json.dumps({k: last.get(k) for k in STATUS_BRIEF_KEYS})
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}; last status: {brief}")


@pytest.fixture
def daemon(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[
    Callable[..., DaemonProcess]
]:
    """Factory: ``daemon(vehicle_id="uav", extra_args=[...], env={...}, start=True)``."""
    started: list[DaemonProcess] = []

    def make(*, vehicle_id: str = "uav", extra_args: list[str] | None = None,
             env: dict[str, str] | None = None, start: bool = True) -> DaemonProcess:
        work = tmp_path / f"daemon{len(started)}"
        work.mkdir()
        d = DaemonProcess(work, vehicle_id=vehicle_id, extra_args=extra_args, env=env)
        started.append(d)
        if start:
            d.start()
        return d

    yield make
    for d in started:
        if d.alive():
            try:
                d.terminate(15.0)
            except subprocess.TimeoutExpired:
                d.kill()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        for d in started:
            sys.stderr.write(f"\n==== missiond log ({d.log_path}) ====\n{d.log()}\n")


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    outcome = yield
    rep = outcome.get_result()  # type: ignore[attr-defined]
    setattr(item, "rep_" + rep.when, rep)


@contextlib.contextmanager
def fotokite_peer_daemon(d: DaemonProcess, mission: Path, time_scale: float,
                         truth_log: Path) -> Iterator[subprocess.Popen[bytes]]:
    """``missiond simulate fotokite`` of ``mission`` at ``time_scale`` (its scripted robot
    driving the mission's ``reel_path`` to ``d``, the world's truth in ``truth_log``), then
    the daemon ``d`` (made with ``start=False``) started on it with the Fotokite backend, told
    the station's pace (the reel's velocity is fed forward per second of its world) and
    holding at the end of the mission. The peer is ended after the block and must exit 0."""
    peer = subprocess.Popen(
        [*missiond_argv(), "simulate", "fotokite", "--listen", "tcp://127.0.0.1:0",
         "--mission", str(mission), "--time-scale", f"{time_scale:g}",
         "--reel-connect", d.endpoint, "--id", d.vehicle_id, "--truth-log", str(truth_log)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        assert peer.stdout is not None
        ready, _, _ = select.select([peer.stdout], [], [], 60.0)
        assert ready, "missiond simulate printed no URL within 60 s"
        url = peer.stdout.readline().decode().strip()
        cfg = mission.parent / "missiond.yaml"
        cfg.write_text(json.dumps({"mission": str(mission),
                                   "failsafe": {"on_complete": "hold"}}))
        d.extra_args = ["--backend", "fotokite", "--vehicle-url", url, "--config", str(cfg),
                        "--time-scale", f"{time_scale:g}"]
        d.start()
        yield peer
    finally:
        peer.terminate()
        assert peer.wait(15) == 0
