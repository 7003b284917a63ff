"""Faults injected into the simulated world, each ending in its configured action within a
stated time, with the journal and the run log complete.

This is the failsafe chain in process, on the simulated clock (as fast as the CPU allows):
``hal.sim.world.SimWorld`` (physical wrapping tether, sensors, faults) flown by
``missiond.executor.core.ExecutorCore``, watched by
``missiond.daemon.failsafe.FailsafeMonitor``, with the tether-aware return planned by
``planners.retrace.plan_return`` and flown by a second executor. The harness does what the
daemon does with a ``Decision`` (hold, return, land); it writes the daemon's journal
(``missiond.daemon.journal``) on every change and keeps a run log (every decision and phase
change, and a 10 Hz sample of truth and estimate).

Injection, per fault: sensor dropout (stale), stuck values (the world's own faults); vehicle
link loss (readings stop and the HAL link flag drops); the ground robot's token gone; a
tether limit the flight exceeds; a contact slipping 0.8 m along its edge; the ground
station's low-battery, no-tether and emergency-land flags on the readings; a reel too weak to
reach the next waypoint (waypoint timeout).
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hal.sim.world import Fault as SimFault
from hal.sim.world import FaultKind, SimConfig, SimWorld
from hal.types import Health, TetherRates, TetherReading
from missiond.daemon.failsafe import (
    Action,
    DecisionKind,
    FailsafeMonitor,
    FailsafePolicy,
    Fault,
    Observation,
)
from missiond.daemon.journal import Journal, Progress
from missiond.executor.config import ExecutorConfig
from missiond.executor.core import ExecutorCore, ExecutorState
from missiond.executor.loop import Steering
from missiond.executor.simulated import WorldControls
from missiond.mission import Mission, load_mission, plan_mission
from planners.grid import box_edges
from planners.plan import Plan
from planners.retrace import ReturnProblem, plan_return
from planners.tether_checks import stack_disagreement_m

REPO = Path(__file__).resolve().parent.parent
DT = 0.05                    # the daemon's 20 Hz control step
MOTION_EPS = 0.02            # the daemon's: a rate above this is commanding motion
DEPTH_MISMATCH_S = 3.0       # executor and world may differ in contact count this long
LANDED_SLACK_M = 0.1         # landed: free tether this short (as SimVehicle.land)
# the harness's phases as the daemon's state machine names them in the journal
JOURNAL_PHASE = {"executing": "executing", "holding": "failsafe", "returning": "executing",
                 "landing": "landing", "landed": "landed", "failed": "failed"}


@pytest.fixture(scope="module")
def studio() -> tuple[Mission, Plan]:
    mission = load_mission(REPO / "configs" / "studio-relaxation.yaml")
    result = plan_mission(mission)
    assert result.ok, result.detail
    return mission, result.plan


@dataclass
class Injection:
    """What the fault does from ``onset_s`` (simulated time after take-off)."""

    onset_s: float
    sim_faults: tuple[SimFault, ...] = ()
    health: Health = Health.OK
    link_lost: bool = False
    ground_lost: bool = False
    tether_limit_m: float | None = None
    slip_m: float = 0.0
    reel_speed_m_s: float | None = None


@dataclass
class Flight:
    phase: str = "executing"
    log: list[dict[str, Any]] = field(default_factory=list)
    samples: list[tuple[float, ...]] = field(default_factory=list)
    decisions: list[Any] = field(default_factory=list)
    journal_writes: int = 0
    return_plan: Plan | None = None
    action: Action | None = None


class Harness:
    """The daemon's failsafe duties in process (module docstring)."""

    def __init__(self, mission: Mission, plan: Plan, injection: Injection, state_dir: Path,
                 *, seed: int = 0, policy: FailsafePolicy | None = None) -> None:
        self.mission = mission
        self.inj = injection
        start = tuple(float(v) for v in plan.waypoints_m[0])
        self.world = SimWorld(mission.obstacles, seed=seed, config=SimConfig(
            tether_origin_m=mission.tether_origin_m, start_m=start,  # type: ignore[arg-type]
            reel_length_m=mission.max_tether_length_m, vehicle_radius_m=mission.vehicle_radius_m,
            faults=tuple(replace(f, start_s=f.start_s + 0.15) for f in injection.sim_faults)))
        self.edges = box_edges(mission.obstacles.boxes)
        self.plan = plan
        self.core = ExecutorCore(plan, ExecutorConfig(), edges_m=self.edges)
        self.steering = self._steering()
        self.monitor = FailsafeMonitor(policy)
        self.journal = Journal(state_dir)
        self.flight = Flight()
        self._journaled: tuple[Any, ...] = ()
        self._mismatch_s = 0.0
        self._frozen: TetherReading | None = None
        self._t0: float | None = None
        self._raw: TetherReading | None = None
        self._latest: TetherReading | None = None
        self._acting_fault = Fault.STALE_SENSORS
        self._injected = False
        self.injected_at: float | None = None  # when the fault took effect

    def _steering(self) -> Steering:
        """The daemon's control step on the executor flying now."""
        return Steering(WorldControls(self.world), self.core, motion_eps=MOTION_EPS)

    # ------------------------------------------------------------------ sensing

    def _seen(self, latest: TetherReading | None, t: float) -> TetherReading | None:
        inj = self.inj
        if latest is None or t < inj.onset_s:
            return latest
        if inj.link_lost:
            if self._frozen is None:
                self._frozen = latest
            return replace(self._frozen, health=self._frozen.health | Health.LINK_LOST)
        if inj.health:
            return replace(latest, health=latest.health | inj.health)
        return latest

    def _disagreement(self, core: ExecutorCore) -> float:
        est = core.stack
        true = [tuple(float(v) for v in p) for p in self.world.contact_points_m()]
        if len(est) == len(true):
            self._mismatch_s = 0.0
            return stack_disagreement_m(est, true)
        self._mismatch_s += DT
        return math.inf if self._mismatch_s > DEPTH_MISMATCH_S else 0.0

    # ------------------------------------------------------------------ acting

    def _record(self, t: float, event: str, **kw: Any) -> None:
        self.flight.log.append({"t": round(t, 3), "event": event, **kw})

    def _go(self, t: float, phase: str, why: str) -> None:
        self._record(t, "phase", frm=self.flight.phase, to=phase, reason=why)
        self.flight.phase = phase

    def _act(self, t: float, action: Action, why: str) -> None:
        current = self.flight.action
        if current is not None and current.rank >= action.rank:
            return
        self.flight.action = action
        if action is Action.HOLD:
            self._go(t, "holding", why)
        elif action is Action.FAIL:  # a collision: terminal, nothing is commanded any more
            self._go(t, "failed", why)
        elif action is Action.LAND:
            self._go(t, "landing", why)
        else:
            self._start_return(t, why)

    def _start_return(self, t: float, why: str) -> None:
        if self.inj.reel_speed_m_s is not None:
            # the snag that stopped the vehicle is gone once it turns back
            w = self.world
            w.config = replace(w.config, reel_speed_max_m_s=0.5, elevation_rate_max_rad_s=0.25,
                               azimuth_rate_max_rad_s=0.2)
        core = self.core
        reached = core.index  # waypoints before the current one have been reached
        reel_len = self._latest.tether_length_m if self._latest is not None else 0.0
        limit = max(self.mission.max_tether_length_m, reel_len + 0.5)
        rp = ReturnProblem(
            obstacles=self.mission.obstacles, tether_origin_m=self.mission.tether_origin_m,
            # the return only winds in: never longer than what is already paid out
            max_tether_length_m=limit, vehicle_radius_m=self.mission.vehicle_radius_m,
            flown_waypoints_m=self.plan.waypoints_m[:reached],
            flown_stacks=self.plan.contact_stacks[:reached],
            position_m=tuple(float(v) for v in core.estimate_m),  # type: ignore[arg-type]
            contacts_m=core.stack,
        )
        res = plan_return(rp)
        self._record(t, "return_plan", status=res.status.value, detail=res.detail)
        if not res.ok or res.plan is None:
            fallback = self.monitor.policy.policy(self._acting_fault).fallback
            self.flight.action = None
            self._act(t, fallback, f"{why}; no return plan ({res.detail}), {fallback.value}")
            return
        self.flight.return_plan = res.plan
        self.core = ExecutorCore(res.plan, ExecutorConfig(), edges_m=self.edges)
        self.core.resume_at(0, core.stack)
        self.steering = self._steering()
        self._go(t, "returning", why)

    # ------------------------------------------------------------------ the loop

    def run(self, until_s: float) -> Flight:
        """Fly until landed or ``until_s`` of simulated time after take-off (may be called
        again to continue)."""
        asyncio.run(self._run(until_s))  # not its result: asyncio.run would repr it
        return self.flight

    async def _run(self, until_s: float) -> None:
        w = self.world
        if self._t0 is None:
            for r in w.step(0.15):
                self._raw = r
            self._t0 = w.t_s
        t0 = self._t0
        latest = self._raw
        n = 0
        while w.t_s - t0 < until_s and self.flight.phase not in ("landed", "failed"):
            t = w.t_s - t0
            self._inject(t)
            seen = self._seen(latest, t)
            self._latest = seen
            lim = self.inj.tether_limit_m
            if lim is not None and self.injected_at is None and seen is not None and (
                seen.tether_length_m > lim + self.monitor.policy.tether_margin_m
            ):
                self.injected_at = t  # the limit (plus margin) is passed now
            core = self.core
            if seen is not None and "stuck" in core.snapshot().health:
                # the executor's own verdict, as the daemon passes it on (it stops commanding
                # motion once readings freeze, so the monitor's own check could not fire)
                seen = replace(seen, health=seen.health | Health.STUCK)
            obs = Observation(
                airborne=True, reading=replace(seen, t_s=seen.t_s - t0) if seen else None,
                commanding_motion=self.flight.phase in ("executing", "returning")
                and self.steering.commanding,
                vehicle_link_ok=not (self.inj.link_lost and t >= self.inj.onset_s),
                ground_robot_alive=not (self.inj.ground_lost and t >= self.inj.onset_s),
                max_tether_length_m=self._tether_limit(t),
                contact_disagreement_m=self._disagreement(core),
                executing=self.flight.phase == "executing", waypoint_index=core.index,
            )
            for d in self.monitor.update(obs, t):
                self.flight.decisions.append(d)
                self._record(t, "failsafe", fault=d.fault.value, decision=d.kind.value,
                             action=d.action.value, detail=d.detail)
                if d.kind is DecisionKind.DETECTED:
                    self._acting_fault = d.fault
                    self._act(t, Action.HOLD, f"{d.fault.value} detected")
                elif d.kind is DecisionKind.ACT:
                    self._acting_fault = d.fault
                    self._act(t, d.action, f"failsafe {d.fault.value}: {d.action.value}")
            index_before = self.core.index
            await self._fly(seen, t)
            if self.core.index != index_before:
                self._record(t, "waypoint", index=self.core.index)
            self._journal(t)
            if n % 2 == 0:
                tp = w.uav_m
                self.flight.samples.append((t, *tp, *core.estimate_m, len(core.stack) - 1,
                                            len(w.tether.wraps)))
            n += 1
            for r in w.step(DT):
                latest = r
            self._raw = latest

    def _tether_limit(self, t: float) -> float:
        lim = self.inj.tether_limit_m
        return lim if lim is not None else self.mission.max_tether_length_m

    def _inject(self, t: float) -> None:
        inj = self.inj
        w = self.world
        if t < inj.onset_s or self._injected:
            return
        if inj.slip_m and (not w.tether.wraps
                           or len(self.core.stack) - 1 < len(w.tether.wraps)):
            # the slip needs a contact: wait for the tether to wrap, and for the executor,
            # which tracks contacts from sensing, to have seen it form (a reading or two)
            return
        self._injected = True
        if inj.tether_limit_m is None:
            self.injected_at = t
        if inj.slip_m:
            wrap = w.tether.wraps[-1]
            e = w.tether.edge_direction(wrap.edge_index)
            wrap.point_m = wrap.point_m + inj.slip_m * e
            wrap.formed_m = wrap.point_m.copy()
            w.tether._update_static()
        if inj.reel_speed_m_s is not None:
            # snagged: neither reel nor angles move, and no gust carries it on
            w.config = replace(w.config, reel_speed_max_m_s=inj.reel_speed_m_s,
                               elevation_rate_max_rad_s=0.0, azimuth_rate_max_rad_s=0.0,
                               gust_std_m_s=0.0)
            w.disturbance.gust = np.zeros(3)

    async def _fly(self, seen: TetherReading | None, t: float) -> None:
        w = self.world
        phase = self.flight.phase
        if self.inj.link_lost and t >= self.inj.onset_s:
            # nothing reaches the vehicle; its ground station holds on its own link loss
            w.hold()
            return
        if phase in ("executing", "returning"):
            await self.steering.step(seen, w.t_s)
            if self.core.state is ExecutorState.COMPLETED:
                self._go(t, "landing", "plan complete" if phase == "executing"
                         else "return complete: above the reel")
        elif phase == "holding":
            w.hold()
        elif phase == "landing":
            w.command_rates(TetherRates(-0.3, 0.0, 0.0))
            tether = w.tether
            if tether.length_m() - tether.static_length_m() <= LANDED_SLACK_M or (
                w.uav_m[2] <= 0.06
            ):
                w.hold()
                self._go(t, "landed", "vehicle landed")

    def _journal(self, t: float) -> None:
        core = self.core
        key = (self.flight.phase, core.index, core.stack)
        if key == self._journaled:
            return
        self._journaled = key
        self.flight.journal_writes += 1
        self.journal.write_progress(Progress(
            phase=JOURNAL_PHASE[self.flight.phase], waypoint_index=core.index,
            waypoint_count=len(core.waypoints), contact_points=core.stack,
            position_m=tuple(float(v) for v in core.estimate_m),  # type: ignore[arg-type]
            has_mission=True, has_plan=True, seq=self.flight.journal_writes,
            extra={"t": t, "action": self.flight.action.value if self.flight.action else None,
                   "harness_phase": self.flight.phase},
        ))


