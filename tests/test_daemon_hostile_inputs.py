"""Issue 14's rows that the daemon itself had to wire, each reproduced through the real
``missiond run`` process (or the config reader it starts with) and now refused in one line.

Row 1: alias-bomb loads are rate limited before they are parsed. Row 2: a daemon started from
``/`` never reads outside its load directory. Row 11: a found plan is checked against the map
before it is installed. Row 12: the default, unauthenticated config says so at start-up.
Row 17: goto targets next to a wall or on the reel are refused. The config file itself: read
bounded (a FIFO, a huge file), its messages short, ``config_file: missiond:NAME`` resolved.
"""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from missiond import limits
from missiond.config import ConfigError, DaemonConfig, load_config, parse_config
from missiond.daemon.events import PlanPurpose
from missiond.daemon.planning import Planner, flyable_problem
from missiond.daemon.ratelimit import DEFAULT_LIMITS
from missiond.mission import data_dir, default_mission_path, load_mission
from missiond.zenoh_configs import bundled_zenoh_configs
from planners.plan import Plan, PlanResult, PlanStatus
from tests.conftest import DaemonProcess, load_paced, missiond_argv

MAP = data_dir() / "studio-map.yaml"
MISSION = f"""\
name: bomb
map: {MAP}
tether: {{origin: [0.05, 0.05, 0.05], max_length: 8.0}}
vehicle: {{radius: 0.2}}
goals: [[2.4, 2.3, 1.2]]
planner: {{kind: raycast, samples: 300, seed: 0}}
"""


