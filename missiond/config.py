"""The daemon configuration: embedded defaults, a YAML file, command-line overrides.

Every error is a ``ConfigError`` naming ``file:line: dotted.field: what``, e.g.
``configs/missiond.yaml:12: vehicle.backend: unknown backend 'mavlnk'; expected one of sim``.

Precedence, lowest first: the defaults below, the YAML file (``--config``), then the
command-line flags (``--id``, ``--listen``, ``--connect``, ``--state-dir``, ``--mission``,
``--autostart``, ``--backend``, ``--vehicle-url``).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from hal.backends import BACKENDS
from missiond.daemon.failsafe import (
    ACTIONS,
    DEFAULT_FAULT_POLICIES,
    FAULTS,
    TERMINAL_FAULTS,
    Action,
    FailsafePolicy,
    Fault,
    FaultPolicy,
)
from missiond.executor.config import EXECUTORS
from missiond.limits import MAX_TEXT_FILE_BYTES
from missiond.ros2.wire import WireError, check_namespace, check_topic_name
from missiond.safefile import read_bounded_text
from missiond.thresholds import FlightThresholds
from missiond.wire.contract import ground_token_key
from missiond.wire.defaults import DEFAULT_ENDPOINT, DEFAULT_GROUND_TOKEN, DEFAULT_VEHICLE_ID
from missiond.yamlio import Fields, load_yaml, show_value
from missiond.zenoh_configs import resolve_zenoh_config_file
from planners.errors import InputError

ZENOH_MODES = ("peer", "client", "router")
# ROS_DOMAIN_ID: what ROS 2 allows (DDS's port mapping ends at 232)
MAX_ROS_DOMAIN_ID = 232
ROS_NAME_RULE = "each part must be [A-Za-z_][A-Za-z0-9_]*"
_ID_RE = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
# the shorthand keys of the failsafe section: four faults by their cause names
_LEGACY_FAULTS = {f.cause_name: f for f in (Fault.STALE_SENSORS, Fault.TETHER_OVER_LENGTH,
                                             Fault.VEHICLE_LINK_LOST,
                                             Fault.GROUND_ROBOT_LINK_LOST)}


class ConfigError(InputError):
    """A daemon config value is missing, mistyped or unknown (an ``InputError``: exit 2)."""


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    backend: str = "sim"
    url: str = ""
    connect_timeout_s: float = 10.0
    takeoff_timeout_s: float = 30.0
    land_timeout_s: float = 60.0
    # the reel's capacity in metres (None: the backend's reel_length_m setting, unknown by
    # default; the sim's is the mission's tether.max_length); plans are checked against it
    reel_length_m: float | None = None
    # backend-specific settings, passed through to the backend factory unchanged
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    mode: str = "peer"
    listen: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    connect: tuple[str, ...] = ()
    config_file: str = ""  # a Zenoh json5/YAML config; listen/connect/mode still apply on top
    multicast_scouting: bool = False
    # link lease: how soon a silent peer's liveliness token disappears (Zenoh's default 10 s)
    lease_ms: int = 2000


@dataclass(frozen=True, slots=True)
class FailsafeConfig:
    """Failsafe choices. ``policy`` (``failsafe.policy``, ``missiond.daemon.failsafe``) decides
    which fault leads to which action after what delay; the shorthand keys
    ``stale_sensors``, ``tether_over_length``, ``vehicle_link_lost`` and ``ground_link_lost``
    (hold | land | return, acting at once) and ``stale_sensors_s`` / ``tether_margin_m`` are
    already folded into it and kept here as written (None: not written)."""

    policy: FailsafePolicy = field(default_factory=FailsafePolicy)
    stale_sensors: Action | None = None
    tether_over_length: Action | None = None
    vehicle_link_lost: Action | None = None
    ground_link_lost: Action | None = None
    # the ground robot's liveliness token; "{id}" is replaced by the vehicle id. Empty: not watched.
    ground_token: str = DEFAULT_GROUND_TOKEN
    on_sigterm: Action = Action.LAND
    on_complete: Action = Action.LAND

    @property
    def stale_sensors_s(self) -> float:
        return self.policy.thresholds.stale_after_s

    @property
    def tether_margin_m(self) -> float:
        return self.policy.tether_margin_m


@dataclass(frozen=True, slots=True)
class Ros2Config:
    """The ROS 2 face (``docs/ros2.md``), off unless ``enabled``: the node ``<namespace>/missiond``
    in ROS domain ``domain_id``. ``namespace`` "" means ``/<id>`` (``DaemonConfig.ros2_namespace``,
    so ``--id`` moves it too); ``reel_pose_topic`` "" subscribes to no reel pose."""

    enabled: bool = False
    domain_id: int = 0
    namespace: str = ""
    reel_pose_topic: str = ""


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    id: str = DEFAULT_VEHICLE_ID
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    zenoh: ZenohConfig = field(default_factory=ZenohConfig)
    telemetry_rate_hz: float = 20.0
    control_rate_hz: float = 20.0
    state_dir: str = ""  # "" -> $STATE_DIRECTORY (systemd) or ~/.local/state/missiond
    mission: str = ""    # "" -> the bundled studio mission
    missions_dir: str = ""  # relative "load" paths resolve here ("" -> the current directory)
    autostart: bool = False
    planner_seed: int | None = None
    # how long plan/goto replies wait for the planner before answering "planning: true"
    plan_reply_wait_s: float = 5.0
    # compile the planner kernels while idle after start-up (missiond.daemon.warmup)
    plan_warm_up: bool = True
    # the executor corrects the tether angles for catenary sag (control.sag_compensation)
    sag_compensation: bool = True
    # which executor flies (control.executor): missiond's, or the lab's that flew the paper
    executor: str = "missiond"
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    ros2: Ros2Config = field(default_factory=Ros2Config)
    source: str = "<defaults>"

    @property
    def ground_token_key(self) -> str:
        return ground_token_key(self.failsafe.ground_token, self.id)

    @property
    def ros2_namespace(self) -> str:
        """The ROS 2 namespace: ``ros2.namespace``, else ``/<id>``."""
        return self.ros2.namespace or f"/{self.id}"

    def resolved_state_dir(self) -> Path:
        if self.state_dir:
            return Path(self.state_dir)
        env = os.environ.get("STATE_DIRECTORY")
        if env:
            return Path(env.split(":")[0])
        base = os.environ.get("XDG_STATE_HOME") or os.path.join(
            os.path.expanduser("~"), ".local", "state"
        )
        return Path(base) / "missiond"

    def load_dir(self) -> Path:
        """Where relative ``load`` paths resolve and mission files may be read from:
        ``missions_dir``, else the working directory, except the root (systemd's default
        working directory), which would let ``load`` read every file: then the state
        directory's ``missions/``."""
        if self.missions_dir:
            return Path(self.missions_dir)
        cwd = Path.cwd()
        return self.resolved_state_dir() / "missions" if cwd == Path("/") else cwd


