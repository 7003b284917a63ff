"""The missiond daemon: one asyncio process that owns the vehicle, the mission and the bus.

The composition root and the imperative shell around the pure parts: ``statemachine.step``
decides, ``Daemon.feed`` carries out its effects (plan in the planner thread, take off,
follow the plan with ``missiond.executor.core.ExecutorCore``, hold, land); the control tick reads
the vehicle, steps the failsafe monitor and steers; the parts it wires are the verbs
(``api``), the planner (``planning``), the flown path (``flown``), the monitor's inputs
(``senses``), the moving reel (``reel``: the ground robot's samples become the tether's
origin), telemetry and systemd (``telemetry``), the journal (``journal``) and, when
enabled, the ROS 2 node (``ros2_node``) on the bus's session.

Loop affinity: everything here runs on the one event loop, except the planner (a worker
thread polling a stop flag), the journal writes (a worker thread, in order) and the Zenoh
sends (the bus writer thread).

Restart safety: if the journal says the vehicle was airborne, the daemon comes back ``paused``
(holding) with the journaled plan, waypoint index and contact stack; it continues only on
``resume`` (or ``goto``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from hal.types import Health
from missiond.config import DaemonConfig
from missiond.daemon import events as evt
from missiond.daemon import lifecycle
from missiond.daemon import statemachine as sm
from missiond.daemon.actions import VehicleActions
from missiond.daemon.api import Api, ParsedRequest
from missiond.daemon.events import Phase, PlanPurpose
from missiond.daemon.failsafe import (
    Action,
    Decision,
    DecisionKind,
    FailsafeMonitor,
    Fault,
)
from missiond.daemon.flight import Flight, Point, plan_record, pt, usable
from missiond.daemon.flown import FlownPath
from missiond.daemon.journal import Journal, JournalWriter, MissionRecord, Progress
from missiond.daemon.lifecycle import (
    Life,
    Tasks,
    VehicleFactory,
    Vehicles,
    await_landing,
    closing,
)
from missiond.daemon.planning import PlanJob, Planner, join_detail
from missiond.daemon.reel import ReelFollower, scripted_robot
from missiond.daemon.restore import read_journal, vehicle_down_problem
from missiond.daemon.ros2_node import Ros2Node, open_node
from missiond.daemon.sdnotify import Notifier
from missiond.daemon.senses import Senses
from missiond.daemon.telemetry import (
    Events,
    LoopStats,
    Systemd,
    run_ticks,
    status_body,
    status_line,
    telemetry_loop,
    telemetry_sample,
)
from missiond.daemon.view import Viewing
from missiond.daemon.warmup import KernelWarmUp, warm_up
from missiond.executor.config import ExecutorConfig, plan_fit_problem
from missiond.executor.config import executor_config as named_executor_config
from missiond.executor.core import ExecutorCore
from missiond.executor.loop import Steering
from missiond.mission import Mission, default_mission_path, load_mission
from missiond.wire.daemon_bus import Command, DaemonBus
from missiond.wire.robot import ReelRobot
from planners.grid import box_edges
from planners.plan import Plan, PlanResult, fmt_point

log = logging.getLogger("missiond.daemon")

# rates below this (m/s, rad/s) do not count as commanded motion for stuck-sensor detection
_MOTION_EPS = 0.02
# How long a thread running Python code (the planner's glue, Zenoh callbacks) keeps the GIL
# before the control loop may take it: Python's default 5 ms is a tenth of a 20 Hz period.
GIL_SWITCH_INTERVAL_S = 0.001


def executor_config(cfg: DaemonConfig, mission: Mission | None = None) -> ExecutorConfig:
    """The executor's parameters: the control rate, the sag setting, the failsafe policy's
    stale, stuck and waypoint-timeout thresholds (one set for the executor and the monitor)
    and the loaded mission's acceptance radius (also for goto and return plans). With
    ``control.executor: lab``, the lab's executor as it flew the paper (its gains, control
    law and waypoint rules, no sag correction; ``missiond fly --executor lab``) at the
    daemon's control rate with the mission's acceptance radius, as ``fly`` flies it; the
    failsafe monitor keeps its own thresholds."""
    rate_hz = max(10.0, cfg.control_rate_hz)
    if cfg.executor == "lab":
        ex = named_executor_config("lab", control_rate_hz=rate_hz)
    else:
        ex = ExecutorConfig(control_rate_hz=rate_hz, sag_compensation=cfg.sag_compensation,
                            thresholds=cfg.failsafe.policy.thresholds)
    if mission is None:
        return ex
    return replace(ex, acceptance_radius_m=mission.acceptance_radius_m,
                   final_acceptance_radius_m=mission.acceptance_radius_m)


class Daemon:
    """One vehicle's mission controller. ``await Daemon(cfg).run()`` until SIGTERM/SIGINT."""

    def __init__(self, cfg: DaemonConfig, *, vehicle_factory: VehicleFactory | None = None,
                 notifier: Notifier | None = None) -> None:
        self.cfg = cfg
        self.flight = Flight()
        self.life = Life(autostart_pending=cfg.autostart)
        self.systemd = Systemd(notifier or Notifier())
        self.journal = JournalWriter(Journal(cfg.resolved_state_dir()))
        self.planner = Planner(cfg.planner_seed)
        self.monitor = FailsafeMonitor(cfg.failsafe.policy)
        self.senses = Senses(cfg.failsafe.policy, cfg.ground_token_key)
        self.flown = FlownPath()
        self.stats = LoopStats()
        self.tasks = Tasks()
        self.bus = DaemonBus(
            cfg.zenoh, cfg.id, on_command=self._on_command,
            ground_token_key=cfg.ground_token_key,
            on_ground_link=self.senses.ground_link, on_reel=self._on_reel,
        )
        self.events = Events(self.bus, lambda: self.flight.state.phase.value)
        self.actions = VehicleActions(
            cfg.vehicle, self.flight, Vehicles(cfg.vehicle, vehicle_factory), senses=self.senses,
            events=self.events, feed=self.feed, airborne=self._note_take_off_point)
        self.reel = ReelFollower(self.flight, self.planner, self.feed, self.tasks.spawn,
                                 self.actions.call, self.senses)
        self.view = Viewing()  # the ``view`` verb's target, viewpoint and camera
        self.api = Api(self, self.life.ready)
        self.kernels = KernelWarmUp(state="pending" if cfg.plan_warm_up else "off")
        self.ros2: Ros2Node | None = None  # with ros2.enabled, once the bus is open
        # the simulated world's scripted ground robot (a sim with a reel_path)
        self.robot: ReelRobot | None = None

    # ================================================================ lifecycle

    async def run(self) -> int:
        """Start up, serve until asked to stop, shut down per ``failsafe.on_sigterm``; every
        part set up is closed in reverse order, a failure to close logged."""
        loop = asyncio.get_running_loop()
        async with contextlib.AsyncExitStack() as stack:
            stack.callback(closing, "systemd notifier", self.systemd.notifier.close)
            stack.callback(closing, "bus", self.bus.close)
            stack.callback(closing, "ros2 node", self._close_ros2)  # before the bus's session
            stack.callback(closing, "planner", self.planner.close)
            stack.callback(closing, "journal lock", self.journal.journal.unlock)
            stack.callback(closing, "journal", self.journal.close)
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.add_signal_handler(sig, self.request_stop, sig.name)
                stack.callback(loop.remove_signal_handler, sig)
            stack.push_async_callback(self._close_vehicle)
            stack.callback(closing, "reel robot", self._close_robot)
            stack.callback(self._final_progress)
            stack.push_async_callback(self.tasks.cancel_all)
            await self._start_up()
            self.tasks.spawn(self._control_loop(), "control")
            sinks = [self.bus.publish_telemetry]
            if self.ros2 is not None:
                sinks.append(self.ros2.publish)
            self.tasks.spawn(telemetry_loop(sinks, self.telemetry, self.cfg.telemetry_rate_hz),
                             "telemetry")
            if self.cfg.plan_warm_up:
                self.tasks.spawn(warm_up(self.planner, self.kernels, self._on_the_ground),
                                 "kernel warm-up")
            self.life.ready.set()
            self.systemd.notifier.ready(self._status_line())
            log.info("ready: %s, state dir %s", self._status_line(), self.journal.journal.dir)
            if self.systemd.watchdog_period_s is not None:
                log.info("watchdog: WATCHDOG=1 every %.2f s from the control loop while healthy",
                         self.systemd.watchdog_period_s)
            if self.life.autostart_pending and self.flight.state.phase is Phase.LOADED:
                self.feed(evt.PlanRequested("autostart"))
            await self.life.stop.wait()
            await self._shut_down()
        log.info("stopped: %s", self.flight.state.phase.value)
        return 0

    def request_stop(self, reason: str = "stop requested") -> None:
        if not self.life.stop.is_set():
            log.info("stop: %s received; on_sigterm=%s", reason,
                     self.cfg.failsafe.on_sigterm.value)
            self.life.reason = reason
            self.life.stop.set()

    async def _start_up(self) -> None:
        journal = self.journal.journal
        journal.lock()  # one daemon per state dir (StateDirError names the holder)
        await asyncio.to_thread(journal.check_writable)  # else refuse: nothing could restore
        self.bus.open()
        self.ros2 = open_node(self.cfg, self.bus, self._on_ros2_call, lambda: self.flight.plan,
                              on_reel=self._on_reel)
        lifecycle.warn_if_unauthenticated(self.cfg)
        restored = read_journal(journal)
        for line in journal.problems:
            self.events.warning(line)
        mission = restored.mission if restored else None
        if restored is not None:
            self.flight.mission_rec = restored.rec
        if mission is None:
            path = self.cfg.mission or str(default_mission_path())
            mission = await asyncio.to_thread(load_mission, path)
            self.flight.mission_rec = MissionRecord(mission.name, mission.source, mission.text,
                                                    str(Path(mission.source).parent))
        self.flight.mission = mission
        progress = restored.progress if restored else None
        airborne = progress is not None and Phase(progress.phase) in evt.AIRBORNE
        resume_at = progress.position_m if airborne and progress is not None else None
        wraps = tuple(progress.contact_points[1:]) if resume_at is not None and progress else ()
        self.flight.vehicle = self.actions.vehicles.make(mission, resume_at, wraps)
        vehicle = self.flight.vehicle
        await vehicle.connect(timeout_s=self.cfg.vehicle.connect_timeout_s)
        log.info("vehicle: %s connected (%s)", self.cfg.vehicle.backend, vehicle.phase().value)
        self._start_robot()
        if restored:
            self._restore(restored.mission, restored.plan, restored.purpose, restored.progress)
            why = vehicle_down_problem(self.flight.state.phase, vehicle)
            if why is not None:
                log.warning("journal: resume and goto are %s", why)
        else:
            self.feed(evt.MissionLoaded(mission.name, "mission loaded at start-up"))
            self._journal_mission()

    async def _shut_down(self) -> None:
        action, phase = self.cfg.failsafe.on_sigterm, self.flight.state.phase
        reason = self.life.reason
        self.systemd.notifier.stopping(f"stopping ({reason}): {phase.value}, "
                                       f"on_sigterm={action.value}")
        landing = phase in evt.AIRBORNE and action is Action.LAND
        if not (landing and self.flight.state.planning is PlanPurpose.RETURN):
            self.planner.cancel()  # (a retrace being planned is what the landing waits for)
        if landing:
            if phase not in (Phase.LANDING, Phase.ABORTING):
                self.feed(evt.LandRequested(f"{reason}: landing before exit"))
            await await_landing(self.flight, self.feed, self.life.reason,
                                self.cfg.vehicle.land_timeout_s + 5.0)
        elif phase in evt.AIRBORNE:
            log.warning("stop: exiting while %s; vehicle holds (on_sigterm=hold), journal "
                        "resumes on restart", phase.value)
            await self.actions.call("hold", self.flight.connected().hold())

    def _final_progress(self) -> None:
        if self.life.ready.is_set():  # a failed start-up must not overwrite the journal it read
            closing("journal: final progress", self._write_progress, force=True)

    async def _close_vehicle(self) -> None:
        vehicle = self.flight.vehicle
        if vehicle is not None:
            try:
                await vehicle.close()
            except Exception as exc:
                log.warning("stop: vehicle.close() of %s failed: %s: %s",
                            self.cfg.vehicle.backend, type(exc).__name__, exc)

    # ================================================================ state machine

    def feed(self, event: evt.Event) -> tuple[evt.Effect, ...]:
        """Step the machine and carry out its effects; returns them (the caller reads Reject)."""
        flight = self.flight
        if isinstance(event, evt.ResumeRequested | evt.GotoRequested):
            why = self.resume_problem()
            if why is not None:
                return (evt.Reject(why),)
        self.view.on_event(self, event)
        before = flight.state
        contacts = max(0, len(flight.contacts()) - 1)
        if contacts != flight.state.contacts:  # the machine decides with the current stack
            flight.state, _ = sm.step(flight.state, evt.ContactsChanged(contacts))
        flight.state, effects = sm.step(flight.state, event)
        if before.phase is Phase.FAILED and flight.state.phase is not Phase.FAILED:
            flight.collision = None  # a new mission or plan: the collision is history
        for eff in effects:
            self._apply(eff)
        if flight.state != before:
            self._write_progress()
        return effects

    def _apply(self, eff: evt.Effect) -> None:
        flight = self.flight
        match eff:
            case evt.Announce(from_phase=a, to_phase=b, reason=reason):
                log.info("transition: %s -> %s: %s", a.value, b.value, reason)
                self.events.publish({"kind": "transition", "from": a.value, "to": b.value,
                                     "reason": reason})
                self.systemd.status(self._status_line, force=True)
            case evt.Warn(text=text):
                log.warning("mission: %s", text)
                self.events.warning(text)
            case evt.Info(text=text):
                log.info("mission: %s", text)
                self.events.publish({"kind": "info", "text": text})
            case evt.Reject():
                pass  # the command handler answers ok:false
            case evt.StartPlanning(purpose=purpose, target_m=target):
                job, fn = self.planner.job_for(purpose, target, flight, self.flown)
                log.info("planning: job %d (%s) started", job.id, purpose.value)
                self.tasks.spawn(self._planning(job, fn), f"plan-{job.id}")
            case evt.CancelPlanning():
                self.planner.cancel()
            case evt.TakeOff():
                if flight.mission_plan is not None and flight.plan is not flight.mission_plan:
                    flight.plan, flight.plan_purpose = flight.mission_plan, PlanPurpose.MISSION
                    self.journal.plan(plan_record(flight.plan, PlanPurpose.MISSION))
                self.flown.new_flight()
                self._install_core(flight.plan)
                flight.following = False
                self.tasks.action("take_off", self.actions.take_off())
            case evt.InstallPlan(purpose=purpose):
                self._install_plan(purpose)
            case evt.FollowPlan():
                flight.following = True
                if flight.steering is not None:
                    flight.steering.release()  # a new hold is sent again
            case evt.Hold():
                flight.following = False
                # held aloft on a reel that can move: kept here (``ReelFollower.station_keep``)
                flight.hold_point_m = flight.position_or_none()
                self.tasks.cancel_action()
                self.tasks.spawn(self.actions.call("hold", flight.connected().hold()), "hold")
            case evt.Land():
                flight.following = False
                self.tasks.action("land", self.actions.land())
            case evt.Replanned(cause=cause, detail=detail):
                self.events.publish({"kind": "replanned", "cause": cause, "detail": detail})
            case evt.ReelUnsafe(reason=reason):
                log.warning("reel: motion unsafe: %s", reason)
                self.events.publish({"kind": "reel_motion_unsafe", "reason": reason})

    # ================================================================ planning, plans

    async def _planning(self, job: PlanJob, fn: Callable[[], PlanResult]) -> None:
        if not await self.planner.run(job, fn, self._fit_problem):
            return
        result = job.result
        assert result is not None  # set by Planner.run
        if job.refusal is not None:
            log.warning("planning: job %d refused: %s", job.id, job.refusal)
            self.life.autostart_pending = False
            self.feed(evt.PlanFailed(job.purpose, job.refusal))
        elif result.ok and result.plan is not None:
            self.planner.finished[job.purpose] = result.plan
            n = len(result.plan.waypoints_m)
            log.info("planning: job %d %s in %.2f s, %d waypoints", job.id,
                     result.status.value, job.seconds, n)
            self.feed(evt.PlanSucceeded(job.purpose, join_detail(
                f"{n} waypoints in {job.seconds:.2f} s", result.detail)))
            if self.life.autostart_pending and self.flight.state.phase is Phase.PLANNED:
                self._autostart()
        else:
            log.warning("planning: job %d %s: %s", job.id, result.status.value, result.detail)
            self.life.autostart_pending = False
            self.feed(evt.PlanFailed(job.purpose, f"{result.status.value}: {result.detail}"))
            if job.purpose is PlanPurpose.RETURN and self.flight.state.phase is Phase.FAILSAFE:
                # a failsafe return (a retrace before a landing lands at once instead)
                fault = self.flight.return_fault
                fallback = self.monitor.policy.policy(fault).fallback
                self.feed(evt.FailsafeAct(fault, fallback,
                                         f"no return plan ({result.status.value}); "
                                         f"fallback {fallback.value}", retrace=False))

    def _autostart(self) -> None:
        self.life.autostart_pending = False
        why = self.start_problem()
        if why is not None:
            log.warning("autostart refused: %s", why)
            self.events.warning(f"autostart: {why}")
        else:
            self.feed(evt.StartRequested("autostart"))

    def _fit_problem(self, plan: Plan) -> str | None:
        """Why ``plan`` does not fit the tether: min(the mission's tether.max_length, the
        vehicle's reel) with the sag margin (one sentence naming both lengths), or None."""
        mission, vehicle = self.flight.mission, self.flight.vehicle
        if mission is None or vehicle is None:
            return None
        return plan_fit_problem(plan, mission.max_tether_length_m, vehicle.reel_length_m(),
                                self.executor_config())

    def start_problem(self) -> str | None:
        """Why ``start`` must not take off although the state machine would let it: the plan
        it flies does not fit the tether, or the journal cannot be written (a crash in flight
        would restore a stale state). None when it fits (or the machine refuses anyway)."""
        f = self.flight
        st = f.state
        if st.phase not in evt.ON_GROUND or st.phase is Phase.FAILED or st.planning is not None:
            return None
        journal_error = self.journal.error
        if journal_error is not None:
            return f"refused: {journal_error}"
        plan = f.mission_plan if f.mission_plan is not None else f.plan
        return self._fit_problem(plan) if plan is not None else None

    def resume_problem(self) -> str | None:
        """Why ``resume`` or ``goto`` must not fly on from an airborne state: the vehicle does
        not report airborne (a journal restored in flight while the vehicle is down). None
        when it does, or when the state is not airborne (the machine decides then)."""
        return vehicle_down_problem(self.flight.state.phase, self.flight.vehicle)

    def _install_plan(self, purpose: PlanPurpose) -> None:
        f = self.flight
        plan = self.planner.take(purpose)
        start_stack = f.contacts() if purpose is not PlanPurpose.MISSION else None
        f.plan, f.plan_purpose = plan, purpose
        if purpose is PlanPurpose.MISSION:
            f.mission_plan = plan
        self._install_core(plan, stack=start_stack, record=purpose is not PlanPurpose.RETURN)
        self.journal.plan(plan_record(plan, purpose))

    def _install_core(self, plan: Plan | None, *, stack: tuple[Point, ...] | None = None,
                      index: int = 0, record: bool = True) -> None:
        """Make ``plan`` the executor's, from waypoint ``index`` with the contact ``stack``;
        ``record``: its reached waypoints count as flown (not so for the return itself)."""
        f = self.flight
        if plan is None:
            f.core = None
            return
        mission = f.mission
        # the edge list, for contact correction
        edges = box_edges(mission.obstacles.boxes) if mission and mission.obstacles.boxes else None
        core = ExecutorCore(plan, self.executor_config(), edges_m=edges)
        if stack is not None or index:
            core.resume_at(index, stack)
        self.reel.start_there(core)  # a plan made before the reel's last move
        self._note_flown()
        if record:
            self.flown.follow(plan, core.index)
        f.core = core

    def executor_config(self) -> ExecutorConfig:
        return executor_config(self.cfg, self.flight.mission)

    def mission_loaded(self, mission: Mission, rec: MissionRecord) -> None:
        """``load`` succeeded: the new mission, no plan yet, journaled."""
        f = self.flight
        f.mission, f.mission_rec = mission, rec
        f.plan = f.mission_plan = None
        f.core = None
        self.planner.finished.clear()
        self._journal_mission()

    # ================================================================ journal

    def _restore(self, mission: Mission, plan: Plan | None, purpose: PlanPurpose,
                 progress: Progress) -> None:
        f = self.flight
        self.journal.last = f.journaled = progress
        airborne = Phase(progress.phase) in evt.AIRBORNE
        if plan is not None and not airborne and purpose is not PlanPurpose.MISSION:
            plan = None  # a goto plan starts mid-air: on the ground the mission needs a plan
        if plan is not None:
            f.plan, f.plan_purpose = plan, purpose
            if purpose is PlanPurpose.MISSION:
                f.mission_plan = plan
            if airborne:
                flown = self.journal.journal.read_flown()
                if flown is not None:
                    self.flown.restore(flown)
            self._install_core(plan, stack=progress.contact_points or None,
                               index=progress.waypoint_index,
                               record=purpose is not PlanPurpose.RETURN)
        log.info("journal: restored %s mission %s at waypoint %d/%d, %d contact(s): %s",
                 progress.phase, mission.name, progress.waypoint_index, progress.waypoint_count,
                 max(0, len(progress.contact_points) - 1),
                 " ".join(fmt_point(c) for c in progress.contact_points))
        self.feed(evt.Restored(Phase(progress.phase), True, plan is not None,
                              f"restored from journal (was {progress.phase})"))

    def _journal_mission(self) -> None:
        self.journal.mission(self.flight.mission_rec)
        self._write_progress(force=True)

    def _write_progress(self, *, force: bool = False) -> None:
        self.journal.progress(self.flight.progress(), force=force)
        self.flight.journaled = self.journal.last

    def _note_take_off_point(self) -> None:
        """The flown path starts where the take-off ended (``FlownPath.start_at``)."""
        pos, mission = self.flight.position_or_none(), self.flight.mission
        if pos is not None and mission is not None and self.flown.start_at(
                pos, pt(mission.tether_origin_m)):
            self.journal.flown(self.flown.record())

    def _note_flown(self) -> None:
        """Extend the flown path by the waypoints reached since the last call; journal it
        when it grew."""
        if self.flown.advance(self.flight.core):
            self.journal.flown(self.flown.record())

    # ================================================================ control loop

    async def _control_loop(self) -> None:
        await run_ticks(self._tick, self.control_period_s, self.stats,
                        self.systemd.pet_watchdog)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.cfg.control_rate_hz

    async def _tick(self) -> None:
        """One control step: read, watch (failsafes), steer, record."""
        f = self.flight
        vehicle = f.connected()
        reading = vehicle.latest()
        now = time.monotonic()
        self.senses.see(reading, now)
        journal_error = self.journal.error
        if journal_error is not None:
            self.journal.retry(now)
        if (reading is not None and reading.health & Health.COLLISION
                and f.collision is None and f.airborne):
            f.collision = await self.actions.collision_sentence(vehicle)
        obs = replace(self.senses.observation(f, now), journal_error=journal_error)
        for d in self.monitor.update(obs, now):
            self.decide(d)
        self.reel.tick(now)
        await self.view.tick(self, now)
        core = f.core
        if core is None:
            return
        if f.following and f.state.phase in (Phase.EXECUTING, Phase.RETURNING):
            steering = f.steering
            if steering is None or steering.vehicle is not vehicle:
                steering = f.steering = Steering(vehicle, core, self.actions.call,
                                                 motion_eps=_MOTION_EPS)
            steering.core = core
            cmd = await steering.step(reading, vehicle.clock())
            self.senses.commanding = steering.commanding
            for ev in cmd.events:
                self._executor_event(ev.kind, ev.detail, ev.waypoint_index)
        else:
            self.senses.commanding = False
            if reading is not None and usable(reading) and not await self.reel.station_keep(
                    core, reading, vehicle):
                core.observe(reading)
        self._note_flown()
        self._write_progress()
        self.systemd.status(self._status_line)

    def _executor_event(self, kind: str, detail: str, index: int) -> None:
        if kind in ("push", "pop"):
            self.events.publish({"kind": "contact", "action": kind, "detail": detail,
                                 "waypoint_index": index,
                                 "contacts": [list(c) for c in self.flight.contacts()]})
            log.info("contact: %s at waypoint %d: %s", kind, index, detail)
        elif kind == "completed":
            # a viewpoint reached holds: on_complete is about the mission's end
            then_land = self.cfg.failsafe.on_complete is Action.LAND and not self.view.active
            self.feed(evt.MissionComplete(then_land=then_land))
        elif kind == "timeout":
            self.feed(evt.VehicleFailed(f"executor: {detail}"))
        elif kind in ("hold", "resume"):
            self.events.warning(f"executor {kind}: {detail}")

    def decide(self, d: Decision) -> None:
        """Carry out one failsafe decision through the state machine."""
        body = d.to_dict()
        del body["t"]  # the monitor's clock is monotonic; the event carries Unix time
        self.events.publish({"kind": "failsafe", **body})
        log_fn = log.info if d.kind in (DecisionKind.CLEARED, DecisionKind.WARN) else log.warning
        log_fn("failsafe: %s %s (%s): %s", d.fault.value, d.kind.value, d.action.value, d.detail)
        match d.kind:
            case DecisionKind.DETECTED:
                self.feed(evt.FailsafeTriggered(d.fault, Action.HOLD, d.detail))
            case DecisionKind.ACT:
                if d.action is Action.RETURN:
                    self.flight.return_fault = d.fault
                if d.fault is Fault.COLLISION:
                    self.events.publish({"kind": "collision", "detail": d.detail})
                self.feed(evt.FailsafeAct(d.fault, d.action, d.detail))
            case DecisionKind.CLEARED:
                self.feed(evt.FailsafeCleared(d.fault, d.detail))
            case DecisionKind.OVERRIDDEN:
                self.feed(evt.FailsafeOverridden(d.fault, d.detail))
            case DecisionKind.WARN:
                self.feed(evt.FailsafeTriggered(d.fault, Action.WARN, d.detail))

    # ================================================================ telemetry, commands

    def _on_the_ground(self) -> bool:
        """Not flying (the kernel warm-up runs only then)."""
        return not self.flight.airborne

    def telemetry(self) -> dict[str, Any]:
        sample = telemetry_sample(self.cfg.id, self.flight, self.monitor.active)
        sample["view"] = self.view.telemetry()
        sample["kernels"] = self.kernels.summary()
        return sample

    def tether_origin(self) -> Point:
        """Where the reel (the robot the tether runs from) is now, world metres: the one
        accessor the view follows a robot with. The mission's tether origin until the reel
        reports a position of its own (``missiond/<id>/reel``)."""
        origin = self.flight.tether_origin()
        if origin is None:
            raise RuntimeError("no mission: the reel's position is unknown")
        return pt(origin)

    def status(self, *, loop_since_tick: int = 0) -> dict[str, Any]:
        body = status_body(self.telemetry(), self.flight,
                           loop=self.stats.summary(self.control_period_s, loop_since_tick),
                           telemetry_dropped=self.bus.dropped_telemetry,
                           journal_seq=self.journal.seq)
        # the journal's health: why it is behind (a write failed), and the files set aside
        # as bad at start-up
        body["journal_error"] = self.journal.error
        body["journal_quarantined"] = list(self.journal.journal.problems)
        body["reel"] = self.reel.status(time.time())
        return body

    def _status_line(self) -> str:
        return status_line(self.flight)

    def _on_command(self, cmd: Command) -> None:
        """Called on the loop by the bus for every query; answers exactly once."""
        self.tasks.spawn(self._reply(cmd), f"cmd-{cmd.verb}"[:40])

    async def _reply(self, cmd: Command) -> None:
        self.bus.reply(cmd, await self.api.answer(cmd))

    def _on_ros2_call(self, verb: str, args: dict[str, Any]) -> Awaitable[dict[str, Any]]:
        """A ROS 2 service call, on the loop: the same dispatch as ``cmd/<verb>`` (rate limits,
        state checks), a task of the daemon's own; the face sends the reply."""
        return self.tasks.spawn(self.api.answer(ParsedRequest(verb, args)), f"ros2-{verb}")

    def _on_reel(self, got: Any) -> None:
        self.reel.sample(got)  # the bus is built before the follower: a hop

    def _start_robot(self) -> None:
        self.robot = scripted_robot(self.cfg.id, self.cfg.zenoh.listen, self.cfg.zenoh.connect,
                                    lambda: self.flight.vehicle)

    def _close_robot(self) -> None:
        if self.robot is not None:
            self.robot.close()

    def _close_ros2(self) -> None:
        if self.ros2 is not None:
            self.ros2.close()


async def run_daemon(cfg: DaemonConfig, **kwargs: Any) -> int:
    """Entry for ``missiond run``: build the daemon and run it to a clean exit."""
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    return await Daemon(cfg, **kwargs).run()