def alias_bomb_mission(levels: int = 9, width: int = 10) -> str:
    """The issue's < 1 KB mission whose ``start:`` expands to ``width ** levels`` nodes."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * width)}]")
    lines.append(f"start: *a{levels - 1}")
    return MISSION + "\n".join(lines) + "\n"


def one_line_error(r: dict[str, object]) -> str:
    assert r["ok"] is False, r
    message = str(r["error"])
    assert message and "\n" not in message and "Traceback" not in message, r
    return message


# ------------------------------------------------------------------ row 1


def test_row1_alias_bomb_loads_are_rate_limited_before_they_are_parsed(
    daemon: Callable[..., DaemonProcess],
) -> None:
    """Six level-9 alias bombs froze the loop 66 s at 6 GB and none was rate limited: now the
    bucket's burst are parsed (and refused at the node budget, in bounded work), the rest are
    refused before the parse, and status keeps answering with a steady loop."""
    d = daemon()
    text = alias_bomb_mission()
    assert len(text) < 1000
    burst = int(DEFAULT_LIMITS["load"].burst)
    n = burst + 5
    with d.client() as c:
        tick0 = int(c.cmd("status")["loop"]["ticks"])
        payload = json.dumps({"yaml": text})
        handlers = [c.session.get(f"missiond/{d.vehicle_id}/cmd/load", payload=payload,
                                  timeout=10.0) for _ in range(n)]
        t0 = time.monotonic()
        assert c.cmd("status", timeout_s=5.0)["ok"]
        bodies = [json.loads(r.ok.payload.to_bytes()) for h in handlers for r in h
                  if r.ok is not None]
        took = time.monotonic() - t0
        assert len(bodies) == n, bodies
        errors = [one_line_error(b) for b in bodies]
        parsed = [e for e in errors if "nodes after alias expansion" in e]
        limited = [e for e in errors if e.startswith("load: rate limited")]
        assert len(parsed) <= burst and len(limited) >= n - burst, errors
        assert len(parsed) + len(limited) == n, errors
        assert all(f"more than {limits.MAX_YAML_NODES} nodes" in e for e in parsed), parsed
        assert took < 5.0, took  # the 5 s watchdog
        time.sleep(1.0)  # ticks after the loads, for the loop's statistics over the window
        loop = c.cmd("status", {"loop_since_tick": tick0})["loop"]
        assert loop["samples"] >= 10, loop
        assert loop["jitter_ms_max"] < 500, loop  # no freeze (the p99 bound: bench_hostile)
        assert d.alive()


# ------------------------------------------------------------------ row 2


def test_row2_a_daemon_started_from_root_never_loads_outside_its_state_dir(
    daemon: Callable[..., DaemonProcess],
) -> None:
    """From ``/`` (systemd's default working directory) with the shipped config, ``load`` read
    /etc/passwd and /dev/zero: now the load directory is the state dir's ``missions/``."""
    d = daemon(start=False)
    d.cwd = Path("/")
    d.start()
    assert DaemonConfig(state_dir=str(d.state_dir)).load_dir() != Path("/")
    with d.client() as c:
        for path in ("/etc/passwd", "etc/passwd", "/dev/zero", "../../etc/passwd"):
            message = one_line_error(load_paced(c, {"path": path}))
            assert ("outside the allowed directories" in message
                    or "no such mission file" in message), (path, message)
            assert "root:" not in message
        message = one_line_error(load_paced(c, {"path": "etc/passwd"}))
        assert str(d.state_dir / "missions") in message, message
        # the bundled missions still load
        r = load_paced(c, {"path": str(data_dir() / "studio-relaxation.yaml")})
        assert r["ok"], r


def test_row2_missions_dir_root_is_refused_in_one_line(tmp_path: Path) -> None:
    cfg = tmp_path / "missiond.yaml"
    cfg.write_text("missions_dir: /\n")
    r = subprocess.run([*missiond_argv(), "run", "--config", str(cfg), "--state-dir",
                        str(tmp_path / "state")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "missions_dir: the root directory" in lines[0], r.stderr


# ------------------------------------------------------------------ row 11


def shaft_plan() -> Plan:
    """A plan edited into the studio's shaft (the issue's hand-edited lab plan)."""
    reel = (0.05, 0.05, 0.05)
    w = np.asarray([[1.0, 2.0, 1.2], [1.5, 1.5, 1.2], [2.4, 2.3, 1.2]])
    return Plan(waypoints_m=w, contact_stacks=((reel,),) * 3, goal_indices=(2,))


def test_row11_a_found_plan_through_the_shaft_is_refused_before_it_is_installed() -> None:
    """The daemon's planner job checks what the planner found against the map (a planner
    bug's plan, like a file's, went through the wall): the reply is ``plan: refused: ...``."""
    mission = load_mission(str(default_mission_path()))
    planner = Planner(seed=0)

    async def run() -> str | None:
        from missiond.daemon.flight import Flight
        from missiond.daemon.flown import FlownPath

        flight = Flight()
        flight.mission = mission
        job, _ = planner.job_for(PlanPurpose.MISSION, None, flight, FlownPath())
        found = PlanResult(PlanStatus.EXACT, "", plan=shaft_plan())
        assert await planner.run(job, lambda: found, lambda plan: None)
        return job.refusal  # the reply: f"plan: {job.refusal}" (Planner.reply)

    try:
        why = asyncio.run(run())
    finally:
        planner.close()
    assert why is not None and why.startswith("refused: waypoint 1 (1.50, 1.50, 1.20)"), why


def test_row11_the_journal_check_refuses_a_shaft_plan_and_passes_a_planner_plan() -> None:
    from missiond.mission import plan_mission

    mission = load_mission(str(default_mission_path()))
    free = Planner(seed=0).inflated_map(mission)
    why = flyable_problem(shaft_plan(), mission, PlanPurpose.MISSION, free)
    assert why is not None and why.startswith("waypoint 1"), why
    found = plan_mission(mission, seed=0)
    assert found.plan is not None
    assert flyable_problem(found.plan, mission, PlanPurpose.MISSION, free) is None
    short = Plan(waypoints_m=found.plan.waypoints_m, contact_stacks=found.plan.contact_stacks[:1],
                 goal_indices=found.plan.goal_indices)
    assert "contact stacks" in str(flyable_problem(short, mission, PlanPurpose.MISSION, free))


# ------------------------------------------------------------------ rows 12 and 17


def test_row12_and_row17_default_config_warns_and_goto_keeps_off_walls_and_reel(
    daemon: Callable[..., DaemonProcess],
) -> None:
    """Row 12: no start-up warning that anyone could command the vehicle or trip the ground-
    robot failsafe; row 17: goto 1 cm from a wall, or onto the reel, was accepted."""
    d = daemon()
    warnings = [ln for ln in d.log().splitlines() if "are unauthenticated" in ln]
    assert len(warnings) == 1, d.log()
    assert "groundrobot/uav/alive" in warnings[0] and "mutual TLS" in warnings[0]
    mission = load_mission(str(default_mission_path()))
    reel = list(mission.tether_origin_m)
    with d.client() as c:
        for target, words in (
            ([0.01, 1.0, 1.0], "0.01 m from the map's bounds"),
            ([reel[0], reel[1], reel[2] + 0.1], "from the map's bounds"),
            ([1.31, 1.5, 1.0], "within the vehicle radius"),
            ([1.5, 1.5, 1.0], "in an obstacle"),
        ):
            message = one_line_error(c.cmd("goto", {"target": target}))
            assert message.startswith("goto: target") and words in message, (target, message)


# ------------------------------------------------------------------ the config file


def test_a_config_fifo_or_a_huge_config_is_refused_in_one_line(tmp_path: Path) -> None:
    """Rows 10/13/14 for the daemon's own config: opened once, a regular file, bounded."""
    fifo = tmp_path / "missiond.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigError, match="is a FIFO, expected a regular config file"):
        load_config(str(fifo))
    huge = tmp_path / "huge.yaml"
    with huge.open("wb") as fh:
        fh.truncate(limits.MAX_TEXT_FILE_BYTES + 1)
    with pytest.raises(ConfigError, match="above the limit"):
        load_config(str(huge))
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(str(tmp_path / "none.yaml"))


@pytest.mark.parametrize(("text", "words"), [
    ("id: '" + "x" * 1_000_000 + "'\n", "is not a key chunk"),
    ('id: "a\\nb"\n', "is not a key chunk"),
    ("vehicle: {backend: '" + "b" * 100_000 + "'}\n", "unknown backend"),
    ("zenoh: {listen: [" + ", ".join(["1"] * 10_000) + "]}\n", "expected Zenoh endpoints"),
])
def test_config_messages_show_values_short_and_on_one_line(text: str, words: str) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config(text, "m.yaml")
    message = str(exc.value)
    assert words in message and "\n" not in message and len(message) < 400, message[:500]


def test_config_file_names_a_shipped_zenoh_config() -> None:
    cfg = parse_config("zenoh: {config_file: 'missiond:daemon-mtls.json5'}\n", "m.yaml")
    assert cfg.zenoh.config_file == str(bundled_zenoh_configs()["daemon-mtls.json5"])
    assert Path(cfg.zenoh.config_file).is_file()
    with pytest.raises(ConfigError, match=r"m.yaml:1: zenoh.config_file: no shipped Zenoh"):
        parse_config("zenoh: {config_file: 'missiond:nope.json5'}\n", "m.yaml")
    assert parse_config("zenoh: {config_file: my.json5}\n", "m.yaml").zenoh.config_file == (
        "my.json5")


# ------------------------------------------------------------------ row 16


def test_row16_a_command_nested_100000_deep_is_one_line_not_a_recursion_error(
    daemon: Callable[..., DaemonProcess],
) -> None:
    """The daemon answered ``internal error: RecursionError`` with a traceback in its log."""
    d = daemon()
    deep = '{"target": ' + "[" * 100_000 + "]" * 100_000 + "}"
    with d.client() as c:
        replies = list(c.session.get(f"missiond/{d.vehicle_id}/cmd/goto", payload=deep,
                                     timeout=10.0))
        body = json.loads(replies[0].ok.payload.to_bytes())
        message = one_line_error(body)
        assert message.startswith("goto: payload: nested too deep"), message
        assert c.cmd("status")["ok"]
    assert "RecursionError" not in d.log()
