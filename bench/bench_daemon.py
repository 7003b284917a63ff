"""Daemon benchmark: command round trip over Zenoh and control-loop jitter while telemetry
streams and the simulated vehicle flies.

Starts the real ``missiond run`` process (simulated vehicle, free loopback port, temporary
state directory), subscribes to its telemetry, loads and plans a short mission on the bundled
studio map, starts it, and while it flies sends ``status`` queries back to back from a second
process's Zenoh session. The loop jitter is the daemon's own measurement (``status`` with
``loop_since_tick``) over exactly the measurement window: |period - 1/rate| per tick.

    .venv/bin/python bench/bench_daemon.py [--duration 12] [--rate 20] [--json]

Targets (issue 5): round trip p99 < 10 ms, loop jitter p99 < 5 ms at 20 Hz.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from missiond.mission import data_dir  # noqa: E402
from missiond.wire.client import Client  # noqa: E402
from missiond.wire.contract import telemetry_key  # noqa: E402

MISSION = f"""
name: bench-short
map: {data_dir() / 'studio-map.yaml'}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
vehicle: {{radius: 0.2}}
start: [1.0, 2.0, 1.2]
goals: [[2.4, 2.3, 1.2], [1.0, 2.0, 1.5]]
acceptance_radius: 0.3
planner: {{kind: contact, samples: 300, seed: 0}}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def daemon_process(tmp: Path, *extra_args: str) -> Iterator[str]:
    """A real ``missiond run`` (simulated vehicle, id ``bench``, state under ``tmp``) on a free
    loopback port; yields its endpoint. Its log goes to stderr when the body fails."""
    exe = Path(sys.executable).parent / "missiond"
    argv = [str(exe)] if exe.exists() else [sys.executable, "-m", "missiond.cli"]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path = tmp / "daemon.log"
    with log_path.open("wb") as log:
        proc = subprocess.Popen(
            [*argv, "run", "--id", "bench", "--listen", endpoint, "--state-dir",
             str(tmp / "state"), *extra_args],
            stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
        )
    try:
        yield endpoint
    except BaseException:
        sys.stderr.write(log_path.read_text(errors="replace"))
        raise
    finally:
        proc.terminate()
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()


def wait_ready(c: Client) -> None:
    """Until the daemon's liveliness shows and it answers ``status`` (30 s each)."""
    if not c.wait_for_daemon(30):
        raise SystemExit("daemon did not come up within 30 s")
    deadline = time.monotonic() + 30
    while not c.cmd("status", timeout_s=5).get("ok"):
        if time.monotonic() > deadline:
            raise SystemExit("no status reply within 30 s")


def fly(c: Client) -> None:
    """Load, plan and start ``MISSION``; return once the daemon is executing (60 s each)."""
    r = c.cmd("load", {"yaml": MISSION})
    assert r["ok"], r
    r = c.cmd("plan", {"wait_s": 60}, timeout_s=70)
    assert r["ok"] and r["state"] == "planned", r
    assert c.cmd("start")["ok"]
    deadline = time.monotonic() + 60
    while c.cmd("status")["state"] != "executing":
        if time.monotonic() > deadline:
            raise SystemExit("not executing within 60 s")
        time.sleep(0.05)  # status polling interval


def pct(a: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(a), q))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=12.0,
                    help="measurement window, s (queries run back to back throughout)")
    ap.add_argument("--rate", type=float, default=20.0, help="telemetry rate, Hz")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench-daemon-") as tmp, \
            daemon_process(Path(tmp), "--rate", str(args.rate)) as endpoint:
        return run(args, endpoint)


def run(args: argparse.Namespace, endpoint: str) -> int:
    with Client("bench", connect=[endpoint]) as c:
        wait_ready(c)
        stamps: list[float] = []
        lock = threading.Lock()

        def on_sample(_: dict[str, object]) -> None:
            with lock:
                stamps.append(time.perf_counter())

        c.subscribe(telemetry_key("bench"), on_sample)
        fly(c)

        tick0 = int(c.cmd("status")["loop"]["ticks"])
        with lock:
            n_tel0 = len(stamps)
        t0 = time.perf_counter()
        rtt: list[float] = []
        states: set[str] = set()
        while time.perf_counter() - t0 < args.duration:
            q0 = time.perf_counter()
            s = c.cmd("status", timeout_s=5)
            rtt.append(time.perf_counter() - q0)
            states.add(s["state"])
        window_s = time.perf_counter() - t0
        final = c.cmd("status", {"loop_since_tick": tick0})
        with lock:
            tel = stamps[n_tel0:]
        loop = final["loop"]
        tel_rate = (len(tel) - 1) / (tel[-1] - tel[0]) if len(tel) > 1 else 0.0
        tel_gaps = np.diff(np.asarray(tel)) if len(tel) > 2 else np.zeros(1)
        figures = {
            "queries": len(rtt),
            "window_s": round(window_s, 2),
            "states_seen": sorted(states),
            "rtt_ms_p50": round(pct(rtt, 50) * 1e3, 3),
            "rtt_ms_p99": round(pct(rtt, 99) * 1e3, 3),
            "rtt_ms_max": round(max(rtt) * 1e3, 3),
            "loop_rate_hz": round(1e3 / loop["period_ms"], 1),
            "loop_ticks": loop["samples"],
            "loop_jitter_ms_p50": loop.get("jitter_ms_p50"),
            "loop_jitter_ms_p99": loop.get("jitter_ms_p99"),
            "loop_jitter_ms_max": loop.get("jitter_ms_max"),
            "loop_tick_ms_p99": loop.get("tick_ms_p99"),
            "loop_overruns": loop["overruns"],
            "telemetry_hz": round(tel_rate, 2),
            "telemetry_gap_ms_p99": round(float(np.percentile(tel_gaps, 99)) * 1e3, 2),
            "telemetry_dropped": final["telemetry_dropped"],
        }
        c.cmd("land")
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    ok_rtt = figures["rtt_ms_p99"] < 10.0
    ok_jit = (figures["loop_jitter_ms_p99"] or 0.0) < 5.0
    print(f"missiond daemon bench ({figures['queries']} status queries over "
          f"{figures['window_s']} s while flying {'/'.join(figures['states_seen'])}, "
          f"telemetry {figures['telemetry_hz']} Hz)")
    print(f"  command round trip  p50 {figures['rtt_ms_p50']:.2f} ms   "
          f"p99 {figures['rtt_ms_p99']:.2f} ms   max {figures['rtt_ms_max']:.2f} ms   "
          f"(target p99 < 10 ms: {'met' if ok_rtt else 'MISSED'})")
    print(f"  control loop        {figures['loop_rate_hz']} Hz, {figures['loop_ticks']} ticks: "
          f"jitter p50 {figures['loop_jitter_ms_p50']} ms   p99 "
          f"{figures['loop_jitter_ms_p99']} ms   max {figures['loop_jitter_ms_max']} ms   "
          f"tick p99 {figures['loop_tick_ms_p99']} ms   overruns since start "
          f"{figures['loop_overruns']}   "
          f"(target p99 < 5 ms: {'met' if ok_jit else 'MISSED'})")
    print(f"  telemetry           {figures['telemetry_hz']} Hz received, gap p99 "
          f"{figures['telemetry_gap_ms_p99']} ms, dropped at the daemon "
          f"{figures['telemetry_dropped']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
