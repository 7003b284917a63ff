"""The ground-robot demo (``missiond demo robot``): the daemon, the simulated vehicle peer and
a scripted robot, each as it would run for real, over Zenoh on loopback.

* ``missiond simulate fotokite`` (a subprocess) is the world: a 7.26 x 5.28 m yard with a
  pillar and a partition wall, and the ground robot's reel, which stands until
  ``DRIVE_AT_S`` simulated seconds after the take-off and then drives 3 m west; its robot puts
  the reel on ``missiond/<id>/reel`` from a Zenoh peer of its own.
* ``missiond run`` (a subprocess) flies through the Fotokite driver. Its mission's map has the
  pillar only: the wall is what the robot's sensors find.
* This process is the robot's mission script, a Zenoh client: plan (contact planning: the
  first goal hides behind the pillar from the reel, the tether wraps its edge and relaxes),
  start, send the map with the wall while the UAV heads for the first goal (the rest of the
  plan crosses it: the daemon replans), look at a point behind the pillar (``view``), then at
  the robot (``view robot``) while it drives, land. Telemetry, events and the daemon's
  replies are recorded throughout.

Every child runs in a process group of its own, and every group is ended (SIGTERM, then
SIGKILL) on the way out, whatever the way out: done, failed, Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

from planners.errors import MissiondError

Point = tuple[float, float, float]
Box = tuple[Point, Point]

VEHICLE_ID = "uav"
RESOLUTION = (0.33, 0.33, 0.297)
BOUNDS: Box = ((0.0, 0.0, 0.0), (7.26, 5.28, 2.97))
PILLAR: Box = ((3.3, 1.98, 0.0), (3.96, 2.97, 2.97))
# the partition the robot finds: north of the pillar's west, floor to 2.08 m
WALL: Box = ((1.32, 4.29, 0.0), (1.65, 5.28, 2.079))
REEL: Point = (3.1, 0.5, 0.05)
REEL_END: Point = (0.1, 0.5, 0.05)   # 3 m west
# simulated seconds after the take-off: the script asks for the view of the robot ~71 s
# (~40 s with --short) into the flight; planning slower than that (a first run compiles the
# kernels) finds the robot driving when the view begins
DRIVE_AT_S = 80.0
DRIVE_AT_SHORT_S = 55.0
DRIVE_S = 15.0                       # 0.2 m/s
START: Point = (2.4, 3.3, 1.2)
# the first hidden from the reel by the pillar (the tether wraps its edge, then relaxes); the
# wall the robot finds lies between the second and the third
GOALS: tuple[Point, ...] = ((3.6, 4.2, 1.5), (2.4, 4.8, 1.8), (0.5, 4.8, 1.5))
BEHIND_PILLAR: Point = (4.6, 1.2, 0.8)   # hidden by the pillar from the second goal
STANDOFF_M = 1.5
PLAN_WAIT_S = 60.0


# ------------------------------------------------------------------ the files it flies


def box_map(name: str, boxes: Sequence[Box]) -> dict[str, Any]:
    return {"name": name, "resolution": list(RESOLUTION),
            "bounds": {"min": list(BOUNDS[0]), "max": list(BOUNDS[1])},
            "obstacles": [{"box": {"min": list(lo), "max": list(hi)}} for lo, hi in boxes]}


def mission_text(map_file: str, *, drive_at_s: float | None) -> str:
    text = f"""name: ground-robot