# (fault, injection, stated detection bound s, action, stated time to the action's end s,
#  end phase)
ONSET = 6.0
CASES: list[tuple[Fault, Callable[[], Injection], float, Action, float, str]] = [
    (Fault.STALE_SENSORS, lambda: Injection(ONSET, sim_faults=(
        SimFault(FaultKind.DROPOUT, ONSET, duration_s=600.0),)), 0.7, Action.LAND, 25.0,
     "landed"),
    (Fault.STUCK_SENSORS, lambda: Injection(ONSET, sim_faults=(
        SimFault(FaultKind.STUCK, ONSET, duration_s=600.0),)), 1.8, Action.LAND, 25.0,
     "landed"),
    # the link stays down: hold at once; the readings go stale too, so landing is decided
    # 5.5 s later, but nothing reaches the vehicle, whose ground station holds by itself
    (Fault.VEHICLE_LINK_LOST, lambda: Injection(ONSET, link_lost=True), 0.1, Action.HOLD, 0.1,
     "landing"),
    (Fault.GROUND_ROBOT_LINK_LOST, lambda: Injection(ONSET, ground_lost=True), 0.1,
     Action.RETURN, 120.0, "landed"),
    (Fault.TETHER_OVER_LENGTH, lambda: Injection(0.0, tether_limit_m=3.5), 0.1,
     Action.RETURN, 120.0, "landed"),
    (Fault.CONTACT_SLIP, lambda: Injection(0.0, slip_m=0.8), 0.1, Action.HOLD, 0.1,
     "holding"),
    (Fault.LOW_BATTERY, lambda: Injection(ONSET, health=Health.LOW_BATTERY), 0.1, Action.RETURN,
     120.0, "landed"),
    (Fault.NO_TETHER, lambda: Injection(ONSET, health=Health.NO_TETHER), 0.1, Action.LAND,
     25.0, "landed"),
    (Fault.EMERGENCY_LAND, lambda: Injection(ONSET, health=Health.EMERGENCY_LAND), 0.1,
     Action.LAND, 25.0, "landed"),
    # snagged before the first contact forms (a later snag also makes the executor's contact
    # stack disagree with the tether's, which the contact-slip check catches first)
    (Fault.WAYPOINT_TIMEOUT, lambda: Injection(2.0, reel_speed_m_s=0.0), 31.0, Action.RETURN,
     150.0, "landed"),
]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize(("fault", "make", "detect_s", "action", "end_s", "end_phase"), CASES,
                         ids=[c[0].value for c in CASES])
