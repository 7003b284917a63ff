"""Hostile-input benchmark: the control loop's jitter while the daemon is sent issue 14's
hostile loads, on the ground (where ``load`` reads and parses them) and in flight.

Starts the real ``missiond run`` process (simulated vehicle, free loopback port, temporary
state directory, ``missions_dir`` a temporary directory holding a 2 GB sparse mission file and
a FIFO). Two sender threads, each with its own Zenoh session, send at ``--rate`` queries per
second in all (the issue's fuzzing of 7,700 commands in 25 s was ~300/s), round robin:

* ``load {"yaml": ...}``: a 567-byte class mission whose ``start:`` is a level-9 alias bomb
  (10^9 nodes expanded);
* ``load {"path": "huge.yaml"}``: a 2 GB file; ``load {"path": "pipe.yaml"}``: a FIFO;
* ``goto`` and ``load`` payloads of JSON nested 100,000 deep.

Window 1: the mission loaded, on the ground (each load that passes the rate limit is opened
and parsed off the loop). Window 2: the same flood while the vehicle flies (``load`` is
refused while airborne before any file is read; the deep JSON is still scanned). Each
window's loop jitter is the daemon's own measurement (``status`` with ``loop_since_tick``):
|period - 1/rate| per tick. Every reply must be one line ``{"ok": false, "error": ...}``.

    .venv/bin/python bench/bench_hostile.py [--duration 8] [--rate 100] [--json]

Target (issue 14): loop jitter p99 < 5 ms while the hostile input is processed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.bench_daemon import MISSION, daemon_process, fly, pct, wait_ready  # noqa: E402
from missiond.mission import data_dir  # noqa: E402
from missiond.wire.client import Client  # noqa: E402
from missiond.wire.contract import cmd_key  # noqa: E402

VID = "bench"
JITTER_TARGET_MS = 5.0
HUGE_FILE_BYTES = 2 << 30  # sparse: no disk is used


def alias_bomb_mission(levels: int = 9, width: int = 10) -> str:
    """A mission of under 1 KB whose ``start:`` expands to ``width ** levels`` nodes."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    lines.append(f"start: *a{levels - 1}")
    return (f"name: bomb\nmap: {data_dir() / 'studio-map.yaml'}\n"
            "tether: {origin: [0.05, 0.05, 0.05], max_length: 8.0}\n"
            "goals: [[2.4, 2.3, 1.2]]\n" + "\n".join(lines) + "\n")


def hostile_queries() -> list[tuple[str, str, bytes]]:
    """(name, verb, payload) of each hostile input."""
    deep = "[" * 100_000 + "]" * 100_000
    return [
        ("alias bomb", "load", json.dumps({"yaml": alias_bomb_mission()}).encode()),
        ("2 GB file", "load", json.dumps({"path": "huge.yaml"}).encode()),
        ("FIFO", "load", json.dumps({"path": "pipe.yaml"}).encode()),
        ("deep JSON goto", "goto", ('{"target": ' + deep + "}").encode()),
        ("deep JSON load", "load", ('{"yaml": ' + deep + "}").encode()),
    ]


class Flood:
    """Sender threads sending the hostile queries back to back until stopped; each reply is
    checked (one JSON object, ``ok: false``, a one-line error) and its kind counted."""

    def __init__(self, endpoint: str, rate_hz: float, threads: int = 2) -> None:
        self.endpoint = endpoint
        self.period_s = threads / rate_hz  # per thread
        self.queries = hostile_queries()
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.kinds: Counter[str] = Counter()
        self.bad: list[str] = []
        self.rtt_s: list[float] = []
        self.threads = [threading.Thread(target=self._send, args=(k,), daemon=True)
                        for k in range(threads)]

    def __enter__(self) -> Flood:
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(30)

    def _send(self, k: int) -> None:
        with Client(VID, connect=[self.endpoint]) as c:
            i = k
            next_s = time.perf_counter()
            while not self.stop.is_set():
                next_s += self.period_s
                wait = next_s - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)  # the sending rate, not synchronisation
                name, verb, payload = self.queries[i % len(self.queries)]
                i += 1
                t0 = time.perf_counter()
                replies = [r for r in c.session.get(cmd_key(VID, verb), payload=payload,
                                                    timeout=10.0) if r.ok is not None]
                took = time.perf_counter() - t0
                kind = self._kind(name, replies)
                with self.lock:
                    self.kinds[kind] += 1
                    self.rtt_s.append(took)

    def _kind(self, name: str, replies: list[Any]) -> str:
        if len(replies) != 1:
            self._fault(f"{name}: {len(replies)} replies")
            return "no reply"
        body = json.loads(replies[0].ok.payload.to_bytes())
        error = str(body.get("error", ""))
        if body.get("ok") is not False or not error or "\n" in error or "internal" in error:
            self._fault(f"{name}: {body!r:.200}")
            return "bad reply"
        if "rate limited" in error:
            return "rate limited"
        if "cannot load a mission while" in error:
            return "refused: airborne"
        return f"{name}: refused"

    def _fault(self, what: str) -> None:
        with self.lock:
            self.bad.append(what)