map: {map_file}
tether: {{origin: {list(REEL)}, max_length: 9.0}}
vehicle: {{radius: 0.2}}
start: {list(START)}
goals: {json.dumps([list(g) for g in GOALS])}
acceptance_radius: 0.3
planner: {{kind: contact, samples: 400, seed: 0}}
"""
    if drive_at_s is not None:
        text += (f"reel_path: [{{t: {drive_at_s}, position: {list(REEL)}}}, "
                 f"{{t: {drive_at_s + DRIVE_S}, position: {list(REEL_END)}}}]\n")
    return text


def write_files(d: Path, *, short: bool = False) -> dict[str, Path]:
    """The daemon's mission (pillar only), the world's (pillar, wall, reel path), its config."""
    (d / "missions").mkdir(parents=True, exist_ok=True)
    (d / "missions" / "yard.yaml").write_text(json.dumps(box_map("yard", [PILLAR])))
    (d / "missions" / "mission.yaml").write_text(mission_text("yard.yaml", drive_at_s=None))
    (d / "world").mkdir(exist_ok=True)
    (d / "world" / "yard-as-built.yaml").write_text(
        json.dumps(box_map("yard-as-built", [PILLAR, WALL])))
    (d / "world" / "world.yaml").write_text(
        mission_text("yard-as-built.yaml",
                     drive_at_s=DRIVE_AT_SHORT_S if short else DRIVE_AT_S))
    (d / "missiond.yaml").write_text(json.dumps({
        "mission": str(d / "missions" / "mission.yaml"),
        "missions_dir": str(d / "missions"),
        # the script lands when it is done; the last goal and a stop hold
        "failsafe": {"on_complete": "hold", "on_sigterm": "hold"},
    }))
    return {"daemon_config": d / "missiond.yaml", "world": d / "world" / "world.yaml"}


# ------------------------------------------------------------------ processes


def missiond_argv() -> list[str]:
    """This interpreter running the CLI (the installed console script need not be on PATH)."""
    return [sys.executable, "-m", "missiond.cli"]


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _end_with_parent() -> None:
    """In the child before exec (Linux): SIGTERM when the demo dies, even by SIGKILL, which
    leaves it no chance to clean up."""
    import ctypes

    pr_set_pdeathsig = 1
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0)


class Children:
    """Child processes, each the leader of its own process group and sent SIGTERM by the
    kernel if the demo dies; ``close`` ends every group (SIGTERM, a grace period, then
    SIGKILL)."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self, argv: list[str], log_path: Path, *, stdout_pipe: bool = False
              ) -> subprocess.Popen[bytes]:
        log = log_path.open("wb")
        try:
            p = subprocess.Popen(argv, stdout=subprocess.PIPE if stdout_pipe else log,
                                 stderr=log, stdin=subprocess.DEVNULL, start_new_session=True,
                                 preexec_fn=_end_with_parent)
        finally:
            log.close()
        self.procs.append(p)
        return p

    def close(self, grace_s: float = 10.0) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for p in reversed(self.procs):
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
            # the group too: a grandchild must not outlive the demo
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(p.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(5.0)
            if p.stdout is not None:
                p.stdout.close()


def read_url(p: subprocess.Popen[bytes], timeout_s: float) -> str:
    """The first stdout line of ``missiond simulate``: the URL the driver connects to."""
    import select

    assert p.stdout is not None
    ready, _, _ = select.select([p.stdout], [], [], timeout_s)
    line = p.stdout.readline().decode().strip() if ready else ""
    if not line:
        raise MissiondError(f"missiond simulate printed no URL within {timeout_s:g} s "
                            f"(exit status {p.poll()})")
    return line


# ------------------------------------------------------------------ the robot's script


class Recorder:
    """Telemetry samples and events, in arrival order (Zenoh threads add, the script reads)."""

    def __init__(self) -> None:
        self.telemetry: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.replies: list[dict[str, Any]] = []  # the script's commands, answered
        self.step = "start"
        self._lock = threading.Lock()

    def add_telemetry(self, s: dict[str, Any]) -> None:
        keep = {k: s.get(k) for k in ("t", "state", "position", "tether_origin", "contacts",
                                      "view", "waypoint_index")}
        keep["step"] = self.step
        with self._lock:
            self.telemetry.append(keep)

    def add_event(self, e: dict[str, Any]) -> None:
        with self._lock:
            self.events.append(e)

    def events_where(self, pred: Callable[[dict[str, Any]], bool]) -> list[dict[str, Any]]:
        with self._lock:
            return [e for e in self.events if pred(e)]


TRUTH_LOG: list[Path] = []  # the world's truth log, once the demo names it


def world_collision() -> str | None:
    """The last whole row of the world's truth log, if it records a collision: a vehicle
    protocol does not report one, so the script would wait on a vehicle that cannot move."""
    if not TRUTH_LOG:
        return None
    try:
        with TRUTH_LOG[0].open("rb") as fh:
            fh.seek(0, os.SEEK_END)
            fh.seek(max(0, fh.tell() - 400))
            lines = fh.read().decode(errors="replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:-1] if len(lines) > 2 else []):
        cells = line.split(",")
        if len(cells) == 9:
            return line if cells[5] != "0" else None
    return None


def wait_for(c: Any, pred: Callable[[dict[str, Any]], bool], timeout_s: float,
             what: str) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    last: dict[str, Any] = {}
    while time.monotonic() < deadline:
        check_interrupted()
        hit = world_collision()
        if hit is not None:
            raise MissiondError(f"demo: waiting for {what}: the simulated world recorded a "
                                f"collision (truth log: {hit})")
        try:
            last = c.cmd("status", timeout_s=5.0)
        except TimeoutError:
            continue
        if last.get("ok") and pred(last):
            return last
        if last.get("state") == "failed":
            break
        time.sleep(0.1)  # status polling interval
    brief = {k: last.get(k) for k in ("state", "reason", "waypoint_index", "position",
                                      "tether_origin", "view", "failsafe")}
    raise MissiondError(f"demo: waiting for {what}: gave up; last status {json.dumps(brief)}")


def command(c: Any, rec: Recorder, what: str, verb: str, args: dict[str, Any] | None = None,
            *, timeout_s: float = 10.0) -> dict[str, Any]:
    """Send ``verb``, record the reply; a refusal ends the demo with the daemon's reason."""
    check_interrupted()
    try:
        reply: dict[str, Any] = c.cmd(verb, args, timeout_s=timeout_s)
    finally:
        check_interrupted()
    rec.replies.append({"verb": verb, "reply": reply})
    if not reply.get("ok"):
        raise MissiondError(f"demo: {what}: {reply.get('error')}")
    return reply


def say(text: str) -> None:
    print(f"  {text}", file=sys.stderr, flush=True)


def rounded(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ")"


def hovering(s: dict[str, Any]) -> bool:
    return s["state"] == "paused" and "last waypoint reached" in s["reason"] \
        and s["planning"] is None


def robot_script(c: Any, rec: Recorder, *, short: bool) -> None:
    """The ground robot's mission (module docstring)."""
    rec.step = "mission"
    r = command(c, rec, "plan", "plan", {"wait_s": PLAN_WAIT_S}, timeout_s=PLAN_WAIT_S + 10)
    say(f"planned: {r['reason'].rstrip('; ')}")
    command(c, rec, "start", "start")
    wait_for(c, lambda s: s["state"] == "executing", 60.0, "the take-off")
    say("taken off")
    # on its way to the first goal, past the pillar: the rest of the plan crosses the wall
    wait_for(c, lambda s: s["position"] is not None and s["position"][1] > 3.0, 60.0,
             "the way to the first goal")
    r = command(c, rec, "map", "map", {"yaml": json.dumps(box_map("yard+wall", [PILLAR, WALL])),
                                       "wait_s": 30}, timeout_s=40)
    say(f"map with the wall sent: verdict {r['verdict']} ({r['detail'][:160]})")
    wait_for(c, hovering, 120.0, "the last goal")
    say("at the last goal, holding")
    if not short:
        rec.step = "view point"
        r = command(c, rec, "view point", "view", {
            "target": list(BEHIND_PILLAR), "standoff_m": STANDOFF_M, "wait_s": 30}, timeout_s=40)
        say(f"view {BEHIND_PILLAR} (behind the pillar): viewpoint {rounded(r['viewpoint'])}")
        wait_for(c, lambda s: hovering(s) and s["view"] is not None
                 and s["view"]["line_of_sight"], 90.0, "the viewpoint")
        say("at the viewpoint, the target in sight")
    rec.step = "view robot"
    r = command(c, rec, "view robot", "view",
                {"target": "robot", "standoff_m": STANDOFF_M, "wait_s": 30}, timeout_s=40)
    say(f"view robot: viewpoint {rounded(r['viewpoint'])}; the robot drives 3 m west")
    wait_for(c, lambda s: math.dist(s["tether_origin"], REEL_END) < 0.02, 150.0,
             "the robot's drive")
    time.sleep(2.0)  # the view settles on the robot where it stopped
    rec.step = "landing"
    command(c, rec, "land", "land")
    say("robot stopped; landing")
    wait_for(c, lambda s: s["state"] == "landed", 90.0, "the landing")
    rec.step = "landed"


# ------------------------------------------------------------------ summary


def truth_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open() as fh:
        # a world stopped mid-write leaves its last line short: only whole rows count
        return [r for r in csv.DictReader(fh) if None not in r.values() and None not in r]


def summarize(rec: dict[str, Any]) -> dict[str, Any]:
    """The figures the demo prints, from what it recorded (``record``)."""
    causes: dict[str, int] = {}
    for e in rec["events"]:
        if e.get("kind") == "replanned":
            causes[e["cause"]] = causes.get(e["cause"], 0) + 1
    views = [e for e in rec["events"] if e.get("kind") == "view"
             and e.get("action") in ("chosen", "rechosen")]
    watching = [s for s in rec["telemetry"] if s.get("view") is not None
                and s["view"].get("line_of_sight") is not None]
    of_robot = [s for s in watching if s["view"].get("of") == "robot"]
    reel = [p for p in (s.get("tether_origin") for s in rec["telemetry"]) if p]
    return {
        "replans": causes,
        "viewpoints": len(views),
        "line_of_sight": round(sum(bool(s["view"]["line_of_sight"]) for s in watching)
                               / len(watching), 3) if watching else None,
        "line_of_sight_robot": round(sum(bool(s["view"]["line_of_sight"]) for s in of_robot)
                                     / len(of_robot), 3) if of_robot else None,
        "reel_moved_m": round(math.dist(reel[0], reel[-1]), 2) if reel else 0.0,
        "max_contacts": max((len(s.get("contacts") or [1]) - 1 for s in rec["telemetry"]),
                            default=0),
        "reel_motion_unsafe": sum(e.get("kind") == "reel_motion_unsafe"
                                  for e in rec["events"]),
        "truth_samples": rec.get("truth_samples", 0),
        "collisions": rec.get("collisions", 0),
        "landed": rec.get("landed", False),
    }


def record(rec: Recorder, truth: list[dict[str, str]], landed: bool) -> dict[str, Any]:
    """Everything the plot needs, JSON-ready (``missiond.ui.robot_plot.ground_robot_figure``)."""
    return {
        "bounds": [list(BOUNDS[0]), list(BOUNDS[1])],
        "obstacles": [[list(lo), list(hi)] for lo, hi in (PILLAR,)],
        "added": [[list(lo), list(hi)] for lo, hi in (WALL,)],
        "telemetry": rec.telemetry, "events": rec.events, "replies": rec.replies,
        # the world's true path, every 10th step; the judgement from every step
        "truth": [{k: float(r[k]) for k in ("t_s", "true_x", "true_y", "true_z", "reel_x",
                                            "reel_y", "reel_z")} for r in truth[::10]],
        "truth_samples": len(truth),
        "collisions": sum(r["collision"] != "0" for r in truth),
        "landed": landed,
    }


# ------------------------------------------------------------------ the demo


# set by Ctrl-C or SIGTERM: a KeyboardInterrupt raised while Zenoh waits for a reply can be
# lost there (the reply iterator just ends, which reads as a timeout), so the waits look too
INTERRUPTED = threading.Event()


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """Ctrl-C and SIGTERM end the demo (its children are cleaned up), even when the
    interrupt lands inside a Zenoh wait (``INTERRUPTED``)."""
    INTERRUPTED.clear()

    def raise_interrupt(signum: int, frame: FrameType | None) -> None:
        INTERRUPTED.set()
        raise KeyboardInterrupt

    old_term = signal.signal(signal.SIGTERM, raise_interrupt)
    old_int = signal.signal(signal.SIGINT, raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)


def check_interrupted() -> None:
    if INTERRUPTED.is_set():
        raise KeyboardInterrupt


def run_robot_demo(out: str, *, time_scale: float = 3.0, short: bool = False,
                   as_json: bool = False) -> int:
    from missiond.wire.client import Client
    from missiond.wire.contract import events_key, telemetry_key

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    # the files it flies and the daemon's state: a fresh journal every run
    work = out_dir / "run"
    shutil.rmtree(work, ignore_errors=True)
    files = write_files(work, short=short)
    truth_path = out_dir / "truth.csv"
    truth_path.unlink(missing_ok=True)
    TRUTH_LOG[:] = [truth_path]
    endpoint = free_endpoint()
    children = Children()
    rec = Recorder()
    landed = False
    failure: str | None = None
    t0 = time.monotonic()
    with terminate_as_interrupt():
        try:
            say(f"world: missiond simulate fotokite (time scale {time_scale:g}), the robot "
                f"on {endpoint}")
            peer = children.start(
                [*missiond_argv(), "simulate", "fotokite", "--listen", "tcp://127.0.0.1:0",
                 "--mission", str(files["world"]), "--time-scale", str(time_scale),
                 "--reel-connect", endpoint, "--id", VEHICLE_ID,
                 "--truth-log", str(truth_path)],
                out_dir / "simulate.log", stdout_pipe=True)
            url = read_url(peer, 60.0)
            say(f"daemon: missiond run --backend fotokite --vehicle-url {url} "
                f"--time-scale {time_scale:g}")
            children.start(  # the station's pace: the reel's feed-forward is scaled by it
                [*missiond_argv(), "run", "--config", str(files["daemon_config"]),
                 "--id", VEHICLE_ID, "--listen", endpoint, "--state-dir",
                 str(work / "state"), "--backend", "fotokite", "--vehicle-url", url,
                 "--time-scale", str(time_scale)],
                out_dir / "daemon.log")
            with Client(VEHICLE_ID, connect=[endpoint], retry_connect=True) as c:
                if not c.wait_for_daemon(60.0):
                    raise MissiondError("demo: the daemon did not come up within 60 s "
                                        f"(see {out_dir / 'daemon.log'})")
                c.subscribe(telemetry_key(VEHICLE_ID), rec.add_telemetry)
                c.subscribe(events_key(VEHICLE_ID), rec.add_event)
                robot_script(c, rec, short=short)
                landed = True
        except (MissiondError, TimeoutError) as exc:  # TimeoutError: a command unanswered
            failure = str(exc)
        finally:
            # a second Ctrl-C must not cut the cleanup short
            old_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
            old_term = signal.signal(signal.SIGTERM, signal.SIG_IGN)
            try:
                children.close()
            finally:
                signal.signal(signal.SIGINT, old_int)
                signal.signal(signal.SIGTERM, old_term)
    wall_s = time.monotonic() - t0
    data = record(rec, truth_rows(truth_path), landed)
    (out_dir / "flight.json").write_text(json.dumps(data))
    summary = summarize(data)
    summary["wall_s"] = round(wall_s, 1)
    png = out_dir / "ground-robot.png"
    if rec.telemetry:
        from missiond.ui import plots, robot_plot

        plots.save(robot_plot.ground_robot_figure(data), png)
        summary["plot"] = str(png)
    if failure:
        summary["failure"] = failure
    if as_json:
        print(json.dumps(summary))
    else:
        print_summary(summary)
    ok = failure is None and landed and summary["collisions"] == 0 \
        and summary["truth_samples"] > 0
    return 0 if ok else 1


def print_summary(s: dict[str, Any]) -> None:
    replans = ", ".join(f"{k} {v}" for k, v in sorted(s["replans"].items())) or "none"
    lines = [
        f"replans by cause: {replans}",
        f"viewpoints chosen: {s['viewpoints']}",
        f"line of sight while viewing: {fraction(s['line_of_sight'])} "
        f"(of the robot: {fraction(s['line_of_sight_robot'])})",
        f"reel moved: {s['reel_moved_m']} m; most contacts: {s['max_contacts']}; "
        f"reel_motion_unsafe: {s['reel_motion_unsafe']}",
        f"collisions (simulated world's truth, {s['truth_samples']} samples): "
        f"{s['collisions']}",
        f"landed: {'yes' if s['landed'] else 'no'}; wall time {s['wall_s']} s",
    ]
    if "plot" in s:
        lines.append(f"plot: {s['plot']}")
    if "failure" in s:
        lines.append(f"FAILED: {s['failure']}")
    print("\n".join(lines))


def fraction(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.0f} %"
