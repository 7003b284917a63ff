"""The command verbs of ``missiond/<id>/cmd/<verb>``: the table and the one dispatch.

Each verb names its arguments, its handler and whether it is rate limited (the verbs that
may cost a planner run or move the vehicle; ``missiond.daemon.ratelimit``). A handler checks
its arguments and returns either the reply (an error, or a query's answer) or the step that
takes effect; the dispatch applies the rate limit between the two, in one place, so a
malformed command is answered with what is wrong with it and costs no token.

Both faces come through here: a JSON query (``missiond.wire.daemon_bus.Command``) and a ROS 2
service call (``ParsedRequest``, its arguments decoded by the face): one table, one set of
rate-limit buckets, one state machine. Who may call at all is Zenoh's access control on the
session both share (``configs/zenoh/daemon-mtls.json5``).
"""

from __future__ import annotations

import asyncio
import logging
import math
import re
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Protocol

from missiond import mission as missions
from missiond.config import DaemonConfig
from missiond.daemon import events as evt
from missiond.daemon import remap
from missiond.daemon.actions import VehicleActions
from missiond.daemon.events import Phase
from missiond.daemon.failsafe import MONITORED_FAULTS, Action, Decision, FailsafeMonitor, Fault
from missiond.daemon.flight import Flight, Point
from missiond.daemon.journal import JournalWriter, MissionRecord
from missiond.daemon.lifecycle import Tasks
from missiond.daemon.planning import Planner
from missiond.daemon.ratelimit import RateLimiter
from missiond.daemon.telemetry import Events
from missiond.daemon.view import DEFAULT_STANDOFF_M, ROBOT, VIEW_REASON, Viewing, ViewSpec
from missiond.limits import MAX_NPZ_B64_CHARS
from missiond.mission import Mission
from missiond.wire.contract import error, ok
from planners.errors import InputError
from planners.plan_check import target_problem

log = logging.getLogger("missiond.daemon")

Reply = dict[str, Any]
# what a handler returns: the reply now, or the step that takes effect (after the rate limit)
Outcome = Reply | Callable[[], Awaitable[Reply]]
OVERRIDE_ACTIONS = ("continue", "hold", "return", "land")
_STARTUP_WAIT_S = 8.0


class Controller(Protocol):
    """What the verbs act on (the daemon's service)."""

    cfg: DaemonConfig
    flight: Flight
    planner: Planner
    monitor: FailsafeMonitor
    actions: VehicleActions
    journal: JournalWriter
    events: Events
    tasks: Tasks
    view: Viewing

    def feed(self, event: evt.Event) -> tuple[evt.Effect, ...]: ...
    def status(self, *, loop_since_tick: int = 0) -> Reply: ...
    def start_problem(self) -> str | None: ...
    def decide(self, d: Decision) -> None: ...
    def mission_loaded(self, mission: Mission, rec: MissionRecord) -> None: ...
    def tether_origin(self) -> Point: ...


Handler = Callable[["Api", dict[str, Any]], Awaitable[Outcome]]


class Request(Protocol):
    """A command as the dispatch reads it: its verb and its arguments (``ValueError`` says
    what is wrong with them)."""

    @property
    def verb(self) -> str: ...
    def args(self) -> dict[str, Any]: ...


@dataclass(frozen=True, slots=True)
class ParsedRequest:
    """A command whose arguments another face already decoded (a ROS 2 service call)."""

    verb: str
    arguments: dict[str, Any]

    def args(self) -> dict[str, Any]:
        return dict(self.arguments)


@dataclass(frozen=True, slots=True)
class Verb:
    args: tuple[str, ...]
    handler: Handler
    limited: bool = False