def load_config(path: str | None) -> DaemonConfig:
    """The defaults, or the defaults overlaid with a YAML file."""
    if not path:
        return DaemonConfig()
    try:  # opened once, a regular file, bounded before a byte is read (docs/reliability.md)
        text = read_bounded_text(path, "config", MAX_TEXT_FILE_BYTES)
    except InputError as exc:
        raise ConfigError(str(exc)) from None
    return parse_config(text, path)


def parse_config(text: str, source: str) -> DaemonConfig:
    try:
        data = load_yaml(text, source)
        if data is None:
            return replace(DaemonConfig(), source=source)
        return _parse(Fields(data, source), source)
    except ConfigError:
        raise
    except InputError as exc:
        raise ConfigError(str(exc)) from None


def _parse(f: Fields, source: str) -> DaemonConfig:
    d = DaemonConfig()
    f.reject_unknown(
        ("id", "vehicle", "zenoh", "telemetry", "control", "state_dir", "mission", "missions_dir",
         "autostart", "planner", "failsafe", "ros2")
    )
    vid = f.string("id", d.id)
    if not _ID_RE.match(vid):
        raise f.fail("id", f"{show_value(vid)} is not a key chunk; use lowercase letters, "
                     "digits, - and _")

    v = f.sub("vehicle", {})
    v.reject_unknown(
        ("backend", "url", "connect_timeout_s", "takeoff_timeout_s", "land_timeout_s",
         "reel_length_m", "settings")
    )
    backend = v.string("backend", "sim")
    # validated against the known backends here so the error names the file and line
    if backend not in BACKENDS:
        raise v.fail("backend", f"unknown backend {show_value(backend)}; expected one of "
                     f"{', '.join(BACKENDS)}")
    settings = v.raw("settings", {})
    if not isinstance(settings, dict):
        raise v.fail("settings", "expected a mapping of backend settings")
    vehicle = VehicleConfig(
        backend=backend,
        url=v.string("url", ""),
        connect_timeout_s=v.number("connect_timeout_s", 10.0, positive=True),
        takeoff_timeout_s=v.number("takeoff_timeout_s", 30.0, positive=True),
        land_timeout_s=v.number("land_timeout_s", 60.0, positive=True),
        reel_length_m=(v.number("reel_length_m", positive=True)
                       if v.raw("reel_length_m", None) is not None else None),
        settings=dict(settings),
    )

    z = f.sub("zenoh", {})
    z.reject_unknown(("mode", "listen", "connect", "config_file", "multicast_scouting", "lease_ms"))
    zmode = z.string("mode", "peer", choices=ZENOH_MODES)
    zenoh_cfg = ZenohConfig(
        mode=zmode,
        listen=_endpoints(z, "listen", default_listen(zmode)),
        connect=_endpoints(z, "connect", ()),
        config_file=_zenoh_config_file(z),
        multicast_scouting=z.boolean("multicast_scouting", False),
        lease_ms=z.integer("lease_ms", 2000, minimum=100),
    )

    tel = f.sub("telemetry", {})
    tel.reject_unknown(("rate_hz",))
    ctl = f.sub("control", {})
    ctl.reject_unknown(("rate_hz", "sag_compensation", "executor"))
    pl = f.sub("planner", {})
    pl.reject_unknown(("seed", "reply_wait_s", "warm_up"))
    seed = pl.raw("seed", None)
    if seed is not None:
        seed = pl.integer("seed", minimum=0)

    failsafe = _failsafe(f.sub("failsafe", {}), source)
    return DaemonConfig(
        id=vid,
        vehicle=vehicle,
        zenoh=zenoh_cfg,
        telemetry_rate_hz=_rate(tel, 20.0),
        control_rate_hz=_rate(ctl, 20.0),
        state_dir=f.string("state_dir", ""),
        mission=f.string("mission", ""),
        missions_dir=_missions_dir(f),
        autostart=f.boolean("autostart", False),
        planner_seed=seed,
        plan_reply_wait_s=pl.number("reply_wait_s", 5.0, nonneg=True),
        plan_warm_up=pl.boolean("warm_up", True),
        sag_compensation=ctl.boolean("sag_compensation", True),
        executor=ctl.string("executor", "missiond", choices=EXECUTORS),
        failsafe=failsafe,
        ros2=_ros2(f.sub("ros2", {}), vid),
        source=source,
    )


