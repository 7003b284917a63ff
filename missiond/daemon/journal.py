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
* ``map.npz``: the mission's map when a ``map`` command replaced it (a dense ``.npz``), written
  on each map update and removed on load; a restart flies on with it.
* ``progress.json``: phase, waypoint index, the current contact stack (reel first), position
  and a sequence number, written on every change of any of them.

A reader that finds a file torn, too large, nested too deep or with a field out of range
(a non-finite number, a waypoint index past the plan, fewer contact stacks than waypoints)
moves it aside (``<name>.bad-<UTC time>``), records one line in ``Journal.problems`` and treats
it as missing; it never raises on bad content. Not thread-safe: one writer (the daemon's
journal thread).

The state directory is the daemon's alone: ``Journal.lock`` takes an exclusive ``flock`` on
``lock`` in it for the life of the process (a second daemon refuses to start, naming the
holder's pid) and ``Journal.check_writable`` proves a file can be written and synced there
before the daemon reports ready. A write that fails later is remembered by ``JournalWriter``
(``error``), retried, and reported to the failsafe monitor as ``journal_write_failed``.
"""

from __future__ import annotations

import fcntl
import io
import json
import logging
import math
import os
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from missiond.daemon.events import Phase
from missiond.limits import MAX_JSON_TEXT_CHARS, MAX_NPZ_FILE_BYTES, check_json_depth
from missiond.mission import npz_map_from_bytes, save_npz_map
from missiond.safefile import read_bounded, read_bounded_text, shown
from planners.errors import InputError
from planners.grid import OccupancyGrid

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


class StateDirError(InputError):
    """The state directory cannot hold the journal (uncreatable, unwritable, or locked by
    another daemon): the daemon refuses to start with this one line (exit status 2)."""


class Journal:
    """Reads and writes the journal files in one state directory (created if missing)."""

    MISSION = "mission.json"
    PLAN = "plan.json"
    PROGRESS = "progress.json"
    FLOWN = "flown.json"
    MAP = "map.npz"
    LOCK = "lock"

    def __init__(self, state_dir: str | os.PathLike[str]) -> None:
        self.dir = Path(state_dir)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StateDirError(f"state dir {shown(str(self.dir))}: cannot create it "
                                f"({exc.strerror})") from None
        self.writes = 0
        self.problems: list[str] = []  # one line per journal file quarantined on reading
        self._lock_fd: int | None = None

    # ------------------------------------------------------------ ownership

    def lock(self) -> None:
        """Hold an exclusive lock on the state directory until ``unlock`` or exit; raises
        ``StateDirError`` naming the holder's pid when another process holds it."""
        path = self.dir / self.LOCK
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        except OSError as exc:
            raise StateDirError(f"state dir {shown(str(self.dir))}: cannot open its lock file "
                                f"({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise StateDirError(f"state dir {shown(str(self.dir))} is in use by another "
                                f"missiond (pid {shown(holder)}); one daemon per state dir"
                                ) from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            os.close(fd)
            raise StateDirError(f"state dir {shown(str(self.dir))}: cannot write its lock "
                                f"file ({exc.strerror})") from None
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None

    def check_writable(self) -> None:
        """Write, sync and remove a probe file the way the journal writes: ``StateDirError``
        when the directory cannot take it (read-only, full, not a directory)."""
        probe = self.dir / ".write-probe"
        try:
            atomic_write(probe, b"missiond state dir write probe\n")
            probe.unlink()
        except OSError as exc:
            raise StateDirError(f"state dir {shown(str(self.dir))}: not writable "
                                f"({exc.strerror})") from None

    def quarantine(self, name: str, why: str) -> None:
        """Move journal file ``name`` aside (``<name>.bad-<UTC time>``) and record why."""
        path = self.dir / name
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        aside = path.with_name(f"{name}.bad-{stamp}")
        try:
            os.replace(path, aside)
            where = f"moved to {aside.name}"
        except OSError as exc:
            where = f"could not be moved aside ({exc.strerror})"
        line = f"journal: {name}: {why}; ignored, {where}"
        log.error("%s", line)
        self.problems.append(line)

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

    def write_map(self, grid: OccupancyGrid | None) -> None:
        """The map a ``map`` command gave the mission (a dense ``.npz``); None removes it."""
        if grid is None:
            self._remove(self.MAP)
            return
        buf = io.BytesIO()
        np.savez_compressed(buf, **save_npz_map(grid))  # type: ignore[arg-type]
        atomic_write(self.dir / self.MAP, buf.getvalue())
        self.writes += 1

    def read_map(self) -> OccupancyGrid | None:
        """The journaled map (None: the mission's own), read and checked as any ``.npz`` map;
        a bad one is quarantined."""
        path = self.dir / self.MAP
        if not path.exists():
            return None
        try:
            data = read_bounded(str(path), "journal map", MAX_NPZ_FILE_BYTES)
            return npz_map_from_bytes(data, shown(str(path)), "map")
        except InputError as exc:
            self.quarantine(self.MAP, str(exc))
            return None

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
            fields = {k: d[k] for k in ("name", "source", "text", "base_dir")}
            bad = [k for k, v in fields.items() if not isinstance(v, str)]
            if bad:
                raise TypeError(f"{bad[0]}: expected a string")
            return MissionRecord(**fields)
        except (KeyError, TypeError) as exc:
            self.quarantine(self.MISSION, f"malformed mission record ({_what(exc)})")
            return None

    def read_plan(self) -> PlanRecord | None:
        return self._read_plan_file(self.PLAN)

    def _read_plan_file(self, name: str) -> PlanRecord | None:
        d = self._read(name)
        if d is None:
            return None
        try:
            rec = PlanRecord(
                purpose=str(d["purpose"]),
                waypoints_m=tuple(_point(p) for p in _seq(d["waypoints_m"], "waypoints_m")),
                contact_stacks=tuple(tuple(_point(c) for c in _seq(s, "contact stack"))
                                     for s in _seq(d["contact_stacks"], "contact_stacks")),
                goal_indices=tuple(_int(i, "goal index")
                                   for i in _seq(d.get("goal_indices", ()), "goal_indices")),
            )
            n = len(rec.waypoints_m)
            if len(rec.contact_stacks) != n:
                raise ValueError(f"{len(rec.contact_stacks)} contact stacks for {n} waypoints")
            if any(not s for s in rec.contact_stacks):
                raise ValueError("an empty contact stack (each starts at the reel)")
            if any(not 0 <= i < n for i in rec.goal_indices):
                raise ValueError(f"a goal index outside the {n} waypoints")
            return rec
        except (KeyError, TypeError, ValueError) as exc:
            self.quarantine(name, f"malformed plan record ({_what(exc)})")
            return None

    def read_progress(self) -> Progress | None:
        d = self._read(self.PROGRESS)
        if d is None:
            return None
        try:
            pos = d.get("position_m")
            phase = str(d["phase"])
            Phase(phase)  # validates
            p = Progress(
                phase=phase,
                waypoint_index=_int(d["waypoint_index"], "waypoint_index"),
                waypoint_count=_int(d.get("waypoint_count", 0), "waypoint_count"),
                contact_points=tuple(_point(c) for c in _seq(d["contact_points"],
                                                             "contact_points")),
                position_m=_point(pos) if pos is not None else None,
                has_mission=_bool(d.get("has_mission", False), "has_mission"),
                has_plan=_bool(d.get("has_plan", False), "has_plan"),
                seq=_int(d.get("seq", 0), "seq"),
                extra=dict(d.get("extra", {})),
            )
            if p.waypoint_index > max(p.waypoint_count, 0):
                raise ValueError(f"waypoint_index {p.waypoint_index} beyond waypoint_count "
                                 f"{p.waypoint_count}")
            return p
        except (KeyError, TypeError, ValueError) as exc:
            self.quarantine(self.PROGRESS, f"malformed progress record ({_what(exc)})")
            return None

    def _read(self, name: str) -> dict[str, Any] | None:
        """The JSON object in ``name``: read bounded (``MAX_JSON_TEXT_CHARS``), its nesting
        checked before it is parsed; None when missing, or bad (then quarantined)."""
        path = self.dir / name
        if not path.exists() and not path.is_symlink():
            return None
        try:
            text = read_bounded_text(str(path), "journal", MAX_JSON_TEXT_CHARS)
            check_json_depth(text, name)
        except InputError as exc:
            self.quarantine(name, _what(exc))
            return None
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            self.quarantine(name, f"not JSON ({_what(exc)})")
            return None
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            self.quarantine(name, f"not a {FORMAT} file")
            return None
        return d


def _what(exc: BaseException) -> str:
    """An exception as one short line (never the bad content at length)."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."


def _seq(v: Any, what: str) -> list[Any] | tuple[Any, ...]:
    if not isinstance(v, list | tuple):
        raise ValueError(f"{what}: expected a list, got {type(v).__name__}")
    return v


def _int(v: Any, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ValueError(f"{what}: expected a count >= 0, got {str(v)[:40]}")
    return v


def _bool(v: Any, what: str) -> bool:
    if not isinstance(v, bool):
        raise ValueError(f"{what}: expected true or false, got {type(v).__name__}")
    return v


def _point(v: Any) -> Point:
    if (not isinstance(v, list | tuple) or len(v) != 3
            or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v)):
        raise ValueError(f"expected [x, y, z] in metres, got {str(v)[:60]}")
    p = (float(v[0]), float(v[1]), float(v[2]))
    if not all(math.isfinite(x) for x in p):
        raise ValueError(f"a non-finite coordinate in {fmt(p)}")
    return p


def fmt(p: Point) -> str:
    return "[" + ", ".join(f"{x:g}" for x in p) + "]"


class JournalWriter:
    """Writes the journal behind the event loop: one worker thread, in order. A failed write
    leaves the record before it standing and is remembered: ``error`` says what failed (the
    failsafe monitor's ``journal_write_failed``) until a retry (``retry``, or a newer write of
    the same file) succeeds. After ``close`` writes happen synchronously (the last progress
    at exit)."""

    RETRY_INTERVAL_S = 1.0

    def __init__(self, journal: Journal) -> None:
        self.journal = journal
        self._thread = ThreadPoolExecutor(1, thread_name_prefix="missiond-journal")
        self.last = Progress()  # the progress last written (or read at start-up)
        self.failures = 0  # writes that failed, since start
        self._lock = threading.Lock()
        # per file (the write function's name): the latest write that failed, and why
        self._failed: dict[str, tuple[Callable[..., None], tuple[Any, ...], str]] = {}
        self._next_retry_s = 0.0

    @property
    def seq(self) -> int:
        return self.last.seq

    @property
    def error(self) -> str | None:
        """Why the journal on disk is behind the daemon (one line), or None when it is not."""
        with self._lock:
            if not self._failed:
                return None
            name, (_, _, why) = next(iter(self._failed.items()))
        more = f" (+{len(self._failed) - 1} more)" if len(self._failed) > 1 else ""
        return f"journal: {name.removeprefix('write_')} to {shown(str(self.journal.dir))} " \
               f"failed: {why}{more}"

    def mission(self, rec: MissionRecord | None) -> None:
        """A new mission: its record, its own map, and no plan yet."""
        self.submit(self.journal.write_mission, rec)
        self.submit(self.journal.write_map, None)
        self.submit(self.journal.write_plan, None)

    def map(self, grid: OccupancyGrid) -> None:
        """A ``map`` command replaced the mission's map."""
        self.submit(self.journal.write_map, grid)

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

    def retry(self, now_s: float) -> None:
        """Write again what failed (at most every ``RETRY_INTERVAL_S``): a journal that
        recovers (space freed, the directory back) clears ``error``."""
        if now_s < self._next_retry_s:
            return
        self._next_retry_s = now_s + self.RETRY_INTERVAL_S
        with self._lock:
            failed = list(self._failed.values())
        for fn, args, _ in failed:
            self.submit(fn, *args)

    def submit(self, fn: Callable[..., None], *args: Any) -> None:
        key = fn.__name__

        def run() -> None:
            try:
                fn(*args)
            except OSError as exc:
                why = exc.strerror or type(exc).__name__
                with self._lock:
                    first = key not in self._failed
                    self._failed[key] = (fn, args, why)
                    self.failures += 1
                if first:
                    log.error("journal: %s to %s failed: %s", key, self.journal.dir, why)
                return
            with self._lock:
                entry = self._failed.get(key)
                if entry is not None and entry[1] is args:
                    del self._failed[key]
                    log.info("journal: %s to %s succeeded again", key, self.journal.dir)

        with self._lock:  # a newer record of the same file supersedes the one that failed
            entry = self._failed.get(key)
            if entry is not None and entry[1] is not args:
                self._failed[key] = (fn, args, entry[2])
        try:
            self._thread.submit(run)
        except RuntimeError:  # shut down: write synchronously (last progress at exit)
            run()

    def close(self) -> None:
        """Wait for the writes queued."""
        self._thread.shutdown(wait=True)
