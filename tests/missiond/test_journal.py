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
