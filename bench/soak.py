"""Soak: many simulated missions back to back on one real daemon, faster than real time.

Starts one ``missiond run`` process (simulated vehicle at ``--time-scale`` times real time,
free loopback port, temporary state directory) and drives it only over Zenoh, like the ground
robot: for each mission ``plan``, ``start``, then at random moments ``pause`` / ``resume`` and
``goto`` a random free target in straight view of the reel, until the vehicle has landed.

Measured on the daemon process, from ``/proc/<pid>``: resident memory (VmRSS) and open file
descriptors after every mission. The journal in the state directory is read during and after
every mission; it must always parse and, once landed, agree with ``status`` (phase, contact
stack, plan size) with a sequence number that only grows.

    .venv/bin/python bench/soak.py [--missions 200] [--warmup 20] [--time-scale 20] [--seed 0]
                                   [--json FILE]

Pass criteria (issue 8): RSS growth under 10 % from the end of the warm-up to the end, no
file-descriptor growth, every journal check passed, every mission landed. Exit status 0 when
all hold, 1 otherwise. The simulated world runs ``--time-scale`` times real time inside the
daemon (its control loop stays at 20 Hz of wall time, so scales much above 20 are too coarse
for the executor to fly).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench.bench_daemon import free_port  # noqa: E402
from missiond.daemon.journal import Journal  # noqa: E402
from missiond.mission import data_dir  # noqa: E402
from missiond.wire.client import Client  # noqa: E402
from missiond.wire.contract import events_key  # noqa: E402

MISSION = f"""
name: soak
map: {data_dir() / 'studio-map.yaml'}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
vehicle: {{radius: 0.2}}
start: [0.165, 0.165, 0.66]
goals: [[0.5, 2.6, 1.4], [0.9, 1.0, 1.8]]
acceptance_radius: 0.4
planner: {{kind: contact, samples: 400, seed: 0}}
"""
# free points of the studio in straight view of the reel (clear of the shaft at x, y 1.32-1.65)
GOTO_TARGETS = [(0.5, 2.6, 1.2), (2.6, 0.5, 1.2), (0.8, 0.8, 1.5), (1.0, 2.9, 2.0),
                (2.9, 1.0, 1.6), (0.4, 1.8, 0.9), (1.8, 0.4, 1.0)]
MISSION_DEADLINE_S = 120.0
JOURNAL_LAG_S = 2.0  # the journal may trail status by one write (a few ms)


@dataclass
class MissionRecord:
    index: int
    wall_s: float
    rss_kb: int
    fds: int
    gotos: int
    pauses: int
    journal_ok: bool
    landed: bool
    detail: str = ""


@dataclass
class SoakResult:
    missions: list[MissionRecord] = field(default_factory=list)
    journal_reads: int = 0
    journal_failures: list[str] = field(default_factory=list)
    events: int = 0

    def summary(self, warmup: int) -> dict[str, Any]:
        ms = self.missions
        after = ms[warmup:] if len(ms) > warmup else ms[-1:]
        base = ms[warmup - 1] if len(ms) >= warmup else ms[0]
        rss_end = ms[-1].rss_kb
        growth = (rss_end - base.rss_kb) / base.rss_kb * 100.0
        return {
            "missions": len(ms),
            "landed": sum(m.landed for m in ms),
            "journal_ok": sum(m.journal_ok for m in ms),
            "journal_reads": self.journal_reads,
            "journal_failures": self.journal_failures[:5],
            "events": self.events,
            "gotos": sum(m.gotos for m in ms),
            "pauses": sum(m.pauses for m in ms),
            "mission_wall_s_p50": round(statistics.median(m.wall_s for m in ms), 2),
            "rss_kb_first": ms[0].rss_kb,
            "rss_kb_after_warmup": base.rss_kb,
            "rss_kb_end": rss_end,
            "rss_kb_max_after_warmup": max(m.rss_kb for m in after),
            "rss_growth_pct": round(growth, 2),
            "fds_after_warmup": base.fds,
            "fds_end": ms[-1].fds,
            "fds_max_after_warmup": max(m.fds for m in after),
        }


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def fd_count(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/fd"))


def check_journal(journal: Journal, status: dict[str, Any], last_seq: int) -> tuple[bool, str,
                                                                                    int]:
    prog = journal.read_progress()
    if prog is None:
        return False, "progress.json missing or unreadable", last_seq
    if prog.phase != status["state"]:
        return False, f"journal phase {prog.phase} != status {status['state']}", prog.seq
    contacts = [list(c) for c in prog.contact_points]
    if len(contacts) != len(status["contacts"]) or any(
        abs(a - b) > 1e-6 for ca, cb in zip(contacts, status["contacts"], strict=True)
        for a, b in zip(ca, cb, strict=True)
    ):
        return False, f"journal contacts {contacts} != status {status['contacts']}", prog.seq
    if prog.seq <= last_seq:
        return False, f"journal seq {prog.seq} did not grow past {last_seq}", prog.seq
    if journal.read_mission() is None:
        return False, "mission.json missing or unreadable", prog.seq
    plan = journal.read_plan()
    if status.get("plan") and (plan is None or len(plan.waypoints_m)
                               != status["plan"]["waypoint_count"]):
        return False, "plan.json disagrees with status", prog.seq
    return True, "", prog.seq


def run_soak(args: argparse.Namespace) -> tuple[SoakResult, str]:
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="missiond-soak-"))
    state = work / "state"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path = work / "daemon.log"
    argv = [sys.executable, "-m", "missiond.cli", "run", "--listen", endpoint,
            "--state-dir", str(state), "--time-scale", str(args.time_scale)]
    with log_path.open("wb") as log:  # the daemon keeps its own copy of the descriptor
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, cwd=REPO,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
    result = SoakResult()
    journal = Journal(state)
    try:
        with Client("uav", connect=[endpoint]) as c:
            if not c.wait_for_daemon(30.0):
                raise RuntimeError(f"daemon not up:\n{log_path.read_text()}")
            deadline = time.monotonic() + 30.0
            while not c.cmd("status", timeout_s=2.0).get("ok"):
                if time.monotonic() > deadline:
                    raise RuntimeError("daemon does not answer status")
            counter = {"n": 0}
            c.subscribe(events_key("uav"), lambda _e: counter.__setitem__("n", counter["n"] + 1))
            loaded = c.cmd("load", {"yaml": MISSION})
            if not loaded.get("ok"):
                raise RuntimeError(f"load failed: {loaded}")
            last_seq = -1
            for i in range(args.missions):
                rec, last_seq = fly_one(c, journal, rng, i, last_seq, proc.pid, result)
                result.missions.append(rec)
                if not args.quiet:
                    print(f"mission {i + 1:3d}: {rec.wall_s:5.2f} s  rss {rec.rss_kb / 1024:6.1f}"
                          f" MiB  fds {rec.fds:3d}  goto {rec.gotos} pause {rec.pauses}"
                          f"  {'ok' if rec.landed and rec.journal_ok else 'FAIL ' + rec.detail}",
                          flush=True)
            result.events = counter["n"]
    finally:
        proc.terminate()
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
    return result, str(log_path)


def fly_one(c: Client, journal: Journal, rng: random.Random, index: int, last_seq: int,
            pid: int, result: SoakResult) -> tuple[MissionRecord, int]:
    t0 = time.monotonic()
    gotos = pauses = 0
    detail = ""
    planned = c.cmd("plan", {"wait_s": 30}, timeout_s=40.0)
    if not planned.get("ok") or planned.get("planning"):
        detail = f"plan: {planned.get('error', planned)}"
    started = c.cmd("start") if not detail else {"ok": False}
    if not detail and not started.get("ok"):
        detail = f"start: {started.get('error')}"
    landed = False
    paused_since: float | None = None
    next_action = time.monotonic() + rng.uniform(0.1, 0.8)
    while not detail and time.monotonic() - t0 < MISSION_DEADLINE_S:
        s = c.cmd("status")
        result.journal_reads += 1
        if journal.read_progress() is None:  # atomic writes: never half a file
            result.journal_failures.append(f"mission {index}: unreadable progress mid-flight")
        state = s["state"]
        if state == "landed":
            landed = True
            break
        now = time.monotonic()
        if state == "paused":
            paused_since = paused_since or now
            if now - paused_since > rng.uniform(0.2, 1.0) and s.get("planning") is None:
                c.cmd("resume")
                paused_since = None
        else:
            paused_since = None
        if state == "failsafe":
            c.cmd("land")
        if state == "executing" and now >= next_action:
            if rng.random() < 0.5:
                c.cmd("pause")
                pauses += 1
            elif gotos < 1:
                target = list(rng.choice(GOTO_TARGETS))
                c.cmd("goto", {"target": target, "wait_s": 10}, timeout_s=20.0)
                gotos += 1
            next_action = now + rng.uniform(0.2, 1.0)
        time.sleep(0.05)  # status polling interval (the mission runs meanwhile)
    if not landed and not detail:
        detail = f"not landed within {MISSION_DEADLINE_S:g} s (state {s['state']})"
    # the journal is written off the event loop just after each change: allow it a moment
    lag_deadline = time.monotonic() + JOURNAL_LAG_S
    while True:
        status = c.cmd("status")
        ok, why, seq = check_journal(journal, status, last_seq)
        if ok or time.monotonic() > lag_deadline:
            break
        time.sleep(0.02)  # polling the journal file, bounded by JOURNAL_LAG_S
    if not ok:
        result.journal_failures.append(f"mission {index}: {why}")
    return MissionRecord(index=index, wall_s=time.monotonic() - t0, rss_kb=rss_kb(pid),
                         fds=fd_count(pid), gotos=gotos, pauses=pauses, journal_ok=ok,
                         landed=landed, detail=detail or why), max(seq, last_seq)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--missions", type=int, default=200)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--time-scale", type=float, default=20.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default="", help="also write the figures to this file")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args()
    # SIGTERM: unwind through run_soak's finally, which stops the daemon
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    t0 = time.monotonic()
    result, log_path = run_soak(args)
    summary = result.summary(min(args.warmup, len(result.missions)))
    summary["wall_s"] = round(time.monotonic() - t0, 1)
    summary["time_scale"] = args.time_scale
    summary["daemon_log"] = log_path
    passed = (
        summary["landed"] == summary["missions"] == args.missions
        and summary["journal_ok"] == summary["missions"]
        and not result.journal_failures
        and summary["rss_growth_pct"] < 10.0
        and summary["fds_end"] <= summary["fds_after_warmup"]
    )
    summary["passed"] = passed
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "missions": [
            asdict(m) for m in result.missions]}, indent=1))
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
