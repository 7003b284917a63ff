"""The journal cannot fail silently: the real ``missiond run`` process against a state dir
that cannot be created, cannot be written, is locked by another daemon, fails mid-flight,
or holds bad journal files.

As root a read-only directory made with chmod is still writable, so the failures here are
real filesystem conditions instead: a state dir under a regular file (``ENOTDIR``: cannot be
created), ``RLIMIT_FSIZE`` in the daemon process (every write past a few bytes fails with
``EFBIG``: a full disk as the kernel reports it to the writer), and the state dir replaced
by a regular file mid-flight (every journal write fails with ``ENOTDIR``).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

from missiond.daemon.journal import FORMAT, Journal
from tests.conftest import REPO, DaemonProcess, wait_status
from tests.test_end_to_end import in_state, load_and_plan

START_TIMEOUT_S = 60.0


def _run_to_exit(d: DaemonProcess, state_dir: Path,
                 preexec: Callable[[], None] | None = None) -> subprocess.CompletedProcess[str]:
    argv = [a if a != str(d.state_dir) else str(state_dir) for a in d.argv]
    return subprocess.run(argv, capture_output=True, text=True, env=d.env, cwd=REPO,
                          timeout=START_TIMEOUT_S, preexec_fn=preexec, check=False)


def _refusal(proc: subprocess.CompletedProcess[str]) -> str:
    """The one ``missiond: ...`` line the CLI prints for a refusal."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("missiond: ")]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr, proc.stderr
    return lines[0]


# ---------------------------------------------------------------- row 3: start-up


def test_uncreatable_state_dir_refuses_to_start_with_one_line_exit_2(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    d = daemon(start=False)
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory\n")
    proc = _run_to_exit(d, blocker / "state")
    assert proc.returncode == 2, proc.stderr
    line = _refusal(proc)
    assert "state dir" in line and "cannot create it" in line, line


def test_full_state_dir_refuses_to_start_with_one_line_exit_2(
    daemon: Callable[..., DaemonProcess], tmp_path: Path,
) -> None:
    """RLIMIT_FSIZE of 16 bytes: the lock file's pid fits, the journal's first file does
    not (``EFBIG``), as on a full 16 KiB tmpfs once the mission text is written."""
    d = daemon(start=False)
    state = tmp_path / "state"

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (16, 16))

    proc = _run_to_exit(d, state, small_files)
    assert proc.returncode == 2, proc.stderr
    line = _refusal(proc)
    assert "not writable" in line, line
    assert not (state / Journal.PROGRESS).exists()


# ---------------------------------------------------------------- row 4: one daemon per dir


def test_second_daemon_on_the_same_state_dir_refuses_naming_the_holder(
    daemon: Callable[..., DaemonProcess],
) -> None:
    first = daemon()
    second = daemon(start=False)
    proc = _run_to_exit(second, first.state_dir)
    assert proc.returncode == 2, proc.stderr
    line = _refusal(proc)
    assert first.proc is not None
    assert f"pid {first.proc.pid}" in line, line
    with first.client() as c:  # the first is untouched
        assert c.cmd("status")["ok"]


# ---------------------------------------------------------------- row 3: mid-flight


def test_journal_write_failing_in_flight_holds_and_reports_then_recovers(
    daemon: Callable[..., DaemonProcess],
) -> None:
    d = daemon(extra_args=["--time-scale", "4"])
    moved = d.state_dir.with_name("state.moved")
    with d.client() as c:
        load_and_plan(c)
        assert c.cmd("start")["ok"]
        s = wait_status(c, in_state("executing"), 60, "executing")
        # the state dir becomes a regular file: every journal write now fails (ENOTDIR)
        d.state_dir.rename(moved)
        d.state_dir.write_text("in the way\n")
        s = wait_status(c, in_state("failsafe"), 30, "failsafe on a failed journal write")
        assert "journal_write_failed" in json.dumps(s["failsafe"]), s
        assert s["journal_error"] and "failed" in s["journal_error"], s
        r = c.cmd("resume")
        assert not r["ok"] and "journal_write_failed" in r["error"], r
        # the directory comes back: the retry writes the journal and the fault clears
        d.state_dir.unlink()
        moved.rename(d.state_dir)
        s = wait_status(c, lambda s: s["journal_error"] is None
                        and "journal_write_failed" not in json.dumps(s["failsafe"]), 30,
                        "the journal writing again and the fault cleared (next tick)")
        assert s["state"] == "failsafe", s  # still holding: the operator decides
        r = c.cmd("resume")
        assert r["ok"] and r["state"] == "executing", r
        # the mission flies on and lands at its end (an operator's `land` wherever the UAV
        # happens to be reels in unplanned and may brush the shaft: a separate question)
        wait_status(c, in_state("landed"), 60, "landed")


# ---------------------------------------------------------------- rows 5, 6: bad journal


