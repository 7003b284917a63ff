"""The dashboard in a real 80 x 24 terminal (tmux) against the real daemon process.

The screen is read with ``tmux capture-pane -p``; the daemon is driven over Zenoh (plan, start)
and through the dashboard's own keys (p / y pauses, r / y resumes), then killed and restarted.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.conftest import DaemonProcess, missiond_argv

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed"),
]

STATE = re.compile(r"^\s*state\s+(\S+(?: lost)?)", re.MULTILINE)
WAYPOINT = re.compile(r"waypoint (\d+) / (\d+)")
DEPTH = re.compile(r"depth (\d+)")


class Terminal:
    """One tmux server on a private socket running one command in an 80 x 24 window."""

    def __init__(self, argv: list[str], cwd: Path) -> None:
        self.socket = f"missiond-test-{uuid.uuid4().hex[:8]}"
        cmd = " ".join(_quote(a) for a in argv)
        self._tmux("new-session", "-d", "-s", "dash", "-x", "80", "-y", "24", "-c", str(cwd),
                   f"{cmd}; echo DASHBOARD-EXITED $?; sleep 60")

    def _tmux(self, *args: str) -> str:
        out = subprocess.run(["tmux", "-L", self.socket, *args], capture_output=True,
                             text=True, timeout=10, check=True)
        return out.stdout

    def screen(self) -> str:
        return self._tmux("capture-pane", "-p", "-t", "dash")

    def keys(self, *keys: str) -> None:
        self._tmux("send-keys", "-t", "dash", *keys)

    def wait(self, pred: Callable[[str], bool], timeout_s: float, what: str) -> str:
        deadline = time.monotonic() + timeout_s
        text = ""
        while time.monotonic() < deadline:
            text = self.screen()
            if pred(text):
                return text
            assert "DASHBOARD-EXITED" not in text, f"dashboard exited:\n{text}"
            time.sleep(0.1)  # the frame rate is 4 Hz; re-read the screen, not synchronisation
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; screen:\n{text}")

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True,
                       timeout=10, check=False)


def _quote(a: str) -> str:
    return "'" + a.replace("'", "'\\''") + "'"


def state_of(text: str) -> str:
    m = STATE.search(text)
    return m.group(1) if m else ""


@pytest.fixture
def terminal_for() -> Iterator[Callable[[DaemonProcess], Terminal]]:
    made: list[Terminal] = []

    def make(d: DaemonProcess) -> Terminal:
        t = Terminal([*missiond_argv(), "dashboard", "--id", d.vehicle_id, "--connect",
                      d.endpoint], Path(__file__).resolve().parent.parent)
        made.append(t)
        return t

    yield make
    for t in made:
        t.close()


def test_dashboard_follows_a_mission_pauses_on_keys_and_survives_a_daemon_restart(
    daemon: Callable[..., DaemonProcess], terminal_for: Callable[[DaemonProcess], Terminal]
) -> None:
    d = daemon(extra_args=["--time-scale", "2"])
    term = terminal_for(d)
    first = term.wait(lambda s: state_of(s) == "LOADED" and "daemon ● alive" in s, 20,
                      "the loaded mission on screen")
    assert len(first.rstrip("\n").split("\n")) <= 24
    assert "depth 0" in first

    with d.client() as c:
        # generous: a cold numba cache compiles the planner kernels first
        assert c.cmd("plan", timeout_s=120)["ok"]
        term.wait(lambda s: state_of(s) == "PLANNED", 10, "state PLANNED")
        assert c.cmd("start")["ok"]

    # watch the flight: states, waypoint numbers and contact depths as they change
    states: list[str] = []
    waypoints: set[int] = set()
    depths: set[int] = set()
    paused_at: int | None = None
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        s = term.screen()
        st = state_of(s)
        if st and (not states or states[-1] != st):
            states.append(st)
        if m := WAYPOINT.search(s):
            waypoints.add(int(m.group(1)))
        if m := DEPTH.search(s):
            depths.add(int(m.group(1)))
        if st == "EXECUTING" and paused_at is None:
            term.keys("p")
            term.wait(lambda s: "pause? y/n" in s, 5, "the pause confirmation")
            term.keys("y")
            # the reply and the telemetry are two streams: either may be drawn first
            s = term.wait(lambda s: state_of(s) == "PAUSED" and "pause: ok" in s, 10,
                          "state PAUSED and the reply")
            states.append("PAUSED")
            m = WAYPOINT.search(s)
            paused_at = int(m.group(1)) if m else -1
            time.sleep(1.0)  # hold paused for a while: the waypoint must not advance
            m = WAYPOINT.search(term.screen())
            assert m is not None and int(m.group(1)) == paused_at
            term.keys("r")
            term.wait(lambda s: "resume? y/n" in s, 5, "the resume confirmation")
            term.keys("y")
            term.wait(lambda s: state_of(s) == "EXECUTING", 10, "state EXECUTING again")
        if st == "LANDED":
            break
        time.sleep(0.1)  # screen sampling period
    assert states[-1] == "LANDED", f"states seen: {states}"
    assert "EXECUTING" in states and "PAUSED" in states, f"states seen: {states}"
    assert len(waypoints) >= 3, f"waypoint numbers seen: {sorted(waypoints)}"
    assert 0 in depths and max(depths) >= 1, f"contact depths seen: {sorted(depths)}"
    assert "-> landed" in term.screen()

    # the daemon dies: the dashboard says so and keeps running
    d.kill()
    lost = term.wait(lambda s: state_of(s) == "daemon lost", 10, "'daemon lost'")
    assert "reconnecting" in lost
    # and finds it again when it comes back on the same endpoint
    d.start()
    back = term.wait(lambda s: state_of(s) not in ("", "daemon lost") and "daemon ● alive" in s,
                     20, "the restarted daemon")
    assert "daemon back" in back

    term.keys("q")
    term.wait(lambda s: "DASHBOARD-EXITED 0" in s, 10, "the dashboard to quit with status 0")