def _ros2(r: Fields, vehicle_id: str) -> Ros2Config:
    """The ``ros2`` section; a namespace or topic ROS would refuse is refused here, naming it."""
    r.reject_unknown(("enabled", "domain_id", "namespace", "reel_pose_topic"))
    enabled = r.boolean("enabled", False)
    domain_id = r.integer("domain_id", 0, minimum=0)
    if domain_id > MAX_ROS_DOMAIN_ID:
        raise r.fail("domain_id", f"must be <= {MAX_ROS_DOMAIN_ID} (ROS_DOMAIN_ID), got "
                     f"{show_value(domain_id)}")
    namespace = _optional_string(r, "namespace")
    if namespace:
        try:
            namespace = check_namespace(namespace)
        except WireError:
            raise r.fail("namespace", f"{show_value(namespace)} is not a ROS namespace; "
                         f"{ROS_NAME_RULE}, e.g. /uav") from None
    elif enabled and (why := default_namespace_problem(vehicle_id)):
        raise r.fail("namespace", why)
    topic = _optional_string(r, "reel_pose_topic")
    if topic:
        try:
            check_topic_name(topic)
        except WireError:
            raise r.fail("reel_pose_topic", f"{show_value(topic)} is not a ROS topic name; "
                         f"{ROS_NAME_RULE}, e.g. /robot/reel_pose") from None
    return Ros2Config(enabled=enabled, domain_id=domain_id, namespace=namespace,
                      reel_pose_topic=topic)


