"""Fleet benchmark: command round trips through a Zenoh router to three daemons.

Starts ``missiond router`` and three real ``missiond run`` processes (ids ``uav1``..``uav3``,
simulated vehicles, Zenoh client mode dialling the router, temporary state directories) on
loopback, loads, plans and starts a short mission on each, and while all three fly and stream
telemetry sends ``status`` queries back to back, round robin over the three ids, from one
client session at the router (what ``missiond cmd --id`` and the dashboard's fleet view do).

    .venv/bin/python bench/bench_fleet.py [--duration 12] [--daemons 3] [--json]

Target (issue 16): every command round trip p99 < 10 ms, for each daemon and overall.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.bench_daemon import MISSION, free_port, pct, wait_ready  # noqa: E402
from missiond.wire.client import Client  # noqa: E402

TARGET_P99_MS = 10.0


def missiond_argv() -> list[str]:
    exe = Path(sys.executable).parent / "missiond"
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "missiond.cli"]


@contextlib.contextmanager
def fleet_processes(tmp: Path, n: int) -> Iterator[tuple[str, list[str]]]:
    """``missiond router`` and ``n`` client-mode daemons behind it; yields the router's
    endpoint and the ids. Every log goes to stderr when the body fails."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ids = [f"uav{k + 1}" for k in range(n)]
    procs: list[subprocess.Popen[bytes]] = []
    logs = [tmp / "router.log", *(tmp / f"{vid}.log" for vid in ids)]
    argvs = [[*missiond_argv(), "router", "--listen", endpoint]] + [
        [*missiond_argv(), "run", "--id", vid, "--mode", "client", "--connect", endpoint,
         "--state-dir", str(tmp / vid)] for vid in ids]
    try:
        for k, (argv, log_path) in enumerate(zip(argvs, logs, strict=True)):
            with log_path.open("wb") as log:
                procs.append(subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                              cwd=REPO))
            if k == 0:  # the daemons dial the router at start-up: it must be there first
                deadline = time.monotonic() + 30
                while "router listening" not in log_path.read_text(errors="replace"):
                    if time.monotonic() > deadline or procs[0].poll() is not None:
                        raise SystemExit("missiond router did not come up")
                    time.sleep(0.05)
        yield endpoint, ids
    except BaseException:
        for log_path in logs:
            if log_path.exists():
                sys.stderr.write(f"==== {log_path.name}\n{log_path.read_text(errors='replace')}")
        raise
    finally:
        for p in reversed(procs):  # daemons first, the router last
            p.terminate()
            try:
                p.wait(60)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=12.0,
                    help="measurement window, s (queries run back to back throughout)")
    ap.add_argument("--daemons", type=int, default=3, help="how many daemons (default 3)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as tmp, \
            fleet_processes(Path(tmp), args.daemons) as (endpoint, ids):
        return run(args, endpoint, ids)


def run(args: argparse.Namespace, endpoint: str, ids: list[str]) -> int:
    for vid in ids:
        with Client(vid, connect=[endpoint]) as waiting:
            wait_ready(waiting)
    with Client(connect=[endpoint]) as c:  # one session at the router for the whole fleet
        for vid in ids:
            assert c.raw("load", json.dumps({"yaml": MISSION}), vehicle_id=vid)["ok"]
            r = c.raw("plan", json.dumps({"wait_s": 60}), timeout_s=70, vehicle_id=vid)
            assert r["ok"] and r["state"] == "planned", r
            assert c.raw("start", vehicle_id=vid)["ok"]
        deadline = time.monotonic() + 60
        while any(c.raw("status", vehicle_id=vid)["state"] != "executing" for vid in ids):
            if time.monotonic() > deadline:
                raise SystemExit("not all executing within 60 s")
            time.sleep(0.05)
        rtt: dict[str, list[float]] = {vid: [] for vid in ids}
        states: set[str] = set()
        t0 = time.perf_counter()
        k = 0
        while time.perf_counter() - t0 < args.duration:
            vid = ids[k % len(ids)]
            k += 1
            q0 = time.perf_counter()
            s = c.raw("status", timeout_s=5, vehicle_id=vid)
            rtt[vid].append(time.perf_counter() - q0)
            if s.get("id") != vid:
                raise SystemExit(f"status for {vid} answered by {s.get('id')!r}")
            states.add(str(s["state"]))
        window_s = time.perf_counter() - t0
        for vid in ids:
            c.raw("land", vehicle_id=vid)
    every = [x for xs in rtt.values() for x in xs]
    seen = sorted(states)
    p50, p99, worst = pct(every, 50) * 1e3, pct(every, 99) * 1e3, max(every) * 1e3
    per_daemon = {vid: round(pct(xs, 99) * 1e3, 3) for vid, xs in rtt.items()}
    if args.json:
        print(json.dumps({
            "daemons": len(ids), "queries": len(every), "window_s": round(window_s, 2),
            "states_seen": seen, "rtt_ms_p50": round(p50, 3), "rtt_ms_p99": round(p99, 3),
            "rtt_ms_max": round(worst, 3), "per_daemon_rtt_ms_p99": per_daemon,
        }, indent=2))
        return 0
    met = max(p99, *per_daemon.values()) < TARGET_P99_MS
    print(f"missiond fleet bench ({len(ids)} client-mode daemons behind one router, "
          f"{len(every)} status queries round robin over {window_s:.1f} s while flying "
          f"{'/'.join(seen)})")
    print(f"  round trip via the router  p50 {p50:.2f} ms   p99 {p99:.2f} ms   "
          f"max {worst:.2f} ms")
    print("  p99 per daemon             " + "   ".join(
        f"{vid} {ms:.2f} ms" for vid, ms in per_daemon.items())
        + f"   (target p99 < {TARGET_P99_MS:g} ms: {'met' if met else 'MISSED'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
