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

from missiond.statemachine import FailsafeAction, FailsafeCause
from missiond.yamlio import Fields, load_yaml
from planners.errors import InputError

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
ZENOH_MODES = ("peer", "client", "router")
_ID_RE = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")
_ACTIONS = tuple(a.value for a in FailsafeAction)


class ConfigError(InputError):
    """A daemon config value is missing, mistyped or unknown (an ``InputError``: exit 2)."""


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    backend: str = "sim"
    url: str = ""
    connect_timeout_s: float = 10.0
    takeoff_timeout_s: float = 30.0
    land_timeout_s: float = 60.0
    # backend-specific settings, passed through to the backend factory unchanged
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class ZenohConfig:
    mode: str = "peer"
    listen: tuple[str, ...] = (DEFAULT_LISTEN,)
    connect: tuple[str, ...] = ()
    config_file: str = ""  # a Zenoh json5/YAML config; listen/connect/mode still apply on top
    multicast_scouting: bool = False
    # link lease: how soon a silent peer's liveliness token disappears (Zenoh's default 10 s)
    lease_ms: int = 2000


@dataclass(frozen=True, slots=True)
class FailsafeConfig:
    stale_sensors_s: float = 0.5
    stale_sensors: FailsafeAction = FailsafeAction.HOLD
    tether_over_length: FailsafeAction = FailsafeAction.LAND
    tether_margin_m: float = 0.2
    vehicle_link_lost: FailsafeAction = FailsafeAction.HOLD
    ground_link_lost: FailsafeAction = FailsafeAction.HOLD
    # the ground robot's liveliness token; "{id}" is replaced by the vehicle id. Empty: not watched.
    ground_token: str = "groundrobot/{id}/alive"
    on_sigterm: FailsafeAction = FailsafeAction.LAND
    on_complete: FailsafeAction = FailsafeAction.LAND

    def action_for(self, cause: FailsafeCause) -> FailsafeAction:
        return {
            FailsafeCause.STALE_SENSORS: self.stale_sensors,
            FailsafeCause.TETHER_OVER_LENGTH: self.tether_over_length,
            FailsafeCause.VEHICLE_LINK_LOST: self.vehicle_link_lost,
            FailsafeCause.GROUND_LINK_LOST: self.ground_link_lost,
            FailsafeCause.VEHICLE_ERROR: FailsafeAction.HOLD,
        }[cause]


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    id: str = "uav"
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
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    source: str = "<defaults>"

    @property
    def ground_token_key(self) -> str:
        return self.failsafe.ground_token.replace("{id}", self.id)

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