class Api:
    """Answers every command exactly once (``answer``)."""

    def __init__(self, ctl: Controller, ready: asyncio.Event,
                 limiter: RateLimiter | None = None) -> None:
        self._ctl = ctl
        self._ready = ready
        # per-verb token buckets; status, land, abort, pause, override unlimited
        self.ratelimit = limiter or RateLimiter()
        # one map update at a time: each is read, swapped in and checked before the next
        self._map_lock = asyncio.Lock()

    async def answer(self, cmd: Request) -> Reply:
        """The reply to ``cmd``; queries that arrive during start-up wait for it."""
        try:
            if not self._ready.is_set():
                try:
                    async with asyncio.timeout(_STARTUP_WAIT_S):
                        await self._ready.wait()
                except TimeoutError:
                    body = error(f"{cmd.verb}: daemon still starting up; retry")
                    body.setdefault("state", self._ctl.flight.state.phase.value)
                    return body
            body = await self._dispatch(cmd)
        except InputError as exc:
            body = error(str(exc))
        except Exception as exc:  # a bug: answer, log, keep running
            log.exception("cmd %s: internal error", cmd.verb)
            body = error(f"internal error: {type(exc).__name__}: {exc}")
        body.setdefault("state", self._ctl.flight.state.phase.value)
        return body

    async def _dispatch(self, cmd: Request) -> Reply:
        verb = cmd.verb
        spec = VERB_TABLE.get(verb)
        if spec is None:
            return error(f"unknown verb '{_short(verb)}'; expected one of {', '.join(VERBS)}")
        try:
            args = cmd.args()
        except ValueError as exc:
            return error(f"{verb}: {exc}")
        for k in args:
            if k not in spec.args:
                what = ", ".join(spec.args) if spec.args else "no arguments"
                return error(f"{verb}: unknown argument '{_short(str(k))}'; expected {what}")
        outcome = await spec.handler(self, args)
        if isinstance(outcome, dict):
            return outcome
        if spec.limited:
            rd = self.ratelimit.check(verb, time.monotonic())
            if not rd.allowed:
                return error(f"{verb}: {rd.detail}", retry_after_s=round(rd.retry_after_s, 3))
        return await outcome()

    # ------------------------------------------------------------------ helpers

    def _answer(self, verb: str, effects: tuple[evt.Effect, ...], **extra: Any) -> Reply:
        refused = refusal(verb, effects)
        return refused if refused is not None else ok(reason=self._reason(), **extra)

    def _reason(self) -> str:
        return self._ctl.flight.state.reason

    def _feed(self, verb: str, event: evt.Event) -> Reply | None:
        """Step ``event``; the refusal if the state machine rejected it."""
        return refusal(verb, self._ctl.feed(event))

    def _wait_arg(self, args: dict[str, Any]) -> float:
        w = args.get("wait_s", self._ctl.cfg.plan_reply_wait_s)
        if isinstance(w, bool) or not isinstance(w, int | float) or not 0 <= w <= 60:
            raise InputError(f"wait_s: expected seconds between 0 and 60, got {_kind(w)}")
        return float(w)

    # ----------------------------------------------------------------- handlers

    async def _status(self, args: dict[str, Any]) -> Outcome:
        since = args.get("loop_since_tick", 0)
        if isinstance(since, bool) or not isinstance(since, int) or since < 0:
            return error(f"status: loop_since_tick: expected a tick number >= 0, "
                         f"got {_kind(since)}")
        return ok(**self._ctl.status(loop_since_tick=since))

    async def _event(self, verb: str, make: Callable[[str], evt.Event],
                     args: dict[str, Any]) -> Outcome:
        """start, pause, resume, abort: one state-machine event each."""
        event = make(f"{verb} command")

        async def act() -> Reply:
            if verb == "start":
                why = self._ctl.start_problem()
                if why is not None:
                    return error(f"start: {why}")
            return self._answer(verb, self._ctl.feed(event))

        return act

    async def _land(self, args: dict[str, Any]) -> Outcome:
        emergency = args.get("emergency", False)
        if not isinstance(emergency, bool):
            return error(f"land: emergency: expected true or false, got {_kind(emergency)}")
        return partial(self._event_now, "land", evt.LandRequested("land command",
                                                                 emergency=emergency))

    async def _event_now(self, verb: str, event: evt.Event) -> Reply:
        return self._answer(verb, self._ctl.feed(event))

    async def _load(self, args: dict[str, Any]) -> Outcome:
        """Checks the arguments; the file is read and parsed (off the loop) only in the step,
        after the rate limit, so a flood of hostile loads costs a token each before any work."""
        ctl = self._ctl
        if ("path" in args) == ("yaml" in args):
            return error("load: expected exactly one of {\"path\": FILE} or {\"yaml\": TEXT}")
        if ctl.flight.state.phase not in evt.ON_GROUND:
            return error(f"load: cannot load a mission while {ctl.flight.state.phase.value}; "
                         "land first")
        path, text = args.get("path"), args.get("yaml")
        if "path" in args and (not isinstance(path, str) or not path):
            return error(f"load: path: expected a file name string, got {_kind(path)}")
        if "yaml" in args and (not isinstance(text, str) or not text.strip()):
            return error(f"load: yaml: expected mission YAML text, got {_kind(text)}")
        base = str(ctl.cfg.load_dir())
        # a load reads files on the command's behalf: only inside the mission directory and
        # the bundled configs (a map named by a mission too), never echoing what it read
        allowed = load_dirs(ctl.cfg)

        async def act() -> Reply:
            try:
                if isinstance(path, str):
                    full = path if Path(path).is_absolute() else str(Path(base) / path)
                    mission = await asyncio.to_thread(partial(missions.load_mission, full,
                                                              allowed_dirs=allowed))
                    rec = MissionRecord(mission.name, mission.source, mission.text,
                                        str(Path(full).parent))
                else:
                    mission = await asyncio.to_thread(partial(
                        missions.load_mission_text, str(text), base, "<load yaml>",
                        allowed_dirs=allowed))
                    rec = MissionRecord(mission.name, mission.source, mission.text, base)
            except InputError as exc:
                return error(_redact(str(exc)))
            if ctl.flight.state.phase not in evt.ON_GROUND:  # a start may have won the race
                return error(f"load: cannot load a mission while "
                             f"{ctl.flight.state.phase.value}; land first")
            await ctl.actions.renew_sim(mission, loading=True)
            refused = self._feed("load", evt.MissionLoaded(mission.name, "load command"))
            if refused is not None:
                return refused
            ctl.mission_loaded(mission, rec)
            return ok(reason=self._reason(), mission=mission.name,
                      goals=[list(g) for g in mission.goals_m])

        return act

    async def _map(self, args: dict[str, Any]) -> Outcome:
        """A new occupancy map for the mission (``missiond.daemon.remap``). The arguments are
        checked here; the map is read and parsed (off the loop) only in the step, after the
        rate limit, as ``load`` does."""
        ctl = self._ctl
        given = [k for k in remap.MAP_SOURCES if k in args]
        if len(given) != 1:
            return error("map: expected exactly one of {\"path\": FILE}, {\"yaml\": TEXT} or "
                         "{\"npz_b64\": BASE64}")
        kind = given[0]
        value = args[kind]
        what = {"path": "a file name", "yaml": "box-map YAML text",
                "npz_b64": "a base64 .npz"}[kind]
        if not isinstance(value, str) or not value.strip():
            return error(f"map: {kind}: expected {what} string, got {_kind(value)}")
        if kind == "npz_b64" and len(value) > MAX_NPZ_B64_CHARS:
            return error(f"map: npz_b64: {len(value)} characters is above the limit "
                         f"{MAX_NPZ_B64_CHARS}")
        wait_s = self._wait_arg(args)
        if ctl.flight.mission is None:
            return error("map: no mission loaded; send load first")
        base = str(ctl.cfg.load_dir())
        allowed = load_dirs(ctl.cfg)  # the files ``load`` may read, and no others

        async def act() -> Reply:
            async with self._map_lock:
                try:
                    new = await asyncio.to_thread(remap.read_map, kind, value, base, allowed)
                except InputError as exc:
                    return error(_redact(str(exc)))
                return await remap.replace_map(ctl.flight, ctl.planner, ctl.actions, ctl.feed,
                                               new, wait_s=wait_s, journal=ctl.journal.map)

        return act

    async def _plan(self, args: dict[str, Any]) -> Outcome:
        wait_s = self._wait_arg(args)

        async def act() -> Reply:
            ctl = self._ctl
            if ctl.flight.mission is not None:  # the collided simulated vehicle, set up anew
                await ctl.actions.renew_sim(ctl.flight.mission, loading=False)
            refused = self._feed("plan", evt.PlanRequested("plan command"))
            if refused is not None:
                return refused
            return await ctl.planner.reply("plan", wait_s, self._reason)

        return act

    async def _goto(self, args: dict[str, Any]) -> Outcome:
        ctl = self._ctl
        wait_s = self._wait_arg(args)
        if "target" not in args:
            return error("goto: missing target; expected {\"target\": [x, y, z]} in metres")
        target = _point_arg(args["target"], "goto: target")
        mission = ctl.flight.mission
        if mission is None:
            return error("goto: no mission loaded (the map is needed to check the target)")
        inflated = await asyncio.to_thread(ctl.planner.inflated_map, mission)
        reel = ctl.flight.tether_origin() or mission.tether_origin_m
        why = target_problem(inflated, target, reel_m=reel,
                             vehicle_radius_m=mission.vehicle_radius_m,
                             max_tether_length_m=mission.max_tether_length_m)
        if why:
            return error(f"goto: {why}")
        if ctl.flight.state.phase in (Phase.EXECUTING, Phase.PAUSED) and (
            ctl.flight.position_or_none() is None
        ):
            return error("goto: no position estimate yet (no tether reading)")

        async def act() -> Reply:
            refused = self._feed("goto", evt.GotoRequested(target, "goto command"))
            if refused is not None:
                return refused
            return await ctl.planner.reply("goto", wait_s, self._reason, target=list(target))

        return act

    async def _view(self, args: dict[str, Any]) -> Outcome:
        """Choose a viewpoint of the target (``missiond.daemon.view``), fly there as goto
        does and keep the camera on the target."""
        ctl = self._ctl
        wait_s = self._wait_arg(args)
        if "target" not in args:
            return error("view: missing target; expected {\"target\": [x, y, z]} in metres or "
                         "{\"target\": \"robot\"}")
        raw = args["target"]
        target = None if raw == ROBOT else _point_arg(raw, "view: target")
        standoff = args.get("standoff_m", DEFAULT_STANDOFF_M)
        if (isinstance(standoff, bool) or not isinstance(standoff, int | float)
                or not math.isfinite(standoff) or not 0.3 <= standoff <= 20.0):
            return error(f"view: standoff_m: expected metres between 0.3 and 20, "
                         f"got {_kind(standoff)}")
        most = args.get("max_contacts")
        if most is not None and (isinstance(most, bool) or not isinstance(most, int)
                                 or not 0 <= most <= 100):
            return error(f"view: max_contacts: expected a count between 0 and 100 or null, "
                         f"got {_kind(most)}")
        if ctl.flight.mission is None:
            return error("view: no mission loaded (the map is needed to choose a viewpoint)")
        phase = ctl.flight.state.phase
        if phase not in (Phase.EXECUTING, Phase.PAUSED):
            return error(f"view: cannot view while {phase.value}; needs executing or paused")
        if ctl.flight.position_or_none() is None:
            return error("view: no position estimate yet (no tether reading)")
        spec = ViewSpec(target, float(standoff), most)

        async def act() -> Reply:
            choice = await ctl.view.choose(ctl, spec)
            vp = choice.viewpoint
            looked_at = list(ctl.view.target_now(ctl, spec))
            if vp is None:
                return error(f"view: {choice.detail}", target=looked_at)
            refused = self._feed("view", evt.GotoRequested(vp.point_m, f"{VIEW_REASON} command"))
            if refused is not None:
                return refused
            ctl.view.begin(spec, vp.point_m, time.monotonic())
            ctl.events.publish({"kind": "view", "action": "chosen", "of": spec.of,
                                "target": looked_at, "viewpoint": list(vp.point_m),
                                "contacts": vp.contacts, "detail": choice.detail})
            reply = await ctl.planner.reply("view", wait_s, self._reason, target=looked_at,
                                            viewpoint=list(vp.point_m), contacts=vp.contacts,
                                            flight_m=round(vp.flight_m, 3))
            if not reply["ok"]:  # the operator is told it failed: no view goes on behind that
                ctl.view.end(ctl, reply["error"])
            return reply

        return act

    async def _override(self, args: dict[str, Any]) -> Outcome:
        """The operator's choice for an active fault (``FailsafeMonitor.override``):
        ``continue`` suppresses it for this episode (during its delay the mission goes on),
        ``hold`` / ``return`` / ``land`` carry that out now instead of the configured action."""
        ctl = self._ctl
        name = args.get("fault")
        fault = Fault.named(name) if isinstance(name, str) else None
        if fault is None:
            names = ", ".join(f.value for f in MONITORED_FAULTS)
            return error(f"override: fault: expected one of {names}, got {_kind(name)}")
        action = args.get("action", "continue")
        if not isinstance(action, str) or action not in OVERRIDE_ACTIONS:
            return error(f"override: action: expected one of {', '.join(OVERRIDE_ACTIONS)}, "
                         f"got {_kind(action)}")
        if not ctl.flight.airborne:
            return error(f"override: nothing to override while {ctl.flight.state.phase.value}")
        chosen = None if action == "continue" else Action(action)
        decisions = ctl.monitor.override(fault, time.monotonic(), chosen)
        for d in decisions:
            ctl.decide(d)
        return ok(reason=self._reason(), decisions=[d.to_dict() for d in decisions])