def default_namespace_problem(vehicle_id: str) -> str | None:
    """Why ``/<id>`` cannot be the ROS namespace (an id may hold '-' or start with a digit;
    a ROS name may not), or None."""
    try:
        check_namespace(f"/{vehicle_id}")
    except WireError:
        return (f"the default /<id> {show_value('/' + vehicle_id)} is not a ROS namespace "
                f"({ROS_NAME_RULE}); set ros2.namespace")
    return None


def _optional_string(f: Fields, key: str) -> str:
    """A string field that may be absent or null ("" then)."""
    return "" if f.raw(key, None) is None else f.string(key)


def _zenoh_config_file(z: Fields) -> str:
    """``zenoh.config_file``: a path, or ``missiond:NAME`` for a config shipped in the package."""
    try:
        return resolve_zenoh_config_file(z.string("config_file", ""))
    except InputError as exc:
        raise z.fail("config_file", str(exc).removeprefix("zenoh.config_file: ")) from None


def _missions_dir(f: Fields) -> str:
    """``missions_dir``, refused when it is the root: ``load`` could read any file."""
    value = f.string("missions_dir", "")
    if value and Path(value).resolve() == Path("/"):
        raise f.fail("missions_dir", "the root directory would let load read every file; "
                     "name a directory of missions")
    return value


def _rate(f: Fields, default: float) -> float:
    rate = f.number("rate_hz", default, positive=True)
    if rate > 1000:
        raise f.fail("rate_hz", f"{rate:g} Hz is above the 1000 Hz limit")
    return rate


def _action(f: Fields, key: str, default: str, choices: tuple[str, ...]) -> Action:
    return Action(f.string(key, default, choices=choices))


def parse_failsafe_policy(data: Any, source: str, prefix: str = "failsafe.",
                          line: int = 0) -> FailsafePolicy:
    """A ``FailsafePolicy`` from a YAML mapping (as loaded by ``missiond.yamlio``)::

        stale_after_s: 0.5
        stuck_after_s: 1.5
        tether_margin_m: 0.2
        contact_slip_m: 0.5
        waypoint_timeout_s: 30
        delay_s: 5                       # default delay for faults that name no delay
        actions:
          ground_robot_link_lost: return            # action only
          low_battery: {action: return, delay_s: 0, fallback: land}

    Errors are ``InputError`` naming the file, line and dotted field."""
    f = Fields(data, source, prefix, line)
    f.reject_unknown(("stale_after_s", "stuck_after_s", "tether_margin_m", "contact_slip_m",
                      "waypoint_timeout_s", "delay_s", "actions"))
    d = FailsafePolicy()
    default_delay = f.number("delay_s", None, nonneg=True) if f.has("delay_s") else None
    acts = f.sub("actions", {})
    for name in (t.value for t in TERMINAL_FAULTS):
        if acts.has(name):
            raise acts.fail(name, "terminal (the mission fails, the vehicle takes no command "
                            "after it); not configurable")
    acts.reject_unknown(FAULTS)
    faults = {Fault(name): _fault_policy(acts, name, default_delay) for name in FAULTS}
    t = d.thresholds
    stale_s = f.number("stale_after_s", t.stale_after_s, positive=True)
    stuck_s = f.number("stuck_after_s", t.stuck_after_s, positive=True)
    margin_m = f.number("tether_margin_m", d.tether_margin_m, nonneg=True)
    slip_m = f.number("contact_slip_m", d.contact_slip_m, positive=True)
    timeout_s = f.number("waypoint_timeout_s", t.waypoint_timeout_s, positive=True)
    return FailsafePolicy(
        faults=dict(DEFAULT_FAULT_POLICIES) | faults,
        thresholds=FlightThresholds(stale_after_s=stale_s, stuck_after_s=stuck_s,
                                    waypoint_timeout_s=timeout_s),
        tether_margin_m=margin_m,
        contact_slip_m=slip_m,
    )