def load_config(path: str | None) -> DaemonConfig:
    """The defaults, or the defaults overlaid with a YAML file."""
    if not path:
        return DaemonConfig()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config file ({exc.strerror})") from None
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
         "autostart", "planner", "failsafe")
    )
    vid = f.string("id", d.id)
    if not _ID_RE.match(vid):
        raise f.fail("id", f"'{vid}' is not a key chunk; use lowercase letters, digits, - and _")

    v = f.sub("vehicle", {})
    v.reject_unknown(
        ("backend", "url", "connect_timeout_s", "takeoff_timeout_s", "land_timeout_s", "settings")
    )
    backend = v.string("backend", "sim")
    # validated against the known backends here so the error names the file and line
    from missiond.backends import BACKENDS

    if backend not in BACKENDS:
        raise v.fail("backend", f"unknown backend '{backend}'; expected one of "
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
        settings=dict(settings),
    )

    z = f.sub("zenoh", {})
    z.reject_unknown(("mode", "listen", "connect", "config_file", "multicast_scouting", "lease_ms"))
    zenoh_cfg = ZenohConfig(
        mode=z.string("mode", "peer", choices=ZENOH_MODES),
        listen=_endpoints(z, "listen", (DEFAULT_LISTEN,)),
        connect=_endpoints(z, "connect", ()),
        config_file=z.string("config_file", ""),
        multicast_scouting=z.boolean("multicast_scouting", False),
        lease_ms=z.integer("lease_ms", 2000, minimum=100),
    )

    tel = f.sub("telemetry", {})
    tel.reject_unknown(("rate_hz",))
    ctl = f.sub("control", {})
    ctl.reject_unknown(("rate_hz",))
    pl = f.sub("planner", {})
    pl.reject_unknown(("seed", "reply_wait_s"))
    seed = pl.raw("seed", None)
    if seed is not None:
        seed = pl.integer("seed", minimum=0)

    fs = f.sub("failsafe", {})
    fs.reject_unknown(
        ("stale_sensors_s", "stale_sensors", "tether_over_length", "tether_margin_m",
         "vehicle_link_lost", "ground_link_lost", "ground_token", "on_sigterm", "on_complete")
    )
    failsafe = FailsafeConfig(
        stale_sensors_s=fs.number("stale_sensors_s", 0.5, positive=True),
        stale_sensors=_action(fs, "stale_sensors", "hold"),
        tether_over_length=_action(fs, "tether_over_length", "land"),
        tether_margin_m=fs.number("tether_margin_m", 0.2, nonneg=True),
        vehicle_link_lost=_action(fs, "vehicle_link_lost", "hold"),
        ground_link_lost=_action(fs, "ground_link_lost", "hold"),
        ground_token=fs.string("ground_token", "groundrobot/{id}/alive"),
        on_sigterm=_action(fs, "on_sigterm", "land", choices=("land", "hold")),
        on_complete=_action(fs, "on_complete", "land", choices=("land", "hold")),
    )
    return DaemonConfig(
        id=vid,
        vehicle=vehicle,
        zenoh=zenoh_cfg,
        telemetry_rate_hz=_rate(tel, 20.0),
        control_rate_hz=_rate(ctl, 20.0),
        state_dir=f.string("state_dir", ""),
        mission=f.string("mission", ""),
        missions_dir=f.string("missions_dir", ""),
        autostart=f.boolean("autostart", False),
        planner_seed=seed,
        plan_reply_wait_s=pl.number("reply_wait_s", 5.0, nonneg=True),
        failsafe=failsafe,
        source=source,
    )


def _rate(f: Fields, default: float) -> float:
    rate = f.number("rate_hz", default, positive=True)
    if rate > 1000:
        raise f.fail("rate_hz", f"{rate:g} Hz is above the 1000 Hz limit")
    return rate


def _action(
    f: Fields, key: str, default: str, choices: tuple[str, ...] = _ACTIONS
) -> FailsafeAction:
    return FailsafeAction(f.string(key, default, choices=choices))


def _endpoints(f: Fields, key: str, default: tuple[str, ...]) -> tuple[str, ...]:
    value = f.raw(key, list(default))
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(e, str) and "/" in e for e in value):
        raise f.fail(key, f"expected Zenoh endpoints like '{DEFAULT_LISTEN}', got {value!r}")
    return tuple(value)


def with_overrides(
    cfg: DaemonConfig,
    *,
    vehicle_id: str | None = None,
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
    """Apply command-line overrides; ``None`` keeps the config value."""
    if vehicle_id is not None and not _ID_RE.match(vehicle_id):
        raise ConfigError(f"--id: '{vehicle_id}' is not a key chunk; use lowercase letters, "
                          "digits, - and _")
    if backend is not None:
        from missiond.backends import BACKENDS

        if backend not in BACKENDS:
            raise ConfigError(f"--backend: unknown backend '{backend}'; expected one of "
                              f"{', '.join(BACKENDS)}")
    for flag, eps in (("--listen", listen), ("--connect", connect)):
        for e in eps or ():
            if "/" not in e:
                raise ConfigError(f"{flag}: '{e}' is not a Zenoh endpoint like '{DEFAULT_LISTEN}'")
    if telemetry_rate_hz is not None and not 0 < telemetry_rate_hz <= 1000:
        raise ConfigError(f"--rate: {telemetry_rate_hz:g} Hz: expected 0 < rate <= 1000")
    if sim_time_scale is not None and not sim_time_scale > 0:
        raise ConfigError(f"--time-scale: {sim_time_scale:g}: expected a positive factor")
    z = cfg.zenoh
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