def window(c: Client, endpoint: str, duration_s: float, rate_hz: float) -> dict[str, Any]:
    """Flood for ``duration_s`` and return the loop's figures over exactly that window."""
    tick0 = int(c.cmd("status")["loop"]["ticks"])
    states: set[str] = set()
    status_rtt: list[float] = []
    with Flood(endpoint, rate_hz) as flood:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < duration_s:
            q0 = time.perf_counter()
            states.add(c.cmd("status", timeout_s=5)["state"])
            status_rtt.append(time.perf_counter() - q0)
            time.sleep(0.05)  # a dashboard's polling, alongside the flood
    loop = c.cmd("status", {"loop_since_tick": tick0})["loop"]
    return {
        "states_seen": sorted(states),
        "hostile_replies": dict(sorted(flood.kinds.items())),
        "bad_replies": flood.bad[:5],
        "hostile_rtt_ms_p99": round(pct(flood.rtt_s, 99) * 1e3, 2) if flood.rtt_s else None,
        "status_rtt_ms_p99": round(pct(status_rtt, 99) * 1e3, 2),
        "loop_ticks": loop["samples"],
        "loop_jitter_ms_p50": loop.get("jitter_ms_p50"),
        "loop_jitter_ms_p99": loop.get("jitter_ms_p99"),
        "loop_jitter_ms_max": loop.get("jitter_ms_max"),
        "loop_tick_ms_p99": loop.get("tick_ms_p99"),
    }


def run(args: argparse.Namespace, endpoint: str) -> dict[str, Any]:
    with Client(VID, connect=[endpoint]) as c:
        wait_ready(c)
        assert c.cmd("load", {"yaml": MISSION})["ok"]
        figures = {"ground": window(c, endpoint, args.duration, args.rate)}
        time.sleep(3.5)  # let the load bucket refill (burst 3 at 1/s) for the real load
        fly(c)
        figures["flight"] = window(c, endpoint, args.duration, args.rate)
        c.cmd("land")
        return figures


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=8.0, help="each window, s")
    ap.add_argument("--rate", type=float, default=100.0,
                    help="hostile queries per second, in all")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-hostile-") as tmp:
        root = Path(tmp)
        missions = root / "missions"
        missions.mkdir()
        with (missions / "huge.yaml").open("wb") as fh:
            fh.truncate(HUGE_FILE_BYTES)
        os.mkfifo(missions / "pipe.yaml")
        cfg = root / "missiond.yaml"
        cfg.write_text(f"missions_dir: {missions}\n")
        with daemon_process(root, "--config", str(cfg)) as endpoint:
            figures = run(args, endpoint)
    if args.json:
        print(json.dumps(figures, indent=2))
    met = True
    for name, f in figures.items():
        jitter = f["loop_jitter_ms_p99"] or 0.0
        ok = jitter < JITTER_TARGET_MS and not f["bad_replies"]
        met &= ok
        if not args.json:
            print(f"{name} ({'/'.join(f['states_seen'])}): {sum(f['hostile_replies'].values())} "
                  f"hostile queries, replies {f['hostile_replies']}")
            print(f"  control loop {f['loop_ticks']} ticks: jitter p50 {f['loop_jitter_ms_p50']} "
                  f"ms  p99 {jitter} ms  max {f['loop_jitter_ms_max']} ms  tick p99 "
                  f"{f['loop_tick_ms_p99']} ms  (target p99 < {JITTER_TARGET_MS:g} ms: "
                  f"{'met' if jitter < JITTER_TARGET_MS else 'MISSED'})")
            print(f"  status round trip p99 {f['status_rtt_ms_p99']} ms, hostile reply p99 "
                  f"{f['hostile_rtt_ms_p99']} ms, bad replies: {f['bad_replies'] or 'none'}")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