def _events(verb: str, make: Callable[[str], evt.Event]) -> Handler:
    return lambda api, args: api._event(verb, make, args)


# verb -> its arguments, its handler, rate limited or not; the order is the one replies name
VERB_TABLE: dict[str, Verb] = {
    "status": Verb(("loop_since_tick",), Api._status),
    "load": Verb(("path", "yaml"), Api._load, limited=True),
    "map": Verb((*remap.MAP_SOURCES, "wait_s"), Api._map, limited=True),
    "plan": Verb(("wait_s",), Api._plan, limited=True),
    "start": Verb((), _events("start", evt.StartRequested), limited=True),
    "pause": Verb((), _events("pause", evt.PauseRequested)),
    "resume": Verb((), _events("resume", evt.ResumeRequested), limited=True),
    "abort": Verb((), _events("abort", evt.AbortRequested)),
    "land": Verb(("emergency",), Api._land),
    "goto": Verb(("target", "wait_s"), Api._goto, limited=True),
    "view": Verb(("target", "standoff_m", "max_contacts", "wait_s"), Api._view, limited=True),
    "override": Verb(("fault", "action"), Api._override),
}
VERBS = tuple(VERB_TABLE)


def load_dirs(cfg: DaemonConfig) -> tuple[str, ...]:
    """Directories ``load`` may read mission and map files from: ``cfg.load_dir()`` (never
    the root) and the bundled configs."""
    return (str(cfg.load_dir()), str(missions.data_dir()))


def refusal(verb: str, effects: tuple[evt.Effect, ...]) -> Reply | None:
    """The error reply for the first Reject among ``effects``, else None."""
    for e in effects:
        if isinstance(e, evt.Reject):
            return error(f"{verb}: {e.reason}")
    return None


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


__all__ = ["OVERRIDE_ACTIONS", "VERBS", "VERB_TABLE", "Api", "Controller", "ParsedRequest",
           "Request", "Verb", "load_dirs", "refusal"]
