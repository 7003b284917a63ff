"""The missiond daemon: one asyncio process that owns the vehicle, the mission and the bus.

It is the imperative shell around the pure parts: ``missiond.statemachine.step`` decides,
this module carries out the effects (plan in a worker thread, take off, follow the plan with
``missiond.executor.ExecutorCore``, hold, land), publishes every transition and telemetry on
Zenoh (``missiond.bus``), journals what a restart needs (``missiond.journal``) and speaks
systemd's notify protocol (``missiond.sdnotify``).

Loop affinity: everything here runs on the one event loop, except the planner (a worker
thread polling a stop flag), the journal writes (a worker thread, in order) and the Zenoh
sends (the bus writer thread).

Restart safety: if the journal says the vehicle was airborne, the daemon comes back ``paused``
(holding) with the journaled plan, waypoint index and contact stack; it continues only on
``resume`` (or ``goto``).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import itertools
import logging
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from hal.errors import LinkLost, VehicleError, VehicleRejected
from hal.types import Health, TetherRates, TetherReading
from hal.vehicle import Vehicle
from missiond import statemachine as sm
from missiond.bus import Command, DaemonBus, error, ok
from missiond.config import DaemonConfig
from missiond.executor.config import ExecutorConfig, plan_fit_problem
from missiond.executor.core import ExecutorCore
from missiond.executor.loop import Steering
from missiond.executor.path import cross_track_m
from missiond.failsafe import (
    COLLISION_DETAIL,
    Action,
    Decision,
    DecisionKind,
    FailsafeMonitor,
    Fault,
    Observation,
    target_problem,
    tether_penetration_m,
)
from missiond.journal import Journal, MissionRecord, PlanRecord, Progress
from missiond.mission import (
    Mission,
    data_dir,
    default_mission_path,
    load_mission,
    load_mission_text,
    plan_mission,
)
from missiond.ratelimit import RateLimiter
from missiond.sdnotify import Notifier, watchdog_period_s
from missiond.statemachine import FailsafeCause, MissionState, Phase, PlanPurpose
from missiond.thresholds import FlightThresholds
from planners.errors import InputError
from planners.grid import OccupancyGrid, inflate
from planners.kinematics import cartesian_from_tether, static_tether_length_m
from planners.plan import Plan, PlanResult, fmt_point
from planners.retrace import ReturnProblem, plan_return

log = logging.getLogger("missiond.daemon")

Point = tuple[float, float, float]
VehicleFactory = Callable[..., Vehicle]
VERBS = ("status", "load", "plan", "start", "pause", "resume", "abort", "land", "goto",
         "override")
# verbs that may cost a planner run or move the vehicle: rate limited (missiond.ratelimit)
_LIMITED = frozenset({"load", "plan", "goto", "start", "resume"})
# no WATCHDOG=1 while this many control ticks in a row have failed
_MAX_TICK_ERRORS = 5
_STARTUP_WAIT_S = 8.0
_DEFAULT_WINDOW_TICKS = 1200
# the state machine's name for each fault of the failsafe policy
CAUSE_OF: dict[Fault, FailsafeCause] = {
    f: FailsafeCause.GROUND_LINK_LOST if f is Fault.GROUND_ROBOT_LINK_LOST
    else FailsafeCause(f.value) for f in Fault
}
FAULT_OF = {c.value: f for f, c in CAUSE_OF.items()} | {f.value: f for f in Fault}
# rates below this (m/s, rad/s) do not count as commanded motion for stuck-sensor detection
_MOTION_EPS = 0.02
# a return only winds the tether in: it may use what is paid out now, plus this
_RETURN_LENGTH_SLACK_M = 0.5
# the estimated tether must cut obstacles this long before it counts as a contact slip
_SLIP_PERSIST_S = 3.0
OVERRIDE_ACTIONS = ("continue", "hold", "return", "land")
# on SIGTERM with on_sigterm: land, the retrace to a straight tether gets this long (then it
# lands at once), so that retrace and landing fit systemd's TimeoutStopSec (90 s)
SIGTERM_RETRACE_S = 20.0


@dataclass(slots=True)
class _PlanJob:
    id: int
    purpose: PlanPurpose
    stop: threading.Event
    done: asyncio.Event = field(default_factory=asyncio.Event)
    result: PlanResult | None = None
    refusal: str | None = None  # a plan that was found but does not fit the tether


@dataclass(slots=True)
class _Segment:
    """The plan whose reached waypoints extend the flown path: those before ``reached`` (from
    the index it was installed at) are on it."""

    plan: Plan
    reached: int


@dataclass(slots=True)
class LoopStats:
    """Control-loop timing: (tick number, period between tick starts in s, tick duration in s)
    for the last ``maxlen`` ticks (10 minutes at 20 Hz)."""

    samples: collections.deque[tuple[int, float, float]] = field(
        default_factory=lambda: collections.deque(maxlen=12000)
    )
    ticks: int = 0
    overruns: int = 0
    errors: int = 0

    def summary(self, period_s: float, since_tick: int = 0) -> dict[str, Any]:
        """Percentiles over the retained ticks numbered above ``since_tick`` (with 0: the last
        minute at 20 Hz, so that a status reply stays cheap)."""
        limit = len(self.samples) if since_tick > 0 else _DEFAULT_WINDOW_TICKS
        rows = []
        for n, p, d in itertools.islice(reversed(self.samples), limit):
            if n <= since_tick:
                break
            rows.append((p, d))
        out: dict[str, Any] = {"ticks": self.ticks, "overruns": self.overruns,
                               "errors": self.errors, "period_ms": period_s * 1e3,
                               "since_tick": since_tick, "samples": len(rows)}
        if rows:
            arr = np.asarray(rows, dtype=np.float64)
            per, dur = arr[:, 0], arr[:, 1]
            jitter = np.abs(per - period_s)
            out.update(
                period_ms_p50=round(float(np.percentile(per, 50)) * 1e3, 3),
                jitter_ms_p50=round(float(np.percentile(jitter, 50)) * 1e3, 3),
                jitter_ms_p99=round(float(np.percentile(jitter, 99)) * 1e3, 3),
                jitter_ms_max=round(float(jitter.max()) * 1e3, 3),
                tick_ms_p99=round(float(np.percentile(dur, 99)) * 1e3, 3),
            )
        return out


class Daemon:
    """One vehicle's mission controller. ``await Daemon(cfg).run()`` until SIGTERM/SIGINT."""

    def __init__(
        self,
        cfg: DaemonConfig,
        *,
        vehicle_factory: VehicleFactory | None = None,
        notifier: Notifier | None = None,
    ) -> None:
        self.cfg = cfg
        self.state = MissionState()
        self.notifier = notifier or Notifier()
        self._vehicle_factory = vehicle_factory
        self.vehicle: Vehicle | None = None
        self.mission: Mission | None = None
        self.mission_rec: MissionRecord | None = None
        self.plan: Plan | None = None
        self.plan_purpose: PlanPurpose | None = None
        # the mission's own plan: what ``start`` flies (a goto plan replaces ``plan`` only)
        self.mission_plan: Plan | None = None
        self.core: ExecutorCore | None = None
        self.following = False
        self._pending_plans: dict[PlanPurpose, Plan] = {}
        self._inflated: tuple[Mission, OccupancyGrid] | None = None
        self._plan_job: _PlanJob | None = None
        self._plan_seq = 0
        self._action_task: asyncio.Task[None] | None = None
        self._tasks: set[asyncio.Task[Any]] = set()
        self._stop = asyncio.Event()
        self._ready = asyncio.Event()
        self._stop_reason = ""
        self._steering: Steering | None = None
        self.monitor = FailsafeMonitor(cfg.failsafe.policy)
        self._return_fault = Fault.STALE_SENSORS  # whose fallback applies if no return plan
        self._commanding = False
        self._link_lost_at: float | None = None
        self._link_detail = "vehicle reports link lost"
        self._ground_seen = False
        self._ground_alive = True
        self._last_reading_change = time.monotonic()
        self._last_reading_t: float | None = None
        self._fresh_seen = False
        self._penetrating_since: float | None = None
        # the vehicle's sentence for a collision (terminal) until a mission is loaded/planned
        self._collision: str | None = None
        # what the simulated world was built for (map, reel, vehicle radius): rebuilt on change
        self._sim_key: tuple[Any, ...] | None = None
        # the flown path of this flight (the part restored from the journal, then the reached
        # waypoints of each installed plan), grown as waypoints are reached, and the plan that
        # extends it
        self._flown_pts: list[Point] = []
        self._flown_stacks: list[tuple[Point, ...]] = []
        self._flown_seg: _Segment | None = None
        self._flown_journaled = 0
        self._autostart_pending = cfg.autostart
        self._event_seq = 0
        self._progress = Progress()
        self._progress_seq = 0
        self._watchdog_period_s = watchdog_period_s() if self.notifier.enabled else None
        self._watchdog_due = 0.0
        self._consecutive_errors = 0
        self.stats = LoopStats()
        # per-verb token buckets (missiond.ratelimit); status, land, abort, pause unlimited
        self.ratelimit = RateLimiter()
        self._status_text = ""
        self._last_status_sent = 0.0
        self.journal = Journal(cfg.resolved_state_dir())
        self._journal_exec = ThreadPoolExecutor(1, thread_name_prefix="missiond-journal")
        self._plan_exec = ThreadPoolExecutor(1, thread_name_prefix="missiond-planner",
                                             initializer=leave_a_core_to_the_loop)
        self.bus = DaemonBus(
            cfg.zenoh, cfg.id, on_command=self._on_command,
            ground_token_key=cfg.ground_token_key, on_ground_link=self._on_ground_link,
        )
        self.control_period_s = 1.0 / cfg.control_rate_hz
        self.executor_config = ExecutorConfig(control_rate_hz=max(10.0, cfg.control_rate_hz),
                                              thresholds=FlightThresholds(
                                                  stale_after_s=cfg.failsafe.policy.stale_after_s),
                                              sag_compensation=cfg.sag_compensation)

    # ================================================================ lifecycle

    async def run(self) -> int:
        """Start up, serve until asked to stop, shut down per ``failsafe.on_sigterm``."""
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self.request_stop, sig.name)
        try:
            await self._start_up()
            self._spawn(self._control_loop(), "control")
            self._spawn(self._telemetry_loop(), "telemetry")
            self._ready.set()
            self.notifier.ready(self._status_line())
            log.info("ready: %s, state dir %s", self._status_line(), self.journal.dir)
            if self._watchdog_period_s is not None:
                log.info("watchdog: WATCHDOG=1 every %.2f s from the control loop while healthy",
                         self._watchdog_period_s)
            if self._autostart_pending and self.state.phase is Phase.LOADED:
                self._feed(sm.PlanRequested("autostart"))
            await self._stop.wait()
            await self._shut_down()
        finally:
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.remove_signal_handler(sig)
            await self._close()
        return 0

    def request_stop(self, reason: str = "stop requested") -> None:
        if not self._stop.is_set():
            log.info("stop: %s received; on_sigterm=%s", reason,
                     self.cfg.failsafe.on_sigterm.value)
            self._stop_reason = reason
            self._stop.set()

    async def _start_up(self) -> None:
        self.bus.open()
        restored = self._read_journal()
        mission = restored[0] if restored else None
        if mission is None:
            path = self.cfg.mission or str(default_mission_path())
            mission = await asyncio.to_thread(load_mission, path)
            self.mission_rec = MissionRecord(mission.name, mission.source, mission.text,
                                             str(Path(mission.source).parent))
        self.mission = mission
        progress = restored[3] if restored else None
        airborne = progress is not None and Phase(progress.phase) in sm.AIRBORNE
        resume_at = progress.position_m if airborne and progress is not None else None
        wraps = tuple(progress.contact_points[1:]) if resume_at is not None and progress else ()
        self.vehicle = self._make_vehicle(mission, resume_at, wraps)
        await self.vehicle.connect(timeout_s=self.cfg.vehicle.connect_timeout_s)
        log.info("vehicle: %s connected (%s)", self.cfg.vehicle.backend,
                 self.vehicle.phase().value)
        if restored:
            self._restore(*restored)
        else:
            self._feed(sm.MissionLoaded(mission.name, "mission loaded at start-up"))
            self._journal_mission()

    def _make_vehicle(self, mission: Mission, resume_at: Point | None,
                      resume_contacts: tuple[Point, ...] = ()) -> Vehicle:
        self._sim_key = self._sim_key_for(mission)
        if self._vehicle_factory is not None:
            return self._vehicle_factory(self.cfg.vehicle, mission, resume_at_m=resume_at)
        from missiond.backends import make_vehicle

        return make_vehicle(self.cfg.vehicle, mission, resume_at_m=resume_at,
                            resume_contacts_m=resume_contacts)

    async def _shut_down(self) -> None:
        action = self.cfg.failsafe.on_sigterm
        phase = self.state.phase
        self.notifier.stopping(f"stopping ({self._stop_reason}): {phase.value}, "
                               f"on_sigterm={action.value}")
        landing = phase in sm.AIRBORNE and action is sm.FailsafeAction.LAND
        if not (landing and self.state.planning is PlanPurpose.RETURN):
            self._cancel_planning()  # (a retrace being planned is what the landing waits for)
        if landing:
            if phase not in (Phase.LANDING, Phase.ABORTING):
                self._feed(sm.LandRequested(f"{self._stop_reason}: landing before exit"))
            await self._await_landing_before_exit()
        elif phase in sm.AIRBORNE:
            log.warning("stop: exiting while %s; vehicle holds (on_sigterm=hold), journal "
                        "resumes on restart", phase.value)
            await self._vehicle_call("hold", self._vehicle().hold())

    async def _await_landing_before_exit(self) -> None:
        """Wait (bounded) until the vehicle is down: the retrace to a straight tether gets
        ``SIGTERM_RETRACE_S`` (a retrace that stalls, or takes longer, lands at once), the
        landing itself ``land_timeout_s`` + 5 s."""
        retrace_until = time.monotonic() + SIGTERM_RETRACE_S
        land_deadline: float | None = None
        land_s = self.cfg.vehicle.land_timeout_s + 5.0
        while self.state.phase in sm.AIRBORNE:
            now = time.monotonic()
            p = self.state.phase
            if p in (Phase.LANDING, Phase.ABORTING):
                if land_deadline is None:
                    land_deadline = now + land_s
                elif now > land_deadline:
                    log.error("stop: vehicle not landed within %.0f s; exiting holding", land_s)
                    return
            else:
                retracing = p is Phase.RETURNING or (
                    p is Phase.FAILSAFE and self.state.planning is PlanPurpose.RETURN)
                if not retracing or now > retrace_until:
                    why = (f"no retrace within {SIGTERM_RETRACE_S:g} s" if retracing
                           else f"the retrace stopped ({p.value})")
                    self._feed(sm.LandRequested(f"{self._stop_reason}: {why}; landing before "
                                                "exit", emergency=True))
            await asyncio.sleep(0.05)

    async def _close(self) -> None:
        for t in list(self._tasks):
            t.cancel()
        for t in list(self._tasks):
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        if self._ready.is_set():  # a failed start-up must not overwrite the journal it read
            try:
                self._write_progress(force=True)
            except Exception as exc:  # e.g. a crashed driver: the last written record stands
                log.error("journal: final progress not written: %s: %s", type(exc).__name__, exc)
        if self.vehicle is not None:
            try:
                await self.vehicle.close()
            except Exception as exc:
                log.warning("vehicle: close failed: %s: %s", type(exc).__name__, exc)
        self._journal_exec.shutdown(wait=True)
        self._plan_exec.shutdown(wait=False, cancel_futures=True)
        self.bus.close()
        self.notifier.close()
        log.info("stopped: %s", self.state.phase.value)

    def _spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[Any]:
        task = asyncio.get_running_loop().create_task(coro, name=f"missiond-{name}")
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[Any]) -> None:
        self._tasks.discard(task)
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None:
            log.error("task %s failed: %s: %s", task.get_name(), type(exc).__name__, exc,
                      exc_info=exc)

    def _vehicle(self) -> Vehicle:
        if self.vehicle is None:
            raise RuntimeError("vehicle not connected")
        return self.vehicle

    # ================================================================ state machine

    def _feed(self, event: sm.Event) -> tuple[sm.Effect, ...]:
        """Step the machine and carry out its effects; returns them (the caller reads Reject)."""
        before = self.state
        contacts = max(0, len(self._contacts()) - 1)
        if contacts != self.state.contacts:  # the machine decides with the current stack
            self.state, _ = sm.step(self.state, sm.ContactsChanged(contacts))
        self.state, effects = sm.step(self.state, event)
        if before.phase is Phase.FAILED and self.state.phase is not Phase.FAILED:
            self._collision = None  # a new mission or plan: the collision is history
        for eff in effects:
            self._apply(eff)
        if self.state != before:
            self._write_progress()
        return effects

    def _apply(self, eff: sm.Effect) -> None:
        match eff:
            case sm.Announce(from_phase=a, to_phase=b, reason=reason):
                log.info("transition: %s -> %s: %s", a.value, b.value, reason)
                self._publish_event({"kind": "transition", "from": a.value, "to": b.value,
                                     "reason": reason})
                self._send_status(force=True)
            case sm.Warn(text=text):
                log.warning("mission: %s", text)
                self._publish_event({"kind": "warning", "text": text})
            case sm.Info(text=text):
                log.info("mission: %s", text)
                self._publish_event({"kind": "info", "text": text})
            case sm.Reject():
                pass  # the command handler answers ok:false
            case sm.StartPlanning(purpose=purpose, target_m=target):
                self._start_planning(purpose, target)
            case sm.CancelPlanning():
                self._cancel_planning()
            case sm.TakeOff():
                if self.mission_plan is not None and self.plan is not self.mission_plan:
                    self.plan, self.plan_purpose = self.mission_plan, PlanPurpose.MISSION
                    self._journal_plan(self.plan, PlanPurpose.MISSION)
                self._flown_pts, self._flown_stacks = [], []  # a new flight
                self._flown_seg = None
                self._flown_journaled = -1  # journal the empty path at the first tick
                self._install_core(self.plan)
                self.following = False
                self._run_action("take_off", self._take_off())
            case sm.InstallPlan(purpose=purpose):
                self._install_plan(purpose)
            case sm.FollowPlan():
                self.following = True
                if self._steering is not None:
                    self._steering.release()
            case sm.Hold():
                self.following = False
                self._cancel_action()
                self._spawn(self._vehicle_call("hold", self._vehicle().hold()), "hold")
            case sm.Land():
                self.following = False
                self._run_action("land", self._land())

    def _publish_event(self, body: dict[str, Any]) -> None:
        self._event_seq += 1
        self.bus.publish_event({"t": time.time(), "seq": self._event_seq,
                                "state": self.state.phase.value, **body})

    # ================================================================ vehicle actions

    def _run_action(self, name: str, coro: Coroutine[Any, Any, None]) -> None:
        self._cancel_action()
        self._action_task = self._spawn(coro, name)

    def _cancel_action(self) -> None:
        if self._action_task is not None and not self._action_task.done():
            self._action_task.cancel()
        self._action_task = None

    async def _take_off(self) -> None:
        try:
            await self._vehicle().take_off(timeout_s=self.cfg.vehicle.takeoff_timeout_s)
        except VehicleError as exc:
            if not self._note_collision(exc):
                self._feed(sm.VehicleFailed(f"take-off: {exc}"))
            return
        self._note_take_off_point()
        self._feed(sm.TakeOffDone())

    def _note_take_off_point(self) -> None:
        """The flown path of a flight starts where the take-off ended, on a straight tether
        (the sim refuses a take-off otherwise): the retrace ends there, above the reel,
        rather than at the plan's first waypoint, from which no straight descent may exist."""
        pos, mission = self._position_or_none(), self.mission
        if pos is None or mission is None or self._flown_pts:
            return
        self._add_flown(pos, (_pt(mission.tether_origin_m),))
        self._flown_journaled = len(self._flown_pts)
        self._journal_submit(self.journal.write_flown, self._flown_record())

    async def _land(self) -> None:
        try:
            await self._vehicle().land(timeout_s=self.cfg.vehicle.land_timeout_s)
        except VehicleError as exc:
            if not self._note_collision(exc):
                self._feed(sm.VehicleFailed(f"land: {exc}"))
            return
        self._feed(sm.Landed())

    async def _vehicle_call(self, what: str, coro: Coroutine[Any, Any, None]) -> None:
        try:
            await coro
        except LinkLost as exc:
            self._link_lost_at = time.monotonic()
            self._link_detail = f"{what}: {exc}"
        except VehicleError as exc:
            if self._note_collision(exc):
                return
            log.warning("vehicle: %s failed: %s", what, exc)
            self._publish_event({"kind": "warning", "text": f"vehicle {what} failed: {exc}"})

    def _note_collision(self, exc: VehicleError) -> bool:
        """True when ``exc`` is the vehicle refusing because it collided: its sentence is kept
        for the failsafe monitor, which fails the mission on the next control tick."""
        if not (isinstance(exc, VehicleRejected) and exc.reason == "collision"):
            return False
        if self._collision is None or self._collision == COLLISION_DETAIL:
            self._collision = str(exc)
            log.error("vehicle: collision: %s", exc)
        return True

    async def _collision_sentence(self, vehicle: Vehicle) -> str:
        """A reading flags COLLISION: stop (zero rates) and take the vehicle's own sentence
        from its refusal; the generic one when it has none."""
        try:
            await vehicle.steer(TetherRates(0.0, 0.0, 0.0), None)
        except VehicleError as exc:
            if self._note_collision(exc) and self._collision is not None:
                return self._collision
        return self._collision or COLLISION_DETAIL

    # ================================================================ planning

    def _start_planning(self, purpose: PlanPurpose, target: Point | None) -> None:
        mission = self.mission
        if mission is None:  # the state machine only plans with a mission loaded
            raise RuntimeError("planning without a mission")
        self._cancel_planning()
        self._plan_seq += 1
        job = _PlanJob(self._plan_seq, purpose, threading.Event())
        self._plan_job = job
        kwargs: dict[str, Any] = {"seed": self.cfg.planner_seed, "should_stop": job.stop.is_set}
        if purpose is PlanPurpose.GOTO:
            if target is None:
                raise RuntimeError("goto planning without a target")
            kwargs.update(start_m=self._position(), goals_m=(target,),
                          initial_contacts_m=self._contacts())
            core = self.core
            fallback = _pt(core.waypoints[core.index]) if core is not None else None
            fn: Callable[[], PlanResult] = partial(
                _plan_goto, mission, kwargs, fallback, partial(self.inflated_map, mission))
        elif purpose is PlanPurpose.RETURN:
            fn = partial(plan_return, self._return_problem(mission), job.stop.is_set)
        else:
            fn = partial(plan_mission, mission, **kwargs)
        log.info("planning: job %d (%s) started", job.id, purpose.value)
        self._spawn(self._planning(job, fn), f"plan-{job.id}")

    async def _planning(self, job: _PlanJob, fn: Callable[[], PlanResult]) -> None:
        loop = asyncio.get_running_loop()
        t0 = time.monotonic()
        try:
            result = await loop.run_in_executor(self._plan_exec, fn)
        except InputError as exc:
            result = PlanResult(sm_status_unreachable(), f"bad planning input: {exc}")
        except Exception as exc:  # a planner bug must not take the daemon down
            log.exception("planning: job %d crashed", job.id)
            result = PlanResult(sm_status_unreachable(), f"planner crashed: {exc}")
        if result.ok and result.plan is not None and job.purpose is not PlanPurpose.RETURN:
            # a plan must fit the tether: the mission's length and the vehicle's reel (a
            # return only winds in)
            job.refusal = self._fit_problem(result.plan)
        job.result = result
        job.done.set()
        if self._plan_job is not job:
            log.info("planning: job %d finished after cancellation; dropped", job.id)
            return
        self._plan_job = None
        dt = time.monotonic() - t0
        if job.refusal is not None:
            log.warning("planning: job %d refused: %s", job.id, job.refusal)
            self._autostart_pending = False
            self._feed(sm.PlanFailed(job.purpose, job.refusal))
        elif result.ok and result.plan is not None:
            self._pending_plans[job.purpose] = result.plan
            n = len(result.plan.waypoints_m)
            log.info("planning: job %d %s in %.2f s, %d waypoints", job.id,
                     result.status.value, dt, n)
            self._feed(sm.PlanSucceeded(job.purpose, _join_detail(
                f"{n} waypoints in {dt:.2f} s", result.detail)))
            if self._autostart_pending and self.state.phase is Phase.PLANNED:
                self._autostart_pending = False
                why = self._start_problem()
                if why is not None:
                    log.warning("autostart refused: %s", why)
                    self._publish_event({"kind": "warning", "text": f"autostart: {why}"})
                else:
                    self._feed(sm.StartRequested("autostart"))
        else:
            log.warning("planning: job %d %s: %s", job.id, result.status.value, result.detail)
            self._autostart_pending = False
            self._feed(sm.PlanFailed(job.purpose, f"{result.status.value}: {result.detail}"))
            if job.purpose is PlanPurpose.RETURN and self.state.phase is Phase.FAILSAFE:
                # a failsafe return (a retrace before a landing lands at once instead)
                fault = self._return_fault
                fallback = self.monitor.policy.policy(fault).fallback
                self._feed(sm.FailsafeAct(CAUSE_OF[fault], sm.FailsafeAction(fallback.value),
                                          f"no return plan ({result.status.value}); "
                                          f"fallback {fallback.value}", retrace=False))

    def _fit_problem(self, plan: Plan) -> str | None:
        """Why ``plan`` does not fit the tether: min(the mission's tether.max_length, the
        vehicle's reel) with the sag margin (one sentence naming both lengths), or None."""
        mission, vehicle = self.mission, self.vehicle
        if mission is None or vehicle is None:
            return None
        return plan_fit_problem(plan, mission.max_tether_length_m, vehicle.reel_length_m(),
                                self._executor_config())

    def _start_problem(self) -> str | None:
        """Why ``start`` must not take off although the state machine would let it: the plan
        it flies does not fit the tether. None when it fits (or the machine refuses anyway)."""
        st = self.state
        if st.phase not in sm.ON_GROUND or st.phase is Phase.FAILED or st.planning is not None:
            return None
        plan = self.mission_plan if self.mission_plan is not None else self.plan
        return self._fit_problem(plan) if plan is not None else None

    def _cancel_planning(self) -> None:
        job = self._plan_job
        if job is not None:
            job.stop.set()
            self._plan_job = None
            log.info("planning: job %d cancelled", job.id)

    def _install_plan(self, purpose: PlanPurpose) -> None:
        plan = self._pending_plans.pop(purpose, None)
        if plan is None:
            raise RuntimeError(f"no finished {purpose.value} plan to install")
        start_stack = self._contacts() if purpose is not PlanPurpose.MISSION else None
        self.plan = plan
        self.plan_purpose = purpose
        if purpose is PlanPurpose.MISSION:
            self.mission_plan = plan
        self._install_core(plan, stack=start_stack, record=purpose is not PlanPurpose.RETURN)
        self._journal_plan(plan, purpose)

    def _journal_plan(self, plan: Plan, purpose: PlanPurpose) -> None:
        rec = PlanRecord(
            purpose=purpose.value,
            waypoints_m=tuple(_pt(w) for w in plan.waypoints_m),
            contact_stacks=tuple(tuple(_pt(c) for c in s) for s in plan.contact_stacks),
            goal_indices=tuple(int(i) for i in plan.goal_indices),
        )
        self._journal_submit(self.journal.write_plan, rec)

    def _install_core(self, plan: Plan | None, *, stack: tuple[Point, ...] | None = None,
                      index: int = 0, record: bool = True) -> None:
        """Make ``plan`` the executor's, from waypoint ``index`` with the contact ``stack``;
        ``record``: its reached waypoints count as flown (not so for the return itself)."""
        if plan is None:
            self.core = None
            return
        edges = None
        mission = self.mission
        if mission is not None and mission.obstacles.boxes:
            from planners.grid import box_edges  # the edge list, for contact correction

            edges = box_edges(mission.obstacles.boxes)
        core = ExecutorCore(plan, self._executor_config(), edges_m=edges)
        if stack is not None or index:
            core.resume_at(index, stack)
        self._note_flown()
        if record:
            self._flown_seg = _Segment(plan, core.index)
        self.core = core

    def _executor_config(self) -> ExecutorConfig:
        """The executor's parameters for the loaded mission: its acceptance radius (also for
        goto and return plans)."""
        mission = self.mission
        if mission is None:
            return self.executor_config
        return replace(self.executor_config, acceptance_radius_m=mission.acceptance_radius_m,
                       final_acceptance_radius_m=mission.acceptance_radius_m)

    # ================================================================ journal

    def _read_journal(self) -> tuple[Mission, Plan | None, PlanPurpose, Progress] | None:
        """The journaled mission, plan (and what it was for) and progress; None: start fresh."""
        rec = self.journal.read_mission()
        progress = self.journal.read_progress()
        if rec is None or progress is None or not progress.has_mission:
            return None
        try:
            mission = load_mission_text(rec.text, rec.base_dir, rec.source)
        except InputError as exc:
            log.error("journal: mission %s no longer loads (%s); starting fresh", rec.source, exc)
            return None
        self.mission_rec = rec
        plan_rec = self.journal.read_plan() if progress.has_plan else None
        plan = None
        purpose = PlanPurpose.MISSION
        if plan_rec is not None and plan_rec.waypoints_m:
            with contextlib.suppress(ValueError):
                purpose = PlanPurpose(plan_rec.purpose)
            plan = Plan(
                waypoints_m=np.asarray(plan_rec.waypoints_m, dtype=np.float64),
                contact_stacks=plan_rec.contact_stacks,
                goal_indices=plan_rec.goal_indices,
            )
        return mission, plan, purpose, progress

    def _restore(self, mission: Mission, plan: Plan | None, purpose: PlanPurpose,
                 progress: Progress) -> None:
        self._progress = progress
        self._progress_seq = progress.seq
        airborne = Phase(progress.phase) in sm.AIRBORNE
        if plan is not None and not airborne and purpose is not PlanPurpose.MISSION:
            plan = None  # a goto plan starts mid-air: on the ground the mission needs a plan
        if plan is not None:
            self.plan = plan
            self.plan_purpose = purpose
            if purpose is PlanPurpose.MISSION:
                self.mission_plan = plan
            stack = progress.contact_points or None
            if airborne:
                flown = self.journal.read_flown()
                if flown is not None:
                    for p, st in zip(flown.waypoints_m, flown.contact_stacks, strict=False):
                        self._add_flown(p, st)
                    self._flown_journaled = len(self._flown_pts)
            self._install_core(plan, stack=stack, index=progress.waypoint_index,
                               record=purpose is not PlanPurpose.RETURN)
        log.info("journal: restored %s mission %s at waypoint %d/%d, %d contact(s): %s",
                 progress.phase, mission.name, progress.waypoint_index, progress.waypoint_count,
                 max(0, len(progress.contact_points) - 1),
                 " ".join(fmt_point(c) for c in progress.contact_points))
        self._feed(sm.Restored(Phase(progress.phase), True, plan is not None,
                               f"restored from journal (was {progress.phase})"))

    def _journal_mission(self) -> None:
        self._journal_submit(self.journal.write_mission, self.mission_rec)
        self._journal_submit(self.journal.write_plan, None)
        self._write_progress(force=True)

    def _write_progress(self, *, force: bool = False) -> None:
        core = self.core
        p = Progress(
            phase=self.state.phase.value,
            waypoint_index=core.index if core else 0,
            waypoint_count=len(core.waypoints) if core else 0,
            contact_points=self._contacts(),
            position_m=self._position_or_none(),
            has_mission=self.state.has_mission,
            has_plan=self.state.has_plan,
            seq=self._progress_seq,
        )
        if not force and p.same_content(self._progress):
            return
        self._progress_seq += 1
        p = replace(p, seq=self._progress_seq)
        self._progress = p
        self._journal_submit(self.journal.write_progress, p)

    def _journal_submit(self, fn: Callable[..., None], *args: Any) -> None:
        def run() -> None:
            try:
                fn(*args)
            except OSError as exc:
                log.error("journal: write to %s failed: %s", self.journal.dir, exc)

        try:
            self._journal_exec.submit(run)
        except RuntimeError:  # shut down: write synchronously (last progress at exit)
            run()

    # ================================================================ control loop

    async def _control_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.control_period_s
        next_t = loop.time()
        last_start: float | None = None
        while True:
            start = loop.time()
            try:
                await self._tick()
                self._consecutive_errors = 0
            except Exception as exc:
                self.stats.errors += 1
                self._consecutive_errors += 1
                if _worth_logging(self._consecutive_errors):  # 1, 2, 4, ... not 20 a second
                    log.exception("control: tick failed (%d in a row): %s",
                                  self._consecutive_errors, exc)
            end = loop.time()
            self.stats.ticks += 1
            if last_start is not None:
                self.stats.samples.append((self.stats.ticks, start - last_start, end - start))
            last_start = start
            self._pet_watchdog(end)
            next_t += period
            if next_t < end:  # overrun: skip the missed ticks instead of bursting
                self.stats.overruns += 1
                next_t = end + period
            await asyncio.sleep(next_t - loop.time())

    async def _tick(self) -> None:
        vehicle = self._vehicle()
        reading = vehicle.latest()
        now = time.monotonic()
        if reading is not None and reading.t_s != self._last_reading_t:
            self._last_reading_t = reading.t_s
            if not reading.health & (Health.STALE | Health.DROPOUT):
                self._last_reading_change = now
                self._fresh_seen = True
        if (reading is not None and reading.health & Health.COLLISION
                and self._collision is None and self.state.phase in sm.AIRBORNE):
            self._collision = await self._collision_sentence(vehicle)
        self._check_failsafes(reading, now)
        core = self.core
        if core is None:
            return
        flying = self.state.phase in (Phase.EXECUTING, Phase.RETURNING)
        if self.following and flying:
            steering = self._steering
            if steering is None or steering.vehicle is not vehicle:
                steering = self._steering = Steering(vehicle, core, self._vehicle_call,
                                                     motion_eps=_MOTION_EPS)
            steering.core = core
            cmd = await steering.step(reading, vehicle.clock())
            self._commanding = steering.commanding
            for ev in cmd.events:
                self._executor_event(ev.kind, ev.detail, ev.waypoint_index)
        else:
            self._commanding = False
            if reading is not None and _usable(reading):
                core.observe(reading)
        self._note_flown()
        self._write_progress()
        self._send_status()

    def _executor_event(self, kind: str, detail: str, index: int) -> None:
        if kind in ("push", "pop"):
            self._publish_event({"kind": "contact", "action": kind, "detail": detail,
                                 "waypoint_index": index,
                                 "contacts": [list(c) for c in self._contacts()]})
            log.info("contact: %s at waypoint %d: %s", kind, index, detail)
        elif kind == "completed":
            then_land = self.cfg.failsafe.on_complete is sm.FailsafeAction.LAND
            self._feed(sm.MissionComplete(then_land=then_land))
        elif kind == "timeout":
            self._feed(sm.VehicleFailed(f"executor: {detail}"))
        elif kind in ("hold", "resume"):
            self._publish_event({"kind": "warning", "text": f"executor {kind}: {detail}"})

    def _vehicle_clock(self) -> float:
        return self._vehicle().clock()

    # ================================================================ failsafes

    def _check_failsafes(self, reading: TetherReading | None, now: float) -> None:
        """One step of the failsafe monitor (``missiond.failsafe``) on what the daemon knows,
        then its decisions carried out in order. Times on the monotonic clock: a reading
        counts as fresh when its time stamp changes (whatever clock the backend stamps with)."""
        if self._link_lost_at is not None and self._last_reading_change > self._link_lost_at:
            self._link_lost_at = None  # fresh readings again after a LinkLost
        mission = self.mission
        core = self.core
        seen = (replace(reading, t_s=self._last_reading_change)
                if reading is not None and self._fresh_seen else None)
        if seen is not None and core is not None and "stuck" in core.snapshot().health:
            # the executor's verdict: it stops commanding motion (a quiet hold) once readings
            # freeze, so the monitor's frozen-while-moving check alone would never fire
            seen = replace(seen, health=seen.health | Health.STUCK)
        executing = self.state.phase is Phase.EXECUTING and self.following
        obs = Observation(
            airborne=self.state.phase in sm.AIRBORNE,
            reading=seen,
            commanding_motion=self._commanding,
            vehicle_link_ok=self._link_lost_at is None,
            ground_robot_alive=self._ground_alive,
            max_tether_length_m=mission.max_tether_length_m if mission else math.inf,
            contact_disagreement_m=self._contact_disagreement_m(now),
            executing=executing,
            waypoint_index=core.index if core is not None else -1,
            collision=self._collision,
        )
        for d in self.monitor.update(obs, now):
            self._decide(d)

    def _contact_disagreement_m(self, now: float) -> float:
        """How much of the estimated tether (reel -> contacts -> UAV) cuts through obstacles
        (``tether_penetration_m``): a contact that slipped, or formed unnoticed. While the
        tether wraps an edge the estimate lags the push of the new contact by a few tenths
        of a second (0.52 m measured on the studio shaft), so a penetration only counts once
        it has lasted ``_SLIP_PERSIST_S``. Zero while nothing is flown."""
        core, mission = self.core, self.mission
        pos = self._position_or_none()
        if core is None or mission is None or pos is None or (
            self.state.phase not in sm.AIRBORNE
        ):
            self._penetrating_since = None
            return 0.0
        depth = tether_penetration_m(mission.obstacles, core.stack, pos)
        if depth <= self.monitor.policy.contact_slip_m:
            self._penetrating_since = None
            return 0.0
        if self._penetrating_since is None:
            self._penetrating_since = now
        return depth if now - self._penetrating_since >= _SLIP_PERSIST_S else 0.0

    def _decide(self, d: Decision) -> None:
        """Carry out one failsafe decision through the state machine."""
        cause = CAUSE_OF[d.fault]
        body = d.to_dict()
        del body["t"]  # the monitor's clock is monotonic; the event carries Unix time
        self._publish_event({"kind": "failsafe", **body})
        log_fn = log.info if d.kind in (DecisionKind.CLEARED, DecisionKind.WARN) else log.warning
        log_fn("failsafe: %s %s (%s): %s", d.fault.value, d.kind.value, d.action.value, d.detail)
        match d.kind:
            case DecisionKind.DETECTED:
                self._feed(sm.FailsafeTriggered(cause, sm.FailsafeAction.HOLD, d.detail))
            case DecisionKind.ACT:
                if d.action is Action.RETURN:
                    self._return_fault = d.fault
                if d.fault is Fault.COLLISION:
                    self._publish_event({"kind": "collision", "detail": d.detail})
                self._feed(sm.FailsafeAct(cause, sm.FailsafeAction(d.action.value), d.detail))
            case DecisionKind.CLEARED:
                self._feed(sm.FailsafeCleared(cause, d.detail))
            case DecisionKind.OVERRIDDEN:
                self._feed(sm.FailsafeOverridden(cause, d.detail))
            case DecisionKind.WARN:
                self._feed(sm.FailsafeTriggered(cause, sm.FailsafeAction.WARN, d.detail))

    def _on_ground_link(self, alive: bool) -> None:
        key = self.cfg.ground_token_key
        if alive:
            self._ground_seen = True
            self._ground_alive = True
            log.info("ground link: token %s present", key)
        elif self._ground_seen:
            self._ground_alive = False
            log.warning("ground link: token %s gone", key)

    # ================================================================ flown path, return

    def _note_flown(self) -> None:
        """Extend the flown path by the waypoints the executor reached since the last call
        (in the control tick: only the new ones are converted); journal it when it grew."""
        core, seg = self.core, self._flown_seg
        if core is None or seg is None or seg.plan is not core.plan:
            return
        if core.index <= seg.reached and self._flown_journaled >= 0:
            return  # nothing new reached: the common case, every tick
        plan = seg.plan
        for i in range(seg.reached, min(core.index, len(plan.waypoints_m))):
            self._add_flown(_pt(plan.waypoints_m[i]),
                            tuple(_pt(c) for c in plan.contact_stacks[i]))
        seg.reached = max(seg.reached, core.index)
        if len(self._flown_pts) != self._flown_journaled:
            self._flown_journaled = len(self._flown_pts)
            self._journal_submit(self.journal.write_flown, self._flown_record())

    def _add_flown(self, p: Point, stack: tuple[Point, ...]) -> None:
        if self._flown_pts and self._flown_pts[-1] == p and self._flown_stacks[-1] == stack:
            return  # a goto plan starts where the vehicle was
        self._flown_pts.append(p)
        self._flown_stacks.append(stack)

    def flown_path(self) -> tuple[np.ndarray, tuple[tuple[Point, ...], ...]]:
        """The waypoints reached on this flight, in order, and their contact stacks (reel
        first): the journaled part from before a restart, then each installed plan's."""
        pts = np.asarray(self._flown_pts, dtype=np.float64).reshape(-1, 3)
        return pts, tuple(self._flown_stacks)

    def _flown_record(self) -> PlanRecord:
        return PlanRecord(purpose="flown", waypoints_m=tuple(self._flown_pts),
                          contact_stacks=tuple(self._flown_stacks))

    def _return_problem(self, mission: Mission) -> ReturnProblem:
        """The tether-aware return from here (planners.retrace): the flown path backwards with
        its outbound stacks, then down to the reel. The tether limit is what is paid out now
        (plus slack) when that is more: a return only winds in."""
        pts, stacks = self.flown_path()
        reading = self._vehicle().latest()
        paid_out = reading.tether_length_m if reading is not None and _usable(reading) else 0.0
        return ReturnProblem(
            obstacles=mission.obstacles,
            tether_origin_m=mission.tether_origin_m,
            max_tether_length_m=max(mission.max_tether_length_m,
                                    paid_out + _RETURN_LENGTH_SLACK_M),
            vehicle_radius_m=mission.vehicle_radius_m,
            flown_waypoints_m=pts,
            flown_stacks=stacks,
            position_m=self._position(),
            contacts_m=self._contacts(),
            waypoint_spacing_m=mission.planner.waypoint_spacing_m,
        )

    # ================================================================ telemetry, status

    async def _telemetry_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.cfg.telemetry_rate_hz
        next_t = loop.time()
        failures = 0
        while True:
            try:
                self.bus.publish_telemetry(self.telemetry())
                failures = 0
            except Exception as exc:
                failures += 1
                if _worth_logging(failures):
                    log.exception("telemetry: sample failed (%d in a row): %s", failures, exc)
            next_t += period
            now = loop.time()
            if next_t < now:
                next_t = now + period
            await asyncio.sleep(next_t - now)

    def telemetry(self) -> dict[str, Any]:
        """The telemetry sample (also the core of ``status``); JSON-ready, no NaN."""
        core = self.core
        reading = self.vehicle.latest() if self.vehicle is not None else None
        rd = ({"r": reading.tether_length_m, "elevation": reading.elevation_rad,
               "azimuth": reading.azimuth_rad} if reading is not None else None)
        contacts = self._contacts()
        pos = self._position_or_none()
        if core is not None:
            snap = core.snapshot()
            sp: dict[str, Any] | None = dict(snap.setpoint) if self.following else None
            wi, wc = snap.waypoint_index, snap.waypoint_count
            xt = snap.cross_track_m if pos is not None else None
            health = [h for h in snap.health if h != "ok"]
            executor_state = snap.state
        else:
            sp, wi, wc, xt, health, executor_state = None, 0, 0, None, [], None
            if pos is not None and self.plan is not None:
                xt = cross_track_m(np.asarray(pos), self.plan.waypoints_m)
        if reading is not None:
            health += [m.name.lower() for m in Health
                       if m.value and m.name and (reading.health & m) == m
                       and m.name.lower() not in health]
        health += [CAUSE_OF[f].value for f in self.monitor.active
                   if CAUSE_OF[f].value not in health]
        if self._collision is not None and "collision" not in health:
            health.append("collision")  # terminal: stays until a new mission or plan
        if sp is None and rd is not None:
            sp = dict(rd) if self.state.phase in sm.AIRBORNE else None
        return _finite({
            "t": time.time(),
            "id": self.cfg.id,
            "state": self.state.phase.value,
            "reason": self.state.reason,
            "waypoint_index": wi,
            "waypoint_count": wc,
            "position": list(pos) if pos is not None else None,
            "setpoint": sp,
            "reading": rd,
            "contacts": [list(c) for c in contacts],
            "static_length": static_tether_length_m(contacts),
            "cross_track": xt,
            "health": health or ["ok"],
            "planning": self.state.planning.value if self.state.planning else None,
            "failsafe": sorted(c.value for c in self.state.failsafe_causes),
            "executor": executor_state,
            "vehicle_phase": self.vehicle.phase().value if self.vehicle is not None else None,
        })

    def status(self, *, loop_since_tick: int = 0) -> dict[str, Any]:
        body = self.telemetry()
        m = self.mission
        body["mission"] = None if m is None else {
            "name": m.name, "source": m.source, "map": m.obstacles.name,
            "tether_origin": list(m.tether_origin_m), "max_tether_length": m.max_tether_length_m,
            "acceptance_radius": m.acceptance_radius_m,
            "start": list(m.start_m), "goals": [list(g) for g in m.goals_m],
            "bounds": [list(map(float, m.obstacles.origin_m)),
                       list(map(float, m.obstacles.max_m))],
        }
        body["plan"] = None if self.plan is None else {
            "purpose": self.plan_purpose.value if self.plan_purpose else None,
            "waypoint_count": len(self.plan.waypoints_m),
            "goal_indices": list(self.plan.goal_indices),
            "max_contact_depth": self.plan.max_contact_depth(),
        }
        body["reel_length"] = self.vehicle.reel_length_m() if self.vehicle is not None else None
        body["has_mission"] = self.state.has_mission
        body["has_plan"] = self.state.has_plan
        body["loop"] = self.stats.summary(self.control_period_s, loop_since_tick)
        body["telemetry_dropped"] = self.bus.dropped_telemetry
        body["journal_seq"] = self._progress_seq
        return _finite(body)

    def _status_line(self) -> str:
        s = self.state
        parts = [s.phase.value]
        if self.mission is not None:
            parts.append(f"mission {self.mission.name}")
        if self.core is not None:
            parts.append(f"waypoint {self.core.index}/{len(self.core.waypoints)}")
            parts.append(f"contacts {len(self.core.stack) - 1}")
        if s.planning:
            parts.append(f"planning {s.planning.value}")
        if s.failsafe_causes:
            parts.append("failsafe " + ",".join(sorted(c.value for c in s.failsafe_causes)))
        return ", ".join(parts)

    def _send_status(self, *, force: bool = False) -> None:
        if not self.notifier.enabled:
            return
        now = time.monotonic()
        if not force and now - self._last_status_sent < 1.0:
            return
        text = self._status_line()
        if text != self._status_text or force:
            self._status_text = text
            self._last_status_sent = now
            self.notifier.status(text)

    def _pet_watchdog(self, now: float) -> None:
        """Called by the control loop after each tick: WATCHDOG=1 when due and healthy, so a
        stuck or failing loop (or a blocked event loop) stops the pings and systemd restarts
        the service."""
        if self._watchdog_period_s is None or now < self._watchdog_due:
            return
        self._watchdog_due = now + self._watchdog_period_s
        if self._consecutive_errors < _MAX_TICK_ERRORS:
            self.notifier.watchdog()
        else:
            log.error("watchdog: control loop failing (%d ticks in a row); not petting",
                      self._consecutive_errors)

    # ================================================================ geometry

    def _contacts(self) -> tuple[Point, ...]:
        if self.core is not None:
            return tuple(_pt(c) for c in self.core.stack)
        if self._progress.contact_points:
            return self._progress.contact_points
        if self.mission is not None:
            return (self.mission.tether_origin_m,)
        return ()

    def _position_or_none(self) -> Point | None:
        core = self.core
        reading = self.vehicle.latest() if self.vehicle is not None else None
        if core is not None:
            pos = core.position_m  # None until the core has seen a reading
            if pos is not None:
                return pos
            if reading is None:
                return None
        if reading is None or not _usable(reading):
            return None
        contacts = self._contacts()
        if not contacts:
            return None
        p = cartesian_from_tether(reading.tether_length_m, reading.elevation_rad,
                                  reading.azimuth_rad, contacts[-1],
                                  static_tether_length_m(contacts))
        return _pt(p)

    def _position(self) -> Point:
        p = self._position_or_none()
        if p is None:
            raise InputError("no position estimate yet (no tether reading)")
        return p

    # ================================================================ commands

    def _on_command(self, cmd: Command) -> None:
        """Called on the loop by the bus for every query; answers exactly once."""
        self._spawn(self._handle(cmd), f"cmd-{cmd.verb}"[:40])

    async def _handle(self, cmd: Command) -> None:
        try:
            if not self._ready.is_set():  # queries that arrive during start-up wait for it
                try:
                    async with asyncio.timeout(_STARTUP_WAIT_S):
                        await self._ready.wait()
                except TimeoutError:
                    body = error(f"{cmd.verb}: daemon still starting up; retry")
                    body.setdefault("state", self.state.phase.value)
                    self.bus.reply(cmd, body)
                    return
            body = await self._dispatch(cmd)
        except InputError as exc:
            body = error(str(exc))
        except Exception as exc:  # a bug: answer, log, keep running
            log.exception("cmd %s: internal error", cmd.verb)
            body = error(f"internal error: {type(exc).__name__}: {exc}")
        body.setdefault("state", self.state.phase.value)
        self.bus.reply(cmd, body)

    async def _dispatch(self, cmd: Command) -> dict[str, Any]:
        verb = cmd.verb
        if verb not in VERBS:
            return error(f"unknown verb '{_short(verb)}'; expected one of {', '.join(VERBS)}")
        try:
            args = cmd.args()
        except ValueError as exc:
            return error(f"{verb}: {exc}")
        allowed = {"status": ("loop_since_tick",), "load": ("path", "yaml"), "plan": ("wait_s",),
                   "start": (), "pause": (), "resume": (), "abort": (), "land": ("emergency",),
                   "goto": ("target", "wait_s"), "override": ("fault", "action")}[verb]
        for k in args:
            if k not in allowed:
                what = ", ".join(allowed) if allowed else "no arguments"
                return error(f"{verb}: unknown argument '{_short(str(k))}'; expected {what}")
        reason = f"{verb} command"
        if verb == "status":
            since = args.get("loop_since_tick", 0)
            if isinstance(since, bool) or not isinstance(since, int) or since < 0:
                return error(f"status: loop_since_tick: expected a tick number >= 0, "
                             f"got {_kind(since)}")
            return ok(**self.status(loop_since_tick=since))
        if verb == "load":
            return await self._cmd_load(args)
        if verb == "plan":
            return await self._cmd_plan(args)
        if verb == "goto":
            return await self._cmd_goto(args)
        if verb == "override":
            return self._cmd_override(args)
        emergency = args.get("emergency", False)
        if not isinstance(emergency, bool):
            return error(f"land: emergency: expected true or false, got {_kind(emergency)}")
        events: dict[str, sm.Event] = {
            "start": sm.StartRequested(reason),
            "pause": sm.PauseRequested(reason),
            "resume": sm.ResumeRequested(reason),
            "abort": sm.AbortRequested(reason),
            "land": sm.LandRequested(reason, emergency=emergency),
        }
        event = events[verb]
        if verb in _LIMITED:
            refused = self._rate_limited(verb)
            if refused is not None:
                return refused
        if verb == "start":
            why = self._start_problem()
            if why is not None:
                return error(f"start: {why}")
        return self._answer(verb, self._feed(event))

    def _rate_limited(self, verb: str) -> dict[str, Any] | None:
        """The refusal when ``verb`` is over its rate, else None (and a token is taken).
        Called right before a command takes effect, after its arguments were checked, so a
        malformed command is answered with what is wrong with it."""
        rd = self.ratelimit.check(verb, time.monotonic())
        if rd.allowed:
            return None
        return error(f"{verb}: {rd.detail}", retry_after_s=round(rd.retry_after_s, 3))

    def _answer(self, verb: str, effects: tuple[sm.Effect, ...], **extra: Any) -> dict[str, Any]:
        refused = _refusal(verb, effects)
        return refused if refused is not None else ok(reason=self.state.reason, **extra)

    async def _cmd_load(self, args: dict[str, Any]) -> dict[str, Any]:
        if ("path" in args) == ("yaml" in args):
            return error("load: expected exactly one of {\"path\": FILE} or {\"yaml\": TEXT}")
        if self.state.phase not in sm.ON_GROUND:
            return error(f"load: cannot load a mission while {self.state.phase.value}; land first")
        base = self.cfg.missions_dir or str(Path.cwd())
        # a load reads files on the command's behalf: only inside the mission directory and
        # the bundled configs (a map named by a mission too), never echoing what it read
        allowed = self.load_dirs()
        try:
            if "path" in args:
                path = args["path"]
                if not isinstance(path, str) or not path:
                    return error(f"load: path: expected a file name string, got {_kind(path)}")
                full = path if Path(path).is_absolute() else str(Path(base) / path)
                mission = await asyncio.to_thread(partial(load_mission, full,
                                                          allowed_dirs=allowed))
                rec = MissionRecord(mission.name, mission.source, mission.text,
                                    str(Path(full).parent))
            else:
                text = args["yaml"]
                if not isinstance(text, str) or not text.strip():
                    return error(f"load: yaml: expected mission YAML text, got {_kind(text)}")
                mission = await asyncio.to_thread(partial(
                    load_mission_text, text, base, "<load yaml>", allowed_dirs=allowed))
                rec = MissionRecord(mission.name, mission.source, mission.text, base)
        except InputError as exc:
            return error(_redact(str(exc)))
        if self.state.phase not in sm.ON_GROUND:  # a start may have won the race meanwhile
            return error(f"load: cannot load a mission while {self.state.phase.value}; "
                         "land first")
        refused = self._rate_limited("load")
        if refused is not None:
            return refused
        if self.cfg.vehicle.backend == "sim" and (
            self._sim_key_for(mission) != self._sim_key or self._collided()
        ):
            await self._rebuild_sim(mission)
        effects = self._feed(sm.MissionLoaded(mission.name, "load command"))
        refused = _refusal("load", effects)
        if refused is not None:
            return refused
        self.mission = mission
        self.mission_rec = rec
        self.plan = None
        self.mission_plan = None
        self.core = None
        self._pending_plans.clear()
        self._journal_mission()
        return ok(reason=self.state.reason, mission=mission.name,
                  goals=[list(g) for g in mission.goals_m])

    def load_dirs(self) -> tuple[str, ...]:
        """Directories ``load`` may read mission and map files from: ``missions_dir`` (the
        working directory when unset) and the bundled configs."""
        return (self.cfg.missions_dir or str(Path.cwd()), str(data_dir()))

    def _sim_key_for(self, mission: Mission) -> tuple[Any, ...]:
        """What the simulated world is built from: the map, where the reel is and how much
        it holds (the mission's tether.max_length unless vehicle.reel_length_m or the sim
        settings name one) and the vehicle radius."""
        v = self.cfg.vehicle
        reel = (v.reel_length_m if v.reel_length_m is not None
                else v.settings.get("reel_length_m", mission.max_tether_length_m))
        return (mission.obstacles.digest(), tuple(mission.tether_origin_m), reel,
                mission.vehicle_radius_m)

    def _collided(self) -> bool:
        """The vehicle collided (its sentence, or the flag on its newest reading)."""
        reading = self.vehicle.latest() if self.vehicle is not None else None
        return self._collision is not None or (
            reading is not None and bool(reading.health & Health.COLLISION))

    async def _rebuild_sim(self, mission: Mission) -> None:
        # the simulated world is built from the mission (map, reel, vehicle radius): another
        # one needs a new world, and so does a vehicle that collided (terminal)
        old = self._vehicle()
        new = self._make_vehicle(mission, None)
        await new.connect(timeout_s=self.cfg.vehicle.connect_timeout_s)
        self.vehicle = new
        await old.close()
        log.info("vehicle: simulated world rebuilt for map %s", mission.obstacles.name)

    async def _cmd_plan(self, args: dict[str, Any]) -> dict[str, Any]:
        wait_s = self._wait_arg(args)
        refused = self._rate_limited("plan")
        if refused is not None:
            return refused
        mission = self.mission
        if (self.cfg.vehicle.backend == "sim" and mission is not None
                and (self.state.phase is Phase.FAILED or self._collided())):
            await self._rebuild_sim(mission)  # the collided simulated vehicle, set up anew
        effects = self._feed(sm.PlanRequested("plan command"))
        refused = _refusal("plan", effects)
        if refused is not None:
            return refused
        return await self._await_plan("plan", wait_s)

    async def _cmd_goto(self, args: dict[str, Any]) -> dict[str, Any]:
        wait_s = self._wait_arg(args)
        if "target" not in args:
            return error("goto: missing target; expected {\"target\": [x, y, z]} in metres")
        target = _point_arg(args["target"], "goto: target")
        mission = self.mission
        if mission is None:
            return error("goto: no mission loaded (the map is needed to check the target)")
        inflated = await asyncio.to_thread(self.inflated_map, mission)
        why = target_problem(mission.obstacles, target, tether_origin_m=mission.tether_origin_m,
                             max_tether_length_m=mission.max_tether_length_m, inflated=inflated)
        if why:
            return error(f"goto: {why}")
        if self.state.phase in (Phase.EXECUTING, Phase.PAUSED) and (
            self._position_or_none() is None
        ):
            return error("goto: no position estimate yet (no tether reading)")
        refused = self._rate_limited("goto")
        if refused is not None:
            return refused
        effects = self._feed(sm.GotoRequested(target, "goto command"))
        refused = _refusal("goto", effects)
        if refused is not None:
            return refused
        return await self._await_plan("goto", wait_s, target=list(target))

    def inflated_map(self, mission: Mission) -> OccupancyGrid:
        """The mission's map inflated by its vehicle radius (UAV-free voxels), computed once
        per mission. Any thread (the tuple swap is atomic)."""
        cached = self._inflated
        if cached is not None and cached[0] is mission:
            return cached[1]
        grid = inflate(mission.obstacles, mission.vehicle_radius_m)
        self._inflated = (mission, grid)
        return grid

    def _cmd_override(self, args: dict[str, Any]) -> dict[str, Any]:
        """The operator's choice for an active fault (``FailsafeMonitor.override``):
        ``continue`` suppresses it for this episode (during its delay the mission goes on),
        ``hold`` / ``return`` / ``land`` carry that out now instead of the configured action."""
        name = args.get("fault")
        if not isinstance(name, str) or name not in FAULT_OF:
            return error(f"override: fault: expected one of {', '.join(f.value for f in Fault)}, "
                         f"got {_kind(name)}")
        action = args.get("action", "continue")
        if not isinstance(action, str) or action not in OVERRIDE_ACTIONS:
            return error(f"override: action: expected one of {', '.join(OVERRIDE_ACTIONS)}, "
                         f"got {_kind(action)}")
        if self.state.phase not in sm.AIRBORNE:
            return error(f"override: nothing to override while {self.state.phase.value}")
        chosen = None if action == "continue" else Action(action)
        decisions = self.monitor.override(FAULT_OF[name], time.monotonic(), chosen)
        for d in decisions:
            self._decide(d)
        return ok(reason=self.state.reason, decisions=[d.to_dict() for d in decisions])

    def _wait_arg(self, args: dict[str, Any]) -> float:
        w = args.get("wait_s", self.cfg.plan_reply_wait_s)
        if isinstance(w, bool) or not isinstance(w, int | float) or not 0 <= w <= 60:
            raise InputError(f"wait_s: expected seconds between 0 and 60, got {_kind(w)}")
        return float(w)

    async def _await_plan(self, verb: str, wait_s: float, **extra: Any) -> dict[str, Any]:
        job = self._plan_job
        if job is None:  # finished synchronously, which cannot happen, or cancelled
            return ok(reason=self.state.reason, planning=False, **extra)
        try:
            async with asyncio.timeout(wait_s):
                await job.done.wait()
        except TimeoutError:
            return ok(reason=self.state.reason, planning=True, job=job.id, **extra)
        res = job.result
        if job.refusal is not None:
            return error(f"{verb}: {job.refusal}", planning=False, **extra)
        if res is None or not res.ok:
            detail = f"{res.status.value}: {res.detail}" if res is not None else "no result"
            return error(f"{verb}: planning failed: {detail}", planning=False, **extra)
        n = len(res.plan.waypoints_m) if res.plan is not None else 0
        return ok(reason=self.state.reason, planning=False, waypoint_count=n, **extra)