def _journal_of_a_planned_mission(d: DaemonProcess) -> None:
    """Leave ``d``'s state dir holding a planned mission, then stop the daemon."""
    with d.client() as c:
        load_and_plan(c)
    assert d.terminate() == 0


def _restart_with_edited_plan(daemon: Callable[..., DaemonProcess],
                              edit: Callable[[dict[str, Any]], None]
                              ) -> tuple[DaemonProcess, dict[str, Any]]:
    """A daemon restarted on its journal after ``edit`` changed its ``plan.json``; its
    status after the restart."""
    d = daemon()
    _journal_of_a_planned_mission(d)
    plan_path = d.state_dir / Journal.PLAN
    plan = json.loads(plan_path.read_text())
    edit(plan)
    plan_path.write_text(json.dumps(plan))
    d.start()
    with d.client() as c:
        return d, c.cmd("status")


def test_plan_with_fewer_contact_stacks_than_waypoints_is_quarantined_not_fatal(
    daemon: Callable[..., DaemonProcess],
) -> None:
    def drop_a_stack(plan: dict[str, Any]) -> None:
        plan["contact_stacks"] = plan["contact_stacks"][:-1]

    d, s = _restart_with_edited_plan(daemon, drop_a_stack)
    assert s["state"] == "loaded", s  # the mission stands, the bad plan does not
    assert any("plan.json" in p and "contact stacks" in p for p in s["journal_quarantined"]), s
    assert any(p.name.startswith("plan.json.bad-") for p in d.state_dir.iterdir())


def test_deeply_nested_progress_is_quarantined_and_the_daemon_starts(
    daemon: Callable[..., DaemonProcess],
) -> None:
    d = daemon()
    _journal_of_a_planned_mission(d)
    (d.state_dir / Journal.PROGRESS).write_text("[" * 100_000 + "]" * 100_000)
    d.start()
    with d.client() as c:
        s = c.cmd("status")
        assert s["ok"] and s["state"] == "loaded", s  # a fresh start on the config's mission
        assert any("progress.json" in p and "nested deeper" in p
                   for p in s["journal_quarantined"]), s
    assert any(p.name.startswith("progress.json.bad-") for p in d.state_dir.iterdir())


def _progress(**fields: object) -> str:
    body = {"format": FORMAT, "phase": "paused", "waypoint_index": 0, "waypoint_count": 0,
            "contact_points": [[0.05, 0.05, 0.05]], "position_m": None, "has_mission": True,
            "has_plan": False, "seq": 5, "extra": {}}
    return json.dumps({**body, **fields})


def test_nan_position_is_quarantined_not_restored(daemon: Callable[..., DaemonProcess]) -> None:
    d = daemon()
    _journal_of_a_planned_mission(d)
    (d.state_dir / Journal.PROGRESS).write_text(
        _progress(position_m=[float("nan"), 1.0, 1.0]))
    d.start()
    with d.client() as c:
        s = c.cmd("status")
        assert s["state"] == "loaded", s
        assert any("non-finite" in p for p in s["journal_quarantined"]), s


def test_restored_airborne_never_resumes_with_the_vehicle_on_the_ground(
    daemon: Callable[..., DaemonProcess],
) -> None:
    """A journal that says paused in the air, no position: the simulated vehicle comes up
    on the ground; resume and goto refuse until it reports airborne; land ends it."""
    d = daemon()
    _journal_of_a_planned_mission(d)
    (d.state_dir / Journal.PROGRESS).write_text(_progress())
    d.start()
    with d.client() as c:
        s = c.cmd("status")
        assert s["state"] == "paused" and "restored from journal" in s["reason"], s
        r = c.cmd("resume")
        assert not r["ok"] and "vehicle reports" in r["error"], r
        assert "\n" not in r["error"]
        assert c.cmd("status")["state"] == "paused"
        r = c.cmd("goto", {"target": [1.0, 2.0, 1.2]})
        assert not r["ok"], r
        assert c.cmd("status")["state"] == "paused"


def test_journal_field_out_of_range_is_quarantined_on_read(tmp_path: Path) -> None:
    j = Journal(tmp_path)
    (tmp_path / Journal.PROGRESS).write_text(_progress(waypoint_index=9, waypoint_count=3))
    assert j.read_progress() is None
    assert j.problems and "waypoint_index 9" in j.problems[0]
    assert not (tmp_path / Journal.PROGRESS).exists()
    assert len(os.listdir(tmp_path)) == 1


def test_journaled_plan_through_an_obstacle_is_quarantined_not_flown(
    daemon: Callable[..., DaemonProcess],
) -> None:
    def into_the_shaft(plan: dict[str, Any]) -> None:
        plan["waypoints_m"][1] = [1.48, 1.48, 1.0]  # inside the studio map's shaft (box 0)

    _, s = _restart_with_edited_plan(daemon, into_the_shaft)
    assert s["state"] == "loaded", s
    assert any("plan.json" in p and "waypoint 1" in p for p in s["journal_quarantined"]), s