def _fault_policy(acts: Fields, name: str, default_delay: float | None) -> FaultPolicy:
    """One fault's entry of ``policy.actions`` (an action name, or a mapping), over the
    defaults; ``default_delay``: the section's ``delay_s`` for entries that name none."""
    base = DEFAULT_FAULT_POLICIES[Fault(name)]
    delay = default_delay if default_delay is not None else base.delay_s
    if not acts.has(name):
        return replace(base, delay_s=delay)
    if isinstance(acts.raw(name), str):
        return FaultPolicy(Action(acts.string(name, choices=ACTIONS)), delay, base.fallback)
    sub = acts.sub(name)
    sub.reject_unknown(("action", "delay_s", "fallback"))
    return FaultPolicy(
        Action(sub.string("action", base.action.value, choices=ACTIONS)),
        sub.number("delay_s", delay, nonneg=True),
        Action(sub.string("fallback", base.fallback.value, choices=("hold", "land"))),
    )


def _failsafe(fs: Fields, source: str) -> FailsafeConfig:
    fs.reject_unknown(
        ("policy", "stale_sensors_s", *_LEGACY_FAULTS, "tether_margin_m", "ground_token",
         "on_sigterm", "on_complete")
    )
    raw_policy = fs.raw("policy", {})
    line = getattr(fs.data, "key_lines", {}).get("policy", fs.line)
    policy = parse_failsafe_policy(raw_policy, source, f"{fs.prefix}policy.", line)
    named = raw_policy.get("actions") if isinstance(raw_policy, dict) else None
    named = named if isinstance(named, dict) else {}
    legacy: dict[str, Action | None] = {}
    faults = dict(policy.faults)
    for key, fault in _LEGACY_FAULTS.items():
        if not fs.has(key):
            legacy[key] = None
            continue
        act = _action(fs, key, "hold", ("hold", "land", "return"))
        if fault.value in named:
            raise fs.fail(key, f"also set as policy.actions.{fault.value}; set it in one place")
        legacy[key] = act
        # the shorthand acts at once, as it always did; the fallback of a return stays
        faults[fault] = FaultPolicy(act, 0.0, policy.policy(fault).fallback)
    policy = replace(policy, faults=faults)
    for key, name, nonneg in (("stale_sensors_s", "stale_after_s", False),
                              ("tether_margin_m", "tether_margin_m", True)):
        if fs.has(key):
            if isinstance(raw_policy, dict) and name in raw_policy:
                raise fs.fail(key, f"also set as policy.{name}; set it in one place")
            value = fs.number(key, positive=not nonneg, nonneg=nonneg)
            policy = (replace(policy, tether_margin_m=value) if nonneg else replace(
                policy, thresholds=replace(policy.thresholds, stale_after_s=value)))
    return FailsafeConfig(
        policy=policy,
        stale_sensors=legacy["stale_sensors"],
        tether_over_length=legacy["tether_over_length"],
        vehicle_link_lost=legacy["vehicle_link_lost"],
        ground_link_lost=legacy["ground_link_lost"],
        ground_token=fs.string("ground_token", DEFAULT_GROUND_TOKEN),
        on_sigterm=_action(fs, "on_sigterm", "land", ("land", "hold")),
        on_complete=_action(fs, "on_complete", "land", ("land", "hold")),
    )