# ==================================================================== helpers


def _plan_goto(mission: Mission, kwargs: dict[str, Any], fallback_m: Point | None,
               inflated: Callable[[], OccupancyGrid]) -> PlanResult:
    """Plan a goto from the current position. A position estimate outside the map (near the
    reel in a corner the estimate can lie up to 0.8 m past a wall) is replaced by the nearest
    UAV-free voxel centre to it clamped into the map, and the result's detail says so. If the
    start is still refused (a gust or sensor noise put the estimate inside the vehicle-radius
    margin of an obstacle), plan from the waypoint being flown to instead: it is valid by
    construction, holds the same contact stack, and is at most one waypoint spacing away.
    Runs in the planner thread."""
    from planners.plan import PlanStatus

    start = kwargs["start_m"]
    note = ""
    if not bool(mission.obstacles.contains(np.asarray(start, dtype=np.float64))):
        free = nearest_free_point(inflated(), start)
        if free is not None:
            note = (f"from the nearest free point {fmt_point(free)} m inside the map (the "
                    f"position estimate {fmt_point(start)} m lies outside it)")
            kwargs = {**kwargs, "start_m": free}
    result = plan_mission(mission, **kwargs)
    if note:
        result = replace(result, detail=_join_detail(result.detail, note))
    if result.status is not PlanStatus.INVALID_START or fallback_m is None:
        return result
    retry = plan_mission(mission, **{**kwargs, "start_m": fallback_m})
    if retry.ok:
        return replace(retry, detail=_join_detail(
            retry.detail, f"from the current waypoint {fmt_point(fallback_m)} m "
            f"({result.detail})"))
    return result