def test_injected_fault_ends_in_its_configured_action_in_time(
    studio, tmp_path: Path, fault: Fault, make, detect_s: float, action: Action, end_s: float,
    end_phase: str, seed: int,
) -> None:
    mission, plan = studio
    inj = make()
    h = Harness(mission, plan, inj, tmp_path, seed=seed)
    flight = h.run(until_s=max(inj.onset_s, 20.0) + detect_s + 5.0 + end_s + 30.0)
    policy = h.monitor.policy.policy(fault)
    first = next(d for d in flight.decisions if d.fault is fault)
    # the injected fault is the first one (the hold/return that follows may raise others,
    # e.g. a waypoint clock while holding, but never before)
    assert flight.decisions[0].fault is fault, flight.decisions[:3]
    assert h.injected_at is not None, "the fault never took effect"
    since = h.injected_at
    if fault is Fault.WAYPOINT_TIMEOUT:
        # the snagged vehicle's noisy estimate may still reach a waypoint within the
        # acceptance radius after the snag: the clock runs from the last one reached
        since = max(e["t"] for e in flight.log if e["event"] == "waypoint" and e["t"] < first.t_s)
    detected_after = first.t_s - since
    assert 0.0 <= detected_after <= detect_s, (detected_after, first)
    act = next(d for d in flight.decisions if d.fault is fault and d.kind is DecisionKind.ACT)
    assert act.action is action
    assert act.t_s - first.t_s == pytest.approx(policy.delay_s, abs=DT + 1e-9)
    # it ends as configured, within the stated time of the action
    assert flight.phase == end_phase, flight.log[-5:]
    if end_phase == "landed":
        assert flight.log[-1]["event"] == "phase" and flight.log[-1]["to"] == "landed"
        landed_t = flight.log[-1]["t"]
        assert landed_t - act.t_s <= end_s, (landed_t, act.t_s)
    if action is Action.RETURN:
        assert flight.return_plan is not None
        assert any(e["event"] == "return_plan" and e["status"] == "EXACT" for e in flight.log)
        # the return flew back down to the reel: the physical tether is straight again
        assert len(h.world.tether.wraps) == 0
        reel = np.asarray(mission.tether_origin_m)
        assert float(np.linalg.norm(h.world.uav_m[:2] - reel[:2])) < 0.6
    # run log complete: the decisions and every phase change, in time order, to the end
    times = [e["t"] for e in flight.log]
    assert times == sorted(times)
    phases = [e for e in flight.log if e["event"] == "phase"]
    assert phases and phases[-1]["to"] == flight.phase
    assert all(a["to"] == b["frm"] for a, b in zip(phases[:-1], phases[1:], strict=True))
    assert any(e["event"] == "failsafe" and e["fault"] == fault.value and
               e["decision"] == "act" for e in flight.log)
    # journal complete: the last record is the final state
    prog = h.journal.read_progress()
    assert prog is not None and prog.phase == JOURNAL_PHASE[flight.phase]
    assert prog.extra["harness_phase"] == flight.phase
    assert prog.contact_points == h.core.stack
    assert prog.seq == flight.journal_writes
    assert flight.action is not None and prog.extra["action"] == flight.action.value


