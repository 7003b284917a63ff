"""The journal: atomic replacement, round trips, torn or foreign files ignored."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from missiond.daemon.journal import (
    FORMAT,
    Journal,
    MissionRecord,
    PlanRecord,
    Progress,
    atomic_write,
)

STACK = ((0.05, 0.05, 0.05), (1.3, 1.67, 1.2))


def test_progress_round_trips_with_its_contact_stack(tmp_path: Path) -> None:
    j = Journal(tmp_path / "state")
    p = Progress(phase="executing", waypoint_index=7, waypoint_count=40, contact_points=STACK,
                 position_m=(1.0, 2.0, 1.5), has_mission=True, has_plan=True, seq=3)
    j.write_progress(p)
    assert Journal(tmp_path / "state").read_progress() == p


def test_mission_and_plan_round_trip_and_can_be_cleared(tmp_path: Path) -> None:
    j = Journal(tmp_path)
    m = MissionRecord(name="studio", source="/x/studio.yaml", text="name: studio\n", base_dir="/x")
    plan = PlanRecord(purpose="mission", waypoints_m=((0.0, 0.0, 1.0), (1.0, 0.0, 1.0)),
                      contact_stacks=(STACK[:1], STACK), goal_indices=(1,))
    j.write_mission(m)
    j.write_plan(plan)
    assert j.read_mission() == m and j.read_plan() == plan
    j.write_plan(None)
    assert j.read_plan() is None


def test_atomic_write_leaves_no_temporary_files_and_replaces_whole(tmp_path: Path) -> None:
    target = tmp_path / "f.json"
    atomic_write(target, b"old")
    atomic_write(target, b"new contents")
    assert target.read_bytes() == b"new contents"
    assert os.listdir(tmp_path) == ["f.json"]


def test_failed_write_keeps_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "f.json"
    atomic_write(target, b"old")

    def boom(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", boom)
    with pytest.raises(OSError):
        atomic_write(target, b"new")
    assert target.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["f.json"]


@pytest.mark.parametrize(
    "content",
    [b"", b"{\"format\": \"missiond-journal/1\", \"phase\": ", b"[1, 2]",
     json.dumps({"format": "other/9", "phase": "idle"}).encode(),
     json.dumps({"format": FORMAT, "phase": "flying", "waypoint_index": 1,
                 "contact_points": []}).encode(),
     json.dumps({"format": FORMAT, "phase": "paused", "waypoint_index": 1,
                 "contact_points": [[1, 2]]}).encode()],
)
def test_torn_or_foreign_progress_reads_as_missing(tmp_path: Path, content: bytes) -> None:
    (tmp_path / Journal.PROGRESS).write_bytes(content)
    assert Journal(tmp_path).read_progress() is None


def test_empty_state_dir_has_no_records(tmp_path: Path) -> None:
    j = Journal(tmp_path / "new")
    assert j.read_mission() is None and j.read_plan() is None and j.read_progress() is None


def test_progress_content_ignores_seq_and_position() -> None:
    a = Progress(phase="executing", waypoint_index=2, contact_points=STACK, seq=1,
                 position_m=(0.0, 0.0, 1.0))
    b = Progress(phase="executing", waypoint_index=2, contact_points=STACK, seq=2,
                 position_m=(0.1, 0.0, 1.0))
    assert a.same_content(b)
    assert not a.same_content(Progress(phase="executing", waypoint_index=3, contact_points=STACK))
    assert not a.same_content(Progress(phase="executing", waypoint_index=2,
                                       contact_points=STACK[:1]))


# ---------------------------------------------------------------- hardening (issue 14)


def test_a_second_lock_on_the_state_dir_names_the_holder(tmp_path: Path) -> None:
    from missiond.daemon.journal import StateDirError

    first = Journal(tmp_path)
    first.lock()
    try:
        with pytest.raises(StateDirError, match=f"pid {os.getpid()}"):
            Journal(tmp_path).lock()
    finally:
        first.unlock()
    second = Journal(tmp_path)
    second.lock()  # released: free again
    second.unlock()


def test_an_uncreatable_state_dir_is_one_input_error(tmp_path: Path) -> None:
    from missiond.daemon.journal import StateDirError

    (tmp_path / "f").write_text("x")
    with pytest.raises(StateDirError, match="cannot create it"):
        Journal(tmp_path / "f" / "state")


def test_a_failed_write_is_remembered_retried_and_cleared(tmp_path: Path) -> None:
    from missiond.daemon.journal import JournalWriter

    state = tmp_path / "state"
    w = JournalWriter(Journal(state))
    moved = tmp_path / "moved"
    state.rename(moved)
    state.write_text("in the way")  # every write now fails: ENOTDIR
    w.progress(Progress(phase="executing", has_mission=True))
    w.close()  # drain: later writes run synchronously
    assert w.error is not None and "progress" in w.error and "failed" in w.error
    state.unlink()
    moved.rename(state)
    w.retry(now_s=10.0)
    assert w.error is None
    assert Journal(state).read_progress() == w.last


@pytest.mark.parametrize("bad", [
    {"contact_stacks": [[[0.05, 0.05, 0.05]]]},                       # 1 stack, 2 waypoints
    {"contact_stacks": [[], [[0.05, 0.05, 0.05]]]},                   # an empty stack
    {"goal_indices": [5]},
    {"waypoints_m": [[0, 0, "1"], [1, 0, 1]]},
    {"waypoints_m": [[0, 0, float("inf")], [1, 0, 1]]},
])
def test_bad_plan_fields_are_quarantined(tmp_path: Path, bad: dict[str, object]) -> None:
    good = {"format": FORMAT, "purpose": "mission", "waypoints_m": [[0, 0, 1], [1, 0, 1]],
            "contact_stacks": [[[0.05, 0.05, 0.05]], [[0.05, 0.05, 0.05]]], "goal_indices": [1]}
    (tmp_path / Journal.PLAN).write_text(json.dumps({**good, **bad}))
    j = Journal(tmp_path)
    assert j.read_plan() is None
    assert len(j.problems) == 1 and "plan.json" in j.problems[0]
    assert [p.startswith("plan.json.bad-") for p in os.listdir(tmp_path)] == [True]


def test_journal_write_failed_holds_in_the_air_and_warns_on_the_ground() -> None:
    from missiond.daemon.failsafe import (
        Action,
        DecisionKind,
        FailsafeMonitor,
        Fault,
        Observation,
    )

    m = FailsafeMonitor()
    air = m.update(Observation(airborne=True, journal_error="journal: progress failed"), 0.0)
    hit = [d for d in air if d.fault is Fault.JOURNAL_WRITE_FAILED]
    assert [(d.kind, d.action) for d in hit] == [(DecisionKind.ACT, Action.HOLD)]
    ground = FailsafeMonitor().update(
        Observation(airborne=False, journal_error="journal: progress failed"), 0.0)
    assert any(d.fault is Fault.JOURNAL_WRITE_FAILED and d.kind is DecisionKind.WARN
               for d in ground)


def test_journal_write_failed_action_is_configurable() -> None:
    from missiond.config import parse_failsafe_policy
    from missiond.daemon.failsafe import Action, Fault

    pol = parse_failsafe_policy({"actions": {"journal_write_failed": "land"}}, "test.yaml")
    assert pol.policy(Fault.JOURNAL_WRITE_FAILED).action is Action.LAND