def planner_threads(cores: int) -> int:
    """Threads the daemon's planner may use: every core but one, which stays with the
    control loop (a 2-core ground station plans on one thread while it flies)."""
    return max(1, cores - 1)


def leave_a_core_to_the_loop() -> None:
    """Initializer of the planning thread: numba's thread count is per calling thread, so
    this bounds the planner's parallel kernels and leaves the rest of the process alone."""
    import os

    import numba

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    numba.set_num_threads(min(numba.get_num_threads(), planner_threads(cores or 1)))


def nearest_free_point(inflated: OccupancyGrid, p: Point) -> Point | None:
    """The centre of the UAV-free voxel of ``inflated`` nearest to ``p`` clamped into the
    map bounds (None when no voxel is free). Searches boxes of growing half-width around the
    clamped voxel; once one holds a free voxel at distance d, a box of half-width d settles
    the nearest."""
    g = inflated
    shape = np.asarray(g.shape)
    q = np.clip(np.asarray(p, dtype=np.float64), g.origin_m, g.max_m)
    idx = np.minimum(g.world_to_voxel(q), shape - 1)
    res = np.asarray(g.resolution_m, dtype=np.float64)

    def best_in(half: int) -> tuple[float, Point] | None:
        lo = np.maximum(idx - half, 0)
        hi = np.minimum(idx + half + 1, shape)
        free = np.argwhere(~g.occupied[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]) + lo
        if len(free) == 0:
            return None
        centres = g.origin_m + (free + 0.5) * res
        d = np.linalg.norm(centres - q, axis=1)
        k = int(np.argmin(d))
        return float(d[k]), _pt(centres[k])

    half = 0
    top = int(shape.max())
    while half <= top:
        found = best_in(half)
        if found is not None:
            reach = int(math.ceil(found[0] / float(res.min()))) + 1
            wider = best_in(max(half, reach))
            return wider[1] if wider is not None else found[1]
        half = max(1, half * 2)
    return None