def default_listen(mode: str) -> tuple[str, ...]:
    """Where a daemon listens unless told: a peer on ``DEFAULT_ENDPOINT``; a client nowhere
    (it dials its router, ``connect``; a fleet of clients shares that one endpoint)."""
    return () if mode == "client" else (DEFAULT_ENDPOINT,)


def _endpoints(f: Fields, key: str, default: tuple[str, ...]) -> tuple[str, ...]:
    value = f.raw(key, list(default))
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(e, str) and "/" in e for e in value):
        raise f.fail(key, f"expected Zenoh endpoints like '{DEFAULT_ENDPOINT}', "
                     f"got {show_value(value)}")
    return tuple(value)


def with_overrides(
    cfg: DaemonConfig,
    *,
    vehicle_id: str | None = None,
    mode: str | None = None,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    state_dir: str | None = None,
    mission: str | None = None,
    autostart: bool | None = None,
    backend: str | None = None,
    vehicle_url: str | None = None,
    sim_time_scale: float | None = None,
    telemetry_rate_hz: float | None = None,
) -> DaemonConfig:
    """Apply command-line overrides; ``None`` keeps the config value. A ``mode`` override
    also resets ``listen`` to that mode's default unless ``listen`` is given too."""
    if vehicle_id is not None and not _ID_RE.match(vehicle_id):
        raise ConfigError(f"--id: {show_value(vehicle_id)} is not a key chunk; use lowercase "
                          "letters, digits, - and _")
    if vehicle_id is not None and cfg.ros2.enabled and not cfg.ros2.namespace and (
            why := default_namespace_problem(vehicle_id)):
        raise ConfigError(f"--id: {why}")
    if backend is not None:
        if backend not in BACKENDS:
            raise ConfigError(f"--backend: unknown backend {show_value(backend)}; expected one of "
                              f"{', '.join(BACKENDS)}")
    for flag, eps in (("--listen", listen), ("--connect", connect)):
        for e in eps or ():
            if "/" not in e:
                raise ConfigError(f"{flag}: {show_value(e)} is not a Zenoh endpoint like "
                                  f"'{DEFAULT_ENDPOINT}'")
    if telemetry_rate_hz is not None and not 0 < telemetry_rate_hz <= 1000:
        raise ConfigError(f"--rate: {telemetry_rate_hz:g} Hz: expected 0 < rate <= 1000")
    if sim_time_scale is not None and not sim_time_scale > 0:
        raise ConfigError(f"--time-scale: {sim_time_scale:g}: expected a positive factor")
    if mode is not None and mode not in ZENOH_MODES:
        raise ConfigError(f"--mode: '{mode}': expected one of {', '.join(ZENOH_MODES)}")
    z = cfg.zenoh
    if mode is not None:
        z = replace(z, mode=mode, listen=default_listen(mode))
    z = replace(
        z,
        listen=tuple(listen) if listen is not None else z.listen,
        connect=tuple(connect) if connect is not None else z.connect,
    )
    v = cfg.vehicle
    settings = dict(v.settings)
    if sim_time_scale is not None:
        settings["time_scale"] = sim_time_scale
    v = replace(
        v,
        backend=backend if backend is not None else v.backend,
        url=vehicle_url if vehicle_url is not None else v.url,
        settings=settings,
    )
    return replace(
        cfg,
        id=vehicle_id if vehicle_id is not None else cfg.id,
        zenoh=z,
        vehicle=v,
        state_dir=state_dir if state_dir is not None else cfg.state_dir,
        mission=mission if mission is not None else cfg.mission,
        autostart=autostart if autostart else cfg.autostart,
        telemetry_rate_hz=telemetry_rate_hz if telemetry_rate_hz is not None
        else cfg.telemetry_rate_hz,
    )
