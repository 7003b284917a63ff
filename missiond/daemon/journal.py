"""The daemon's journal: what it must know after a crash, written atomically.

Three files in the state directory, each replaced atomically (write a temporary file in the
same directory, fsync it, rename it over the old one, fsync the directory):

* ``mission.json``: the loaded mission (its YAML text and the directory its map paths are
  relative to), written on load.
* ``plan.json``: the plan being flown (waypoints and, per waypoint, the contact stack), written
  when a plan is installed.
* ``flown.json``: the flown path (waypoints reached in the order reached, across the mission
  and goto plans of this flight, each with its contact stack): what a tether-aware return
  retraces; written when a waypoint is reached.
* ``progress.json``: phase, waypoint index, the current contact stack (reel first), position
  and a sequence number, written on every change of any of them.

A reader that finds a file torn or malformed treats it as missing and says so in the log; it
never raises on bad content. Not thread-safe: one writer (the daemon's journal thread).
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from missiond.daemon.events import Phase

log = logging.getLogger("missiond.journal")

Point = tuple[float, float, float]
FORMAT = "missiond-journal/1"


@dataclass(frozen=True, slots=True)
class MissionRecord:
    name: str
    source: str
    text: str
    base_dir: str


@dataclass(frozen=True, slots=True)
class PlanRecord:
    purpose: str
    waypoints_m: tuple[Point, ...]
    contact_stacks: tuple[tuple[Point, ...], ...]
    goal_indices: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class Progress:
    phase: str = Phase.IDLE.value
    waypoint_index: int = 0
    waypoint_count: int = 0
    contact_points: tuple[Point, ...] = ()
    position_m: Point | None = None
    has_mission: bool = False
    has_plan: bool = False
    seq: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def same_content(self, other: Progress) -> bool:
        """True when nothing but ``seq`` and ``position_m`` differ (positions change every tick;
        they are recorded with, not a reason for, a write)."""
        return (
            self.phase == other.phase
            and self.waypoint_index == other.waypoint_index
            and self.waypoint_count == other.waypoint_count
            and self.contact_points == other.contact_points
            and self.has_mission == other.has_mission
            and self.has_plan == other.has_plan
        )


def atomic_write(path: Path, data: bytes) -> None:
    """Replace ``path`` with ``data`` so that a reader sees the old or the new file, whole."""
    directory = path.parent
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    dfd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(dfd)  # the rename itself must survive a power cut
    finally:
        os.close(dfd)


class Journal:
    """Reads and writes the journal files in one state directory (created if missing)."""

    MISSION = "mission.json"
    PLAN = "plan.json"
    PROGRESS = "progress.json"
    FLOWN = "flown.json"

    def __init__(self, state_dir: str | os.PathLike[str]) -> None:
        self.dir = Path(state_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.writes = 0

    # ------------------------------------------------------------------ write

    def write_mission(self, rec: MissionRecord | None) -> None:
        if rec is None:
            self._remove(self.MISSION)
            return
        self._write(self.MISSION, asdict(rec))

    def write_plan(self, rec: PlanRecord | None) -> None:
        if rec is None:
            self._remove(self.PLAN)
            return
        self._write(self.PLAN, asdict(rec))

    def write_flown(self, rec: PlanRecord | None) -> None:
        """The flown path as a ``PlanRecord`` (purpose ``flown``); None removes it."""
        if rec is None:
            self._remove(self.FLOWN)
            return
        self._write(self.FLOWN, asdict(rec))

    def read_flown(self) -> PlanRecord | None:
        return self._read_plan_file(self.FLOWN)

    def write_progress(self, progress: Progress) -> None:
        self._write(self.PROGRESS, asdict(progress))

    def _write(self, name: str, payload: dict[str, Any]) -> None:
        body = {"format": FORMAT, **payload}
        atomic_write(self.dir / name, json.dumps(body, separators=(",", ":")).encode())
        self.writes += 1

    def _remove(self, name: str) -> None:
        try:
            (self.dir / name).unlink()
        except FileNotFoundError:
            pass

    # ------------------------------------------------------------------- read

    def read_mission(self) -> MissionRecord | None:
        d = self._read(self.MISSION)
        if d is None:
            return None
        try:
            return MissionRecord(
                name=str(d["name"]), source=str(d["source"]), text=str(d["text"]),
                base_dir=str(d["base_dir"]),
            )
        except (KeyError, TypeError) as exc:
            log.warning("%s: malformed mission record (%s); ignored", self.dir / self.MISSION, exc)
            return None

    def read_plan(self) -> PlanRecord | None:
        return self._read_plan_file(self.PLAN)

    def _read_plan_file(self, name: str) -> PlanRecord | None:
        d = self._read(name)
        if d is None:
            return None
        try:
            return PlanRecord(
                purpose=str(d["purpose"]),
                waypoints_m=tuple(_point(p) for p in d["waypoints_m"]),
                contact_stacks=tuple(tuple(_point(c) for c in s) for s in d["contact_stacks"]),
                goal_indices=tuple(int(i) for i in d.get("goal_indices", ())),
            )
        except (KeyError, TypeError, ValueError) as exc:
            log.warning("%s: malformed plan record (%s); ignored", self.dir / name, exc)
            return None

    def read_progress(self) -> Progress | None:
        d = self._read(self.PROGRESS)
        if d is None:
            return None
        try:
            pos = d.get("position_m")
            phase = str(d["phase"])
            Phase(phase)  # validates
            return Progress(
                phase=phase,
                waypoint_index=int(d["waypoint_index"]),
                waypoint_count=int(d.get("waypoint_count", 0)),
                contact_points=tuple(_point(c) for c in d["contact_points"]),
                position_m=_point(pos) if pos is not None else None,
                has_mission=bool(d.get("has_mission", False)),
                has_plan=bool(d.get("has_plan", False)),
                seq=int(d.get("seq", 0)),
                extra=dict(d.get("extra", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            log.warning("%s: malformed progress record (%s); ignored", self.dir / self.PROGRESS,
                        exc)
            return None

    def _read(self, name: str) -> dict[str, Any] | None:
        path = self.dir / name
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            log.warning("%s: unreadable (%s); ignored", path, exc.strerror)
            return None
        try:
            d = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            log.warning("%s: not JSON (%s); ignored", path, exc)
            return None
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            log.warning("%s: not a %s file; ignored", path, FORMAT)
            return None
        return d


def _point(v: Any) -> Point:
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ValueError(f"expected [x, y, z], got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


class JournalWriter:
    """Writes the journal behind the event loop: one worker thread, in order; a failed write
    is logged and the record before it stands. After ``close`` writes happen synchronously
    (the last progress at exit)."""

    def __init__(self, journal: Journal) -> None:
        self.journal = journal
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="missiond-journal")
        self.last = Progress()  # the progress last written (or read at start-up)

    @property
    def seq(self) -> int:
        return self.last.seq

    def mission(self, rec: MissionRecord | None) -> None:
        """A new mission: its record, and no plan yet."""
        self.submit(self.journal.write_mission, rec)
        self.submit(self.journal.write_plan, None)

    def plan(self, rec: PlanRecord | None) -> None:
        self.submit(self.journal.write_plan, rec)

    def flown(self, rec: PlanRecord | None) -> None:
        self.submit(self.journal.write_flown, rec)

    def progress(self, p: Progress, *, force: bool = False) -> None:
        """Write ``p`` (numbered next) unless only its position changed, or ``force``."""
        if not force and p.same_content(self.last):
            return
        self.last = replace(p, seq=self.last.seq + 1)
        self.submit(self.journal.write_progress, self.last)

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        def run() -> None:
            try:
                fn(*args)
            except OSError as exc:
                log.error("journal: %s to %s failed: %s", fn.__name__, self.journal.dir, exc)

        try:
            self._thread.submit(run)
        except RuntimeError:  # shut down: write synchronously (last progress at exit)
            run()

    def close(self) -> None:
        """Wait for the writes queued."""
        self._thread.shutdown(wait=True)