def _refusal(verb: str, effects: tuple[sm.Effect, ...]) -> dict[str, Any] | None:
    """The error reply for the first Reject among ``effects``, else None."""
    for e in effects:
        if isinstance(e, sm.Reject):
            return error(f"{verb}: {e.reason}")
    return None


def _join_detail(a: str, b: str) -> str:
    return f"{a}; {b}" if a else b


def sm_status_unreachable() -> Any:
    from planners.plan import PlanStatus

    return PlanStatus.UNREACHABLE


def _worth_logging(n: int) -> bool:
    """Log the 1st, 2nd, 4th, 8th, ... failure in a row."""
    return n > 0 and n & (n - 1) == 0


def _pt(p: Any) -> Point:
    return (float(p[0]), float(p[1]), float(p[2]))


def _usable(r: TetherReading) -> bool:
    return math.isfinite(r.tether_length_m) and math.isfinite(r.elevation_rad) and math.isfinite(
        r.azimuth_rad)


def _point_arg(v: Any, what: str) -> Point:
    if (not isinstance(v, list) or len(v) != 3
            or any(isinstance(x, bool) or not isinstance(x, int | float) for x in v)):
        raise InputError(f"{what}: expected [x, y, z] in metres, got {_kind(v)}")
    p = (float(v[0]), float(v[1]), float(v[2]))
    if not all(math.isfinite(x) for x in p):
        raise InputError(f"{what}: expected finite numbers, got {_kind(v)}")
    return p


_GOT = re.compile(r"\bgot .*?(?=; |$)")


def _redact(message: str) -> str:
    """A loader error without the value it found: the value is the file's content (a load
    by path may name any file the daemon could read), the file, line and field stay."""
    return _GOT.sub("got a value not shown", message)


def _kind(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _short(s: str) -> str:
    if not s.isprintable():  # a line break in a key must not split the reply or the log line
        s = repr(s)
    return s if len(s) <= 40 else s[:37] + "..."


def _finite(obj: Any) -> Any:
    """Replace NaN and infinities by None (JSON has neither)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.floating):
        return _finite(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


# How long a thread running Python code (the planner's glue, Zenoh callbacks) keeps the GIL
# before the control loop may take it: Python's default 5 ms is a tenth of a 20 Hz period.
GIL_SWITCH_INTERVAL_S = 0.001


async def run_daemon(cfg: DaemonConfig, **kwargs: Any) -> int:
    """Entry for ``missiond run``: build the daemon and run it to a clean exit."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    return await Daemon(cfg, **kwargs).run()