def test_a_fault_free_flight_raises_no_failsafe_and_lands(studio, tmp_path: Path) -> None:
    mission, plan = studio
    for seed in range(3):
        h = Harness(mission, plan, Injection(1e9), tmp_path / str(seed), seed=seed)
        flight = h.run(until_s=200.0)
        assert flight.decisions == [], flight.decisions
        assert flight.phase == "landed"


def test_operator_override_during_the_delay_keeps_the_mission_going(studio,
                                                                    tmp_path: Path) -> None:
    mission, plan = studio
    h = Harness(mission, plan, Injection(ONSET, ground_lost=True), tmp_path)
    flight = h.run(until_s=ONSET + 1.0)
    assert flight.phase == "holding"
    t = flight.decisions[-1].t_s + DT
    for d in h.monitor.override(Fault.GROUND_ROBOT_LINK_LOST, t, None):
        h._record(t, "failsafe", fault=d.fault.value, decision=d.kind.value)
    h.flight.action = None
    h._go(t, "executing", "operator override: continue")
    flight = h.run(until_s=200.0)
    assert not any(d.kind is DecisionKind.ACT for d in flight.decisions)
    assert flight.phase == "landed"
    assert any(e["event"] == "phase" and e["reason"] == "plan complete" for e in flight.log)
